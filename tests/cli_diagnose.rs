//! `flexarm diagnose` end to end: cli.md keys, the parameter file it writes, the report,
//! bad input, and that it never opens anything but run files (a FIFO named like a truth
//! file sits in the campaign folder: opening it for reading would block forever).

mod common;
use common::{flexarm, ok};

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A generated campaign `DIR/camp` (truth in `DIR/truth.json`).
fn generate(
    dir: &std::path::Path,
    effects: Option<&str>,
    seed: &str,
    runs: &str,
) -> std::path::PathBuf {
    let camp = dir.join("camp");
    let seed = seed.parse().expect("a numeric seed");
    common::generate(&camp, &dir.join("truth.json"), seed, runs, effects);
    camp
}

#[test]
fn diagnose_prints_cli_keys_writes_params_and_report_and_never_opens_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let camp = generate(
        dir.path(),
        Some("contact_separation:gap=0,joint_friction"),
        "5",
        "free_random:1,torque_ramp:1,step:2,closed_loop:2",
    );
    // A FIFO where a careless loader would look for the truth: open() blocks until a writer
    // comes, so if diagnose opened it the run below would hang and time out.
    let fifo = camp.join("truth.json");
    let st = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(st.success());
    let fit = dir.path().join("fit.json");
    let report = dir.path().join("report");
    let mut child = flexarm()
        .arg("diagnose")
        .arg(&camp)
        .args(["--rig", "paper", "--json", "--params-out"])
        .arg(&fit)
        .arg("--report")
        .arg(&report)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if t0.elapsed() > Duration::from_secs(600) {
            child.kill().unwrap();
            panic!("diagnose did not finish: it may have opened the FIFO truth.json");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = child.wait_with_output().unwrap();
    ok(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in ["fit_percent", "nrmse"] {
        assert!(v["baseline"][k].is_number(), "baseline.{k}: {v}");
    }
    assert!(v["final"]["fit_percent"].is_number());
    assert!(v["final"]["params"]["mode1_hz"].is_number());
    let names = [
        "contact_separation",
        "joint_friction",
        "modal_damping",
        "actuation_delay",
        "sensor_filter",
        "unmodeled_mode",
        "torque_saturation",
        "hub_root_coupling",
    ];
    let effects = v["effects"].as_array().unwrap();
    let rejected = v["rejected"].as_array().unwrap();
    for e in effects {
        assert!(names.contains(&e["name"].as_str().unwrap()));
        assert!(e["evidence"].is_string());
        for k in ["fit_percent_before", "fit_percent_after", "bic_delta"] {
            assert!(e["gain"][k].is_number(), "{k}: {e}");
        }
    }
    for r in rejected {
        assert!(names.contains(&r["name"].as_str().unwrap()));
        assert!(r["why"].is_string());
    }
    // Every effect is either accepted or rejected, once.
    assert_eq!(effects.len() + rejected.len(), names.len());
    // Only run files were read; the FIFO is listed as skipped.
    let inputs: Vec<&str> = v["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    assert!(inputs.iter().all(|p| p.ends_with(".csv")), "{inputs:?}");
    assert_eq!(inputs.len(), 6);
    assert!(v["skipped"].to_string().contains("truth.json"));
    // The parameter file is the one `stability --params` reads.
    let out = flexarm()
        .args(["stability", "--kv", "0.05", "--json", "--params"])
        .arg(&fit)
        .output()
        .unwrap();
    ok(&out);
    // The report: Markdown and HTML with the finding, tables and figures.
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains(v["finding"].as_str().unwrap()));
    assert!(md.contains("| effect |"));
    assert!(std::fs::read_to_string(report.join("report.html"))
        .unwrap()
        .contains("<table>"));
    let svgs = std::fs::read_dir(&report)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    assert!(svgs >= 3, "{svgs} figures");
}

#[test]
fn diagnose_bad_input_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    std::fs::write(empty.join("notes.txt.json"), "{}").unwrap();
    let out = flexarm()
        .arg("diagnose")
        .arg(&empty)
        .arg("--json")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("empty") && err.contains("no run files"),
        "{err}"
    );
    let bad = dir.path().join("bad");
    std::fs::create_dir(&bad).unwrap();
    std::fs::write(bad.join("run-01.csv"), "t,tau_cmd\n0,1\nx,2\n").unwrap();
    let out = flexarm()
        .arg("diagnose")
        .arg(&bad)
        .arg("--json")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("run-01.csv"), "{err}");
}

/// A 150 Hz sensor filter alone (seed 3) destabilises the force loops: by default the
/// diverged runs' blocks count as no lower than 0 % and the filter is named; with
/// `--raw-diverged-scores` they are scored as they are and the filter's screening loses
/// held-out fit on them, so nothing is named (`docs/diagnose.md`, section 16).
#[test]
fn diverged_force_loops_are_floored_unless_raw_scores_are_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let camp = dir.path().join("camp");
    ok(&flexarm()
        .args(["datasets", "generate", "--rig", "paper", "--format", "csv"])
        .args(["--effects", "sensor_filter:hz=150", "--seed", "3", "--out"])
        .arg(&camp)
        .arg("--truth-out")
        .arg(dir.path().join("truth.json"))
        .output()
        .unwrap());
    let named = |extra: &[&str]| -> (Vec<String>, Vec<String>) {
        let o = flexarm()
            .arg("diagnose")
            .arg(&camp)
            .args(["--rig", "paper", "--json", "--no-stability"])
            .args(extra)
            .output()
            .unwrap();
        ok(&o);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let names = v["effects"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["name"].as_str().unwrap().to_string())
            .collect();
        let notes = v["notes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap().to_string())
            .collect();
        (names, notes)
    };
    let (names, notes) = named(&[]);
    assert_eq!(names, ["sensor_filter"], "{notes:#?}");
    assert!(
        notes
            .iter()
            .any(|n| n.contains("counts as no lower than 0 %")),
        "{notes:#?}"
    );
    let (raw, raw_notes) = named(&["--raw-diverged-scores"]);
    assert!(raw.is_empty(), "{raw:?}");
    assert!(!raw_notes.iter().any(|n| n.contains("no lower than 0 %")));
}
