//! The binary on every broken fixture: non-zero exit, stderr names the file and the place,
//! nothing written (not even a temporary file).

use std::path::PathBuf;
use std::process::Command;

fn bad(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("ingest/tests/data/bad")
        .join(name)
}

fn refused(name: &str, places: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.parquet");
    let o = Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .arg("ingest")
        .arg(bad(name))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{name}: {stderr}");
    assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    assert!(
        stderr.contains(name),
        "{name}: stderr names the file: {stderr}"
    );
    for p in places {
        assert!(stderr.contains(p), "{name}: stderr names `{p}`: {stderr}");
    }
    assert!(o.stdout.is_empty());
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "{name}: no output at all, found {left:?}");
}

macro_rules! case {
    ($test:ident, $name:expr, [$($place:expr),*]) => {
        #[test]
        fn $test() {
            refused($name, &[$($place),*]);
        }
    };
}

case!(empty_csv, "empty.csv", ["empty file"]);
case!(empty_mcap, "empty.mcap", ["empty file"]);
case!(missing_t, "missing_t.csv", ["`t`", "line 3"]);
case!(missing_tau_cmd_csv, "missing_tau_cmd.csv", ["`tau_cmd`"]);
case!(
    missing_tau_cmd_mcap,
    "missing_tau_cmd.mcap",
    ["/torque_command"]
);
case!(non_numeric, "non_numeric.csv", ["line 5", "column `force`"]);
case!(nan_csv, "nan.csv", ["line 6", "NaN"]);
case!(nan_mcap, "nan_force.mcap", ["/tip_wrench", "message 7"]);
case!(infinite, "infinite.csv", ["line 6", "inf"]);
case!(time_backwards_csv, "time_not_increasing.csv", ["line 7"]);
case!(
    time_backwards_mcap,
    "time_not_increasing.mcap",
    ["/tip_wrench", "message 9"]
);
case!(duplicate_csv, "duplicate_timestamp.csv", ["line 7"]);
case!(
    duplicate_mcap,
    "duplicate_stamp.mcap",
    ["/tip_wrench", "message 5"]
);
case!(truncated, "truncated.mcap", ["truncated", "intact"]);
case!(
    unknown_schema,
    "unknown_schema.mcap",
    ["/tip_wrench", "PoseStamped"]
);
case!(
    no_messages,
    "no_messages.mcap",
    ["/tip_wrench", "no messages"]
);
case!(huge_chunk_claim, "huge_chunk_claim.mcap", ["chunk"]);

#[test]
fn one_bad_input_among_good_ones_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.csv");
    std::fs::write(&good, "t,tau_cmd,force\n0,1,0\n0.001,1,0.5\n").unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .arg("ingest")
        .arg(&good)
        .arg(bad("nan.csv"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(!out.exists(), "the output folder is not even created");
}

#[test]
fn truncated_with_allow_truncated_is_written_and_marked() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.arrow");
    let o = Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args(["ingest", "--allow-truncated", "--json", "--out"])
        .arg(&out)
        .arg(bad("truncated.mcap"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["runs"][0]["truncated"], true);
    let t = flexarm_ingest::read_ipc(&out).unwrap();
    assert_eq!(t.metadata()["truncated"], "true");
}
