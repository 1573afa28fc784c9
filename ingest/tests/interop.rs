//! Files written by other tools: the official Python `mcap` / `mcap-ros2-support` writers
//! (`tests/data/interop/generate.py`), a spreadsheet-style CSV, and the test files the
//! published `mcap` crate ships in its package.

use flexarm_ingest::inspect::inspect;
use flexarm_ingest::{read_csv, read_run, IngestError, ReadOptions, Role, SignalChain};
use std::path::{Path, PathBuf};

fn interop(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/interop")
        .join(name)
}

fn expected() -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(interop("expected.json")).unwrap()).unwrap()
}

fn values(e: &serde_json::Value, key: &str) -> Vec<f64> {
    e[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

#[test]
fn python_written_mcap_files_read_exactly() {
    let e = expected();
    let n = e["n"].as_u64().unwrap() as usize;
    for name in [
        "py_chunked_zstd.mcap",
        "py_chunked_lz4.mcap",
        "py_chunked_none.mcap",
        "py_unchunked.mcap",
        "py_no_summary.mcap",
    ] {
        let run =
            read_run(&interop(name), &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(run.len(), n, "{name}");
        for (i, t) in run.t().iter().enumerate() {
            assert!((t - i as f64 * 1e-3).abs() < 1e-12, "{name}: t[{i}] = {t}");
        }
        for (role, key) in [
            (Role::TauCmd, "tau_cmd"),
            (Role::Theta, "theta"),
            (Role::ThetaDot, "theta_dot"),
            (Role::Force, "force"),
            (Role::Strain, "strain"),
        ] {
            assert_eq!(
                run.signal(role).unwrap(),
                values(&e, key).as_slice(),
                "{name}: {key}"
            );
        }
        assert_eq!(
            run.run_id(),
            Some(format!("py-{}", &name[..name.len() - 5]).as_str())
        );
        assert_eq!(run.metadata()["experiment"], "free_random");
        assert_eq!(
            run.metadata()["start_time_unix_ns"],
            e["start_ns"].to_string()
        );
        // the stamped topics carry header stamps 200 µs after the command's log time
        let reach = run.meta_f64("align_max_reach_s").unwrap();
        assert!((reach - 200e-6).abs() < 1e-12, "{name}: reach {reach}");
    }
}

#[test]
fn python_files_are_read_the_intended_way() {
    for (name, summary, indexed, chunks) in [
        ("py_chunked_zstd.mcap", true, true, true),
        ("py_chunked_none.mcap", true, true, true),
        ("py_unchunked.mcap", true, false, false),
        ("py_no_summary.mcap", false, false, true),
    ] {
        let r = inspect(&interop(name), None).unwrap();
        let m = r.mcap.unwrap();
        assert_eq!(
            (m.has_summary, m.indexed, m.chunks > 0),
            (summary, indexed, chunks),
            "{name}"
        );
        assert_eq!(r.items.len(), 4);
        assert!(
            r.items.iter().all(|i| i.count == 50 && i.gaps == 0),
            "{name}"
        );
        let rate = r.items[0].rate_hz.unwrap();
        assert!((rate - 1000.0).abs() < 1e-6, "{name}: {rate}");
    }
}

#[test]
fn spreadsheet_csv_with_bom_quoted_header_crlf_and_no_final_newline() {
    let bytes = std::fs::read(interop("spreadsheet.csv")).unwrap();
    assert!(bytes.starts_with(b"\xef\xbb\xbf\"t\",\"tau_cmd\""));
    assert!(bytes.windows(2).any(|w| w == b"\r\n"));
    assert!(!bytes.ends_with(b"\n"));
    let e = expected();
    let run = read_csv(&interop("spreadsheet.csv"), &SignalChain::paper()).unwrap();
    assert_eq!(run.len(), 50, "the last line without a newline counts");
    assert_eq!(
        run.signal(Role::TauCmd).unwrap(),
        values(&e, "tau_cmd").as_slice()
    );
    assert_eq!(
        run.signal(Role::Theta).unwrap(),
        values(&e, "theta").as_slice()
    );
    assert_eq!(
        run.signal(Role::Force).unwrap(),
        values(&e, "force").as_slice()
    );
}

/// The `mcap` package's own `tests/data` folder, found through `cargo metadata` (the manifest
/// path of the `mcap` package this workspace resolved), so the test follows the locked version
/// wherever cargo keeps its sources.
fn mcap_crate_test_data() -> PathBuf {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
    let run = |offline: bool| {
        let mut c = std::process::Command::new(&cargo);
        c.args(["metadata", "--format-version", "1", "--manifest-path"])
            .arg(&manifest);
        if offline {
            c.arg("--offline");
        }
        c.output().ok().filter(|o| o.status.success())
    };
    let out = run(true)
        .or_else(|| run(false))
        .expect("cargo metadata runs");
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pkg = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "mcap")
        .expect("mcap is a dependency");
    Path::new(pkg["manifest_path"].as_str().unwrap())
        .parent()
        .unwrap()
        .join("tests/data")
}

#[test]
fn mcap_crate_test_files_read_or_give_the_right_error() {
    let dir = mcap_crate_test_data();
    // compressed and uncompressed hold the same messages (demo.mcap filtered to /diagnostics
    // and /tf, see their generate.sh): same counts per topic, no error
    let c = inspect(&dir.join("compressed.mcap"), None).unwrap();
    let u = inspect(&dir.join("uncompressed.mcap"), None).unwrap();
    let counts = |r: &flexarm_ingest::inspect::FileReport| {
        r.items
            .iter()
            .map(|i| (i.name.clone(), i.count))
            .collect::<Vec<_>>()
    };
    assert_eq!(counts(&c), counts(&u));
    assert_eq!(counts(&c).len(), 2);
    assert!(counts(&c).iter().all(|(_, n)| *n > 0));
    assert_eq!(
        c.mcap.as_ref().unwrap().compressions,
        vec!["zstd".to_string()]
    );
    assert_eq!(
        u.mcap.as_ref().unwrap().compressions,
        vec!["none".to_string()]
    );
    // as runs they are ROS 1 diagnostics, not force-control runs: the right error is the
    // missing command topic, naming the topics that are there
    match read_run(&dir.join("compressed.mcap"), &ReadOptions::default()) {
        Err(e @ IngestError::NoMessages { .. }) => {
            assert!(e.to_string().contains("/diagnostics, /tf"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    // a chunk whose writer never closed it: truncated, with the intact size
    match read_run(&dir.join("chunk_not_closed.mcap"), &ReadOptions::default()) {
        Err(IngestError::Truncated { intact_bytes, .. }) => assert!(intact_bytes > 8),
        other => panic!("{other:?}"),
    }
    assert!(
        inspect(&dir.join("chunk_not_closed.mcap"), None)
            .unwrap()
            .truncated
    );
    // a zstd chunk with padding after its frame holds 12 messages and no channel records at
    // all: decompression must succeed, and the right error is the unknown channel
    match read_run(
        &dir.join("zstd_chunk_with_padding.mcap"),
        &ReadOptions::default(),
    ) {
        Err(IngestError::Mcap {
            cause: mcap::McapError::UnknownChannel(_, 0),
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
}
