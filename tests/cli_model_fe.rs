//! Process-boundary tests of `flexarm model --fe N` (cli.md, issue 30 item 4), against the
//! exact roots of Eq. 2 for the paper's rig (NOTES.md item 5: free 23.68, 82.45 Hz, locked
//! 16.52, 56.76 Hz) and the paper's formulation's own numbers (free 32.1, 117.7 Hz; locked
//! 18.5, 102.3, 169.6 Hz; critical K_f 0.0703 at K_v = 0.05).

mod common;
use common::{json, run, tmpdir};

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn fe_json_has_the_exact_frequencies_and_the_formulations() {
    let dir = tmpdir("model-fe");
    let fig = dir.join("step.svg");
    let v = json(&[
        "model",
        "--rig",
        "paper",
        "--fe",
        "40",
        "--figure",
        fig.to_str().unwrap(),
        "--json",
    ]);
    let fe = &v["fe"];
    assert_eq!(fe["elements"].as_u64(), Some(40));
    let free = floats(&fe["free_hz"]);
    let locked = floats(&fe["locked_hz"]);
    assert!(free.len() >= 4 && locked.len() >= 4);
    assert!(free.windows(2).all(|w| w[0] < w[1]) && locked.windows(2).all(|w| w[0] < w[1]));
    for (f, want) in free.iter().zip([23.68, 82.45, 223.94]) {
        assert!(rel(*f, want) < 1e-3, "free {f} vs {want}");
    }
    for (f, want) in locked.iter().zip([16.52, 56.76, 144.79]) {
        assert!(rel(*f, want) < 1e-3, "locked {f} vs {want}");
    }
    let paper = &v["formulations"]["paper"];
    let pf = floats(&paper["free_hz"]);
    let pl = floats(&paper["locked_hz"]);
    assert!(
        (pf[0] - 32.1).abs() < 0.1 && (pf[1] - 117.7).abs() < 0.1,
        "{pf:?}"
    );
    assert!(
        (pl[0] - 18.5).abs() < 0.1 && (pl[1] - 102.3).abs() < 0.1,
        "{pl:?}"
    );
    let err = floats(&paper["locked_error_pct"]);
    assert!((err[0] - 100.0 * (pl[0] / locked[0] - 1.0)).abs() < 1e-9);
    let cons = &v["formulations"]["consistent"];
    let cf = floats(&cons["free_hz"]);
    assert!(
        rel(cf[0], free[0]) < 1e-3 && rel(cf[1], free[1]) < 1e-3,
        "{cf:?}"
    );
    let cl = floats(&cons["locked_hz"]);
    assert!(
        (cl[0] - 16.58).abs() < 0.01 && (cl[1] - 58.11).abs() < 0.01,
        "{cl:?}"
    );
    let kf = &v["critical_kf"];
    assert_eq!(kf["kv"].as_f64(), Some(0.05));
    let p = kf["paper"].as_f64().unwrap();
    assert!((p - 0.0703).abs() < 1e-3, "paper {p}");
    let c = kf["consistent"].as_f64().unwrap();
    assert!((c - 0.211).abs() < 2e-3, "consistent {c}");
    for k in ["fe_2_modes", "fe_3_modes"] {
        let x = kf[k].as_f64().unwrap();
        assert!((0.215..0.235).contains(&x), "{k} {x}");
    }
    let svg = std::fs::read_to_string(&fig).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    for label in ["FE, 40 elements", "paper (Appendix A)", "consistent"] {
        assert!(svg.contains(label), "figure lacks {label}");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn fe_text_names_models_errors_and_gains() {
    let o = run(&["model", "--rig", "paper", "--fe", "12", "--kv", "0.05"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "finite-element link: 12",
        "FE free-motion (Hz): 23.68, 82.45",
        "FE locked contact (Hz): 16.52, 56.76",
        "paper (Appendix A)",
        "consistent (hub on root slope)",
        "critical K_f under Eq. 9 (K_v = 0.05",
        "FE, 2 lowest locked modes",
        "%)",
    ] {
        assert!(text.contains(needle), "missing `{needle}` in:\n{text}");
    }
}

#[test]
fn fe_bad_input_is_named() {
    let o = run(&["model", "--rig", "paper", "--fe", "1"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--fe 1") && err.contains("at least 2"),
        "{err}"
    );

    let o = run(&["model", "--rig", "rigid", "--fe", "10"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--fe") && err.contains("[beam]"), "{err}");

    let dir = tmpdir("model-fe-bad");
    let rig = dir.join("nobeam.toml");
    std::fs::write(
        &rig,
        "name = \"nobeam\"\nhub_inertia_kg_m2 = 1e-3\n[sensor]\nmass_kg = 1e-3\nstiffness_n_per_m = 7000.0\n",
    )
    .unwrap();
    let fig = dir.join("never.svg");
    let o = run(&[
        "model",
        "--rig",
        rig.to_str().unwrap(),
        "--fe",
        "10",
        "--figure",
        fig.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("nobeam") && err.contains("[beam]"), "{err}");
    assert!(!fig.exists(), "nothing partial is written");

    let o = run(&[
        "model",
        "--rig",
        "paper",
        "--fe",
        "4",
        "--fe-locked-modes",
        "0",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--fe-locked-modes"));
    let o = run(&["model", "--rig", "paper", "--kv", "0.1"]);
    assert!(!o.status.success(), "--kv without --fe is refused");
}
