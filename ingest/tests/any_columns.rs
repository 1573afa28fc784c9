//! `SignalRule::AnyColumns`: runs without the arm model's required signals read in every form
//! (CSV, profile, Parquet, Arrow IPC, MCAP) when asked, are refused under the default rule with
//! the required-signal error naming the file, and every other check of the "Bad input" list
//! still refuses its broken file under the lenient rule.

use flexarm_ingest::{
    inspect::inspect, read_run, write_ipc, write_parquet, write_table_mcap, IngestError,
    McapWriteOptions, Metadata, ReadOptions, RunTable, SignalRule, SourceProfile,
};
use std::path::{Path, PathBuf};

fn any() -> ReadOptions {
    ReadOptions {
        signals: SignalRule::AnyColumns,
        ..ReadOptions::default()
    }
}

fn scratch() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

/// `t` at 1 kHz and the named columns, as flexarm CSV text.
fn csv_text(cols: &[(&str, &[f64])]) -> String {
    let mut s = String::from("# run_id: any\n");
    let names: Vec<&str> = cols.iter().map(|c| c.0).collect();
    s.push_str(&names.join(","));
    s.push('\n');
    for i in 0..cols[0].1.len() {
        let row: Vec<String> = cols.iter().map(|c| format!("{:e}", c.1[i])).collect();
        s.push_str(&row.join(","));
        s.push('\n');
    }
    s
}

fn series(n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
    let u: Vec<f64> = (0..n).map(|k| (0.37 * k as f64).sin()).collect();
    let y: Vec<f64> = (0..n).map(|k| (0.11 * k as f64).cos() - 0.5).collect();
    (t, u, y)
}

/// The error names the file and every needle.
fn assert_names(err: &IngestError, path: &Path, needles: &[&str]) {
    let msg = err.to_string();
    assert!(
        msg.contains(&path.display().to_string()),
        "names the file: {msg}"
    );
    for n in needles {
        assert!(msg.contains(n), "`{n}` not in: {msg}");
    }
}

#[test]
fn torque_to_acceleration_csv_reads_with_any_columns_only() {
    let dir = scratch();
    let path = dir.path().join("accel.csv");
    let (t, u, y) = series(50);
    std::fs::write(
        &path,
        csv_text(&[("t", &t), ("tau_cmd", &u), ("accel", &y)]),
    )
    .unwrap();
    let run = read_run(&path, &any()).unwrap();
    assert_eq!(run.column_names(), ["t", "tau_cmd", "accel"]);
    assert_eq!(run.column("accel").unwrap(), &y[..]);
    assert_eq!(run.t(), &t[..]);
    assert_eq!(run.run_id(), Some("any"));
    let err = read_run(&path, &ReadOptions::default()).unwrap_err();
    assert!(matches!(err, IngestError::MissingSignal { .. }), "{err:?}");
    assert_names(
        &err,
        &path,
        &[
            "missing required signal",
            "theta, force or strain",
            "t, tau_cmd, accel",
        ],
    );
}

#[test]
fn columns_without_tau_cmd_read_with_any_columns_only() {
    let dir = scratch();
    let path = dir.path().join("uy.csv");
    let (t, u, y) = series(20);
    std::fs::write(&path, csv_text(&[("t", &t), ("u", &u), ("y", &y)])).unwrap();
    let run = read_run(&path, &any()).unwrap();
    assert_eq!(run.column_names(), ["t", "u", "y"]);
    assert!(run.roles().is_empty());
    let err = read_run(&path, &ReadOptions::default()).unwrap_err();
    // the header is on line 2, after the metadata line
    assert_names(&err, &path, &["`tau_cmd`", "line 2"]);
}

#[test]
fn a_profile_reads_any_columns_when_asked() {
    let dir = scratch();
    let path = dir.path().join("log.txt");
    let (t, u, y) = series(30);
    let mut text = String::new();
    for k in 0..t.len() {
        text.push_str(&format!("{}\t{:e}\t{:e}\n", 1000.0 * t[k], u[k], y[k]));
    }
    std::fs::write(&path, text).unwrap();
    let profile = SourceProfile::parse(
        r#"
name = "two-columns"
delimiter = "\t"
columns = ["time_ms", "cmd", "acc"]
time_column = "time_ms"
time_scale = 0.001
[[map]]
column = "cmd"
role = "tau_cmd"
[[map]]
column = "acc"
name = "accel"
"#,
        Path::new("two-columns.toml"),
    )
    .unwrap();
    let opts = ReadOptions {
        profile: Some(profile),
        ..any()
    };
    let run = read_run(&path, &opts).unwrap();
    assert_eq!(run.column_names(), ["t", "tau_cmd", "accel"]);
    assert_eq!(run.column("accel").unwrap(), &y[..]);
    let strict = ReadOptions {
        signals: SignalRule::ArmModel,
        ..opts
    };
    let err = read_run(&path, &strict).unwrap_err();
    assert_names(&err, &path, &["theta, force or strain"]);
}

