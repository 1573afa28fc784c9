//! Helpers shared by the process-boundary tests: running the built binary, checking its exit
//! status, reading its one-line JSON, scratch folders and generated campaigns.

// Each test binary uses its own share of these.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `flexarm` binary of this build, as a command to add arguments to.
pub fn flexarm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_flexarm"))
}

/// Runs `flexarm ARGS` to the end.
pub fn run(args: &[&str]) -> Output {
    flexarm().args(args).output().expect("run flexarm")
}

/// Asserts a successful exit, showing stderr and stdout when it was not.
pub fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "flexarm failed ({}): {}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr),
        String::from_utf8_lossy(&o.stdout)
    );
}

/// The one JSON object a successful `flexarm ARGS --json` prints on one line of stdout.
pub fn json(args: &[&str]) -> serde_json::Value {
    let o = run(args);
    ok(&o);
    stdout_json(&o)
}

/// The one-line JSON object on the stdout of `o`.
pub fn stdout_json(o: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(text.trim().lines().count(), 1, "one JSON line: {text}");
    serde_json::from_str(&text).expect("one JSON object on stdout")
}

/// A JSON file, parsed.
pub fn json_file(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A scratch folder unique to this test process (`tag` keeps tests of one binary apart).
pub fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexarm-test-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `flexarm datasets generate --rig paper` into `out`, its truth into `truth`
/// (`runs` as `experiment:count,...`; `effects` the hidden ones, none when `None`).
pub fn generate(out: &Path, truth: &Path, seed: u64, runs: &str, effects: Option<&str>) {
    let mut c = flexarm();
    c.args(["datasets", "generate", "--rig", "paper", "--runs", runs])
        .args(["--seed", &seed.to_string(), "--out"])
        .arg(out)
        .arg("--truth-out")
        .arg(truth);
    if let Some(e) = effects {
        c.args(["--effects", e]);
    }
    ok(&c.output().expect("run flexarm datasets generate"));
}
