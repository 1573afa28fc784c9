//! Outputs a lab can share: every file and folder the commands write gets the mode the umask
//! asks for (`0o664` / `0o775` under a group's `umask 002`, `0o640` / `0o750` under `027`),
//! not the `0o600` of a library temporary file, and no temporary is left behind. Each command
//! runs as `sh -c 'umask 002; exec flexarm ...'`.
#![cfg(unix)]

mod common;

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// `flexarm ARGS` under `umask`.
fn run_under(umask: &str, args: &[&str]) -> Output {
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!("umask {umask}; exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_flexarm"))
        .args(args)
        .output()
        .expect("run sh");
    common::ok(&out);
    out
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn mode(p: &Path) -> u32 {
    std::fs::symlink_metadata(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .permissions()
        .mode()
        & 0o777
}

/// Every entry under `root` (not `root` itself).
fn walk(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p.clone());
            }
            out.push(p);
        }
    }
    out.sort();
    out
}

/// `path` (a file, or a folder and everything in it) has the modes of `file`/`dir`.
fn assert_modes(path: &Path, file: u32, dir: u32) {
    let mut all = vec![path.to_path_buf()];
    if path.is_dir() {
        all.extend(walk(path));
    }
    for p in all {
        let want = if p.is_dir() { dir } else { file };
        assert_eq!(
            mode(&p),
            want,
            "{}: {:o}, want {want:o}",
            p.display(),
            mode(&p)
        );
    }
}

/// No `.NAME.flexarm-tmp-*` or `.NAME.flexarm-old-*` left anywhere under `root`.
fn assert_no_temporaries(root: &Path) {
    for p in walk(root) {
        let n = p.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            !n.contains(".flexarm-tmp-") && !n.contains(".flexarm-old-"),
            "temporary left: {}",
            p.display()
        );
    }
}

#[test]
fn group_shared_outputs_under_umask_002() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (camp, truth) = (d.join("results/camp"), d.join("results/truth.json"));
    // datasets generate: a campaign folder (and its missing parent) and the truth file
    run_under(
        "002",
        &[
            "datasets",
            "generate",
            "--rig",
            "paper",
            "--runs",
            "free_random:1,step:1",
            "--seed",
            "2",
            "--out",
            s(&camp),
            "--truth-out",
            s(&truth),
        ],
    );
    assert!(walk(&camp).len() >= 2, "{:?}", walk(&camp));
    assert_modes(&d.join("results"), 0o664, 0o775);
    // identify: the parameter file and a report folder (figures.rs's staged folder)
    let fit = d.join("results/fit.json");
    let report = d.join("results/report");
    let out = run_under(
        "002",
        &[
            "identify",
            s(&camp),
            "--rig",
            "paper",
            "--free",
            "mode1_hz",
            "--json",
            "--nelder-mead-iters",
            "0",
            "--lm-iters",
            "2",
            "--params-out",
            s(&fit),
            "--report",
            s(&report),
        ],
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v.get("params").is_some(), "{v}");
    assert!(walk(&report).len() >= 3, "{:?}", walk(&report));
    assert_modes(&fit, 0o664, 0o775);
    assert_modes(&report, 0o664, 0o775);
    // a second report replaces the first, with the same modes
    run_under(
        "002",
        &[
            "identify",
            s(&camp),
            "--rig",
            "paper",
            "--free",
            "mode1_hz",
            "--json",
            "--nelder-mead-iters",
            "0",
            "--lm-iters",
            "1",
            "--report",
            s(&report),
        ],
    );
    assert_modes(&report, 0o664, 0o775);
    // simulate: run files in each form; ingest: a new folder of run tables
    for ext in ["csv", "parquet", "mcap"] {
        let p = d.join(format!("results/sim.{ext}"));
        run_under(
            "002",
            &[
                "simulate",
                "--rig",
                "paper",
                "--law",
                "step",
                "--torque-nm",
                "0.1",
                "--duration-s",
                "0.2",
                "--out",
                s(&p),
                "--json",
            ],
        );
        assert_modes(&p, 0o664, 0o775);
    }
    let tables = d.join("results/tables");
    run_under(
        "002",
        &[
            "ingest",
            s(&d.join("results/sim.mcap")),
            "--out",
            s(&tables),
            "--json",
        ],
    );
    assert_modes(&tables, 0o664, 0o775);
    // stability: a map table and its figure
    let (map, svg) = (d.join("results/map.csv"), d.join("results/map.svg"));
    run_under(
        "002",
        &[
            "stability",
            "--rig",
            "paper",
            "--kv",
            "0.05",
            "--fd",
            "1",
            "--map",
            "kf=0:0.4:0.2,fd=0.5:1:0.5",
            "--out",
            s(&map),
            "--svg",
            s(&svg),
            "--json",
        ],
    );
    assert_modes(&map, 0o664, 0o775);
    assert_modes(&svg, 0o664, 0o775);
    assert_modes(&d.join("results"), 0o664, 0o775);
    assert_no_temporaries(d);
}

#[test]
fn diagnose_report_and_params_follow_the_umask() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let camp = d.join("camp");
    common::generate(
        &camp,
        &d.join("truth.json"),
        4,
        "free_random:1,step:1",
        None,
    );
    let (fit, report) = (d.join("out/diag.json"), d.join("out/report"));
    std::fs::create_dir(d.join("out")).unwrap();
    run_under(
        "002",
        &[
            "diagnose",
            s(&camp),
            "--rig",
            "paper",
            "--candidates",
            "joint_friction",
            "--no-stability",
            "--json",
            "--params-out",
            s(&fit),
            "--report",
            s(&report),
        ],
    );
    assert!(report.join("report.md").is_file());
    assert_modes(&fit, 0o664, 0o775);
    assert_modes(&report, 0o664, 0o775);
    assert_no_temporaries(d);
}

/// The mode is the umask's, not a fixed one: under `027` the group may read, others nothing.
#[test]
fn a_stricter_umask_gives_stricter_modes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let camp = d.join("private/camp");
    run_under(
        "027",
        &[
            "datasets",
            "generate",
            "--rig",
            "paper",
            "--runs",
            "step:1",
            "--seed",
            "1",
            "--format",
            "parquet",
            "--out",
            s(&camp),
            "--truth-out",
            s(&d.join("private/truth.json")),
        ],
    );
    assert_modes(&d.join("private"), 0o640, 0o750);
    assert_no_temporaries(d);
}