fn accel_table(n: usize) -> RunTable {
    let (t, u, y) = series(n);
    let mut meta = Metadata::new();
    meta.insert("run_id".into(), "accel".into());
    RunTable::new(
        t,
        vec![
            ("tau_cmd".into(), u.clone()),
            ("theta_dot".into(), u.iter().map(|v| 3.0 * v).collect()),
            ("accel".into(), y),
        ],
        meta,
        Path::new("<test>"),
    )
    .unwrap()
}

#[test]
fn parquet_and_arrow_tables_of_any_columns_round_trip_and_inspect() {
    let dir = scratch();
    let table = accel_table(40);
    for ext in ["parquet", "arrow"] {
        let path = dir.path().join(format!("accel.{ext}"));
        match ext {
            "parquet" => write_parquet(&table, &path).unwrap(),
            _ => write_ipc(&table, &path).unwrap(),
        }
        let back = read_run(&path, &any()).unwrap();
        assert_eq!(back.batch(), table.batch(), "{ext}");
        let err = read_run(&path, &ReadOptions::default()).unwrap_err();
        assert_names(&err, &path, &["theta, force or strain"]);
        let report = inspect(&path, None).unwrap();
        let names: Vec<&str> = report.items.iter().map(|i| i.name.as_str()).collect();
        assert_eq!(names, ["t", "tau_cmd", "theta_dot", "accel"], "{ext}");
        let roles: Vec<Option<&str>> = report.items.iter().map(|i| i.role.as_deref()).collect();
        assert_eq!(
            roles,
            [Some("t"), Some("tau_cmd"), Some("theta_dot"), None],
            "{ext}"
        );
        assert!(report.items.iter().all(|i| i.count == 40), "{ext}");
    }
}

#[test]
fn mcap_without_angle_force_or_strain_reads_with_any_columns_only() {
    let dir = scratch();
    let path = dir.path().join("rate.mcap");
    // the MCAP form carries canonical roles only: tau_cmd and theta_dot survive
    let table = accel_table(25);
    write_table_mcap(
        &table,
        &path,
        1_700_000_000_000_000_000,
        &McapWriteOptions::default(),
    )
    .unwrap();
    let run = read_run(&path, &any()).unwrap();
    assert_eq!(run.column_names(), ["t", "tau_cmd", "theta_dot"]);
    assert_eq!(
        run.column("theta_dot").unwrap(),
        table.column("theta_dot").unwrap()
    );
    let err = read_run(&path, &ReadOptions::default()).unwrap_err();
    assert!(matches!(err, IngestError::MissingSignal { .. }), "{err:?}");
    assert_names(&err, &path, &["theta, force or strain", "/joint_states"]);
}

#[test]
fn an_mcap_needs_its_command_clock_and_says_so() {
    let dir = scratch();
    let (t, _, y) = series(10);
    let table = RunTable::new(
        t,
        vec![("accel".into(), y)],
        Metadata::new(),
        Path::new("x"),
    )
    .unwrap();
    let path = dir.path().join("no-clock.mcap");
    let err = write_table_mcap(&table, &path, 0, &McapWriteOptions::default()).unwrap_err();
    assert_names(&err, &path, &["`tau_cmd`", "clock", "accel"]);
    assert!(!path.exists());
}

fn bad(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/bad")
        .join(name)
}

/// Every "Bad input" file but the missing-signal ones is refused alike under both rules: the
/// lenient rule drops the required-signal check only.
#[test]
fn every_other_bad_input_is_still_refused_with_any_columns() {
    let cases: [(&str, &[&str]); 12] = [
        ("empty.csv", &["empty file"]),
        ("missing_t.csv", &["`t`", "line 3"]),
        ("non_numeric.csv", &["line 5", "column `force`"]),
        ("nan.csv", &["line 6", "column `theta`", "NaN"]),
        ("infinite.csv", &["line 6", "column `tau_cmd`", "inf"]),
        ("time_not_increasing.csv", &["line 7", "backwards"]),
        ("duplicate_timestamp.csv", &["line 7", "duplicated"]),
        ("ragged_row.csv", &["line 5", "3 cells"]),
        ("bad_metadata.csv", &["line 3", "`maybe`"]),
        (
            "nan_force.mcap",
            &["topic `/tip_wrench`", "message 7", "NaN"],
        ),
        (
            "time_not_increasing.mcap",
            &["topic `/tip_wrench`", "message 9"],
        ),
        ("missing_tau_cmd.mcap", &["/torque_command", "tau_cmd"]),
    ];
    for (name, needles) in cases {
        let path = bad(name);
        let lenient = read_run(&path, &any()).expect_err(name);
        assert_names(&lenient, &path, needles);
        let strict = read_run(&path, &ReadOptions::default()).expect_err(name);
        assert_eq!(lenient.to_string(), strict.to_string(), "{name}");
    }
}
