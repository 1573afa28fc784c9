//! `flexarm identify` end to end on a generated campaign: cli.md keys, the parameter file,
//! and `stability --params` / `simulate --params` reading it.

mod common;
use common::{flexarm, ok};

#[test]
fn identify_writes_cli_keys_and_a_usable_param_file() {
    let dir = tempfile::tempdir().unwrap();
    let camp = dir.path().join("camp");
    let truth = dir.path().join("truth.json");
    common::generate(&camp, &truth, 3, "free_random:1,step:1", None);
    let fit = dir.path().join("fit.json");
    let out = flexarm()
        .arg("identify")
        .arg(&camp)
        .args(["--rig", "paper", "--free", "mode1_hz,mode2_hz", "--json"])
        .arg("--horizons")
        .args([
            "--nelder-mead-iters",
            "0",
            "--lm-iters",
            "6",
            "--params-out",
        ])
        .arg(&fit)
        .output()
        .unwrap();
    ok(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in ["status", "fit_percent", "params", "intervals_95"] {
        assert!(v.get(k).is_some(), "missing {k}: {v}");
    }
    // How the start was found: from the free run's and the step's resonances, or the rig
    // file kept, with the measured frequencies either way.
    let start = &v["start"];
    assert!(
        ["data", "rig"].contains(&start["source"].as_str().unwrap_or("")),
        "{start}"
    );
    assert!(!start["features"].as_array().unwrap().is_empty(), "{start}");
    // --horizons: the fitted model predicts its own runs 20 ms and 100 ms ahead.
    let hz = v["horizons"].as_array().expect("horizons");
    let at: Vec<(f64, f64)> = hz
        .iter()
        .map(|h| {
            (
                h["horizon_s"].as_f64().unwrap(),
                h["fit_percent"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(at.len(), 2, "{at:?}");
    assert!((at[0].0 - 0.02).abs() < 1e-12 && (at[1].0 - 0.1).abs() < 1e-12);
    assert!(at[0].1 > 80.0, "20 ms ahead: {at:?}");
    // The truth (read only here): no hidden effects, so the rig's table frequencies.
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(&truth).unwrap()).unwrap();
    for k in ["mode1_hz", "mode2_hz"] {
        let est = v["params"][k].as_f64().unwrap();
        let tru = t["params"][k].as_f64().unwrap();
        assert!((est / tru - 1.0).abs() < 0.01, "{k}: {est} vs {tru}");
        let iv = v["intervals_95"][k].as_array().expect("interval");
        assert!(iv[0].as_f64().unwrap() < est && est < iv[1].as_f64().unwrap());
    }
    let pf: serde_json::Value = serde_json::from_slice(&std::fs::read(&fit).unwrap()).unwrap();
    assert_eq!(pf["rig"], "paper");
    assert_eq!(pf["inputs"].as_array().unwrap().len(), 2);
    let out = flexarm()
        .args([
            "stability",
            "--kv",
            "0.05",
            "--fd",
            "1.0",
            "--json",
            "--params",
        ])
        .arg(&fit)
        .output()
        .unwrap();
    ok(&out);
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(s["critical_kf"].get("fitted").is_some(), "{s}");
    assert!(s["critical_kf"]["locked_linear"].as_f64().unwrap() > 0.0);
    let out = flexarm()
        .args([
            "simulate",
            "--law",
            "step",
            "--torque-nm",
            "0.5",
            "--duration-s",
            "0.5",
        ])
        .arg("--json")
        .arg("--params")
        .arg(&fit)
        .output()
        .unwrap();
    ok(&out);
    // A broken file is refused, naming the file.
    std::fs::write(&fit, "{").unwrap();
    let out = flexarm()
        .args(["stability", "--json", "--params"])
        .arg(&fit)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("fit.json"));
}

/// A hidden 3 ms delay makes the campaign's explicit force loop (K_f = 0.04, above the
/// delayed loop's critical gain) diverge to 10⁹ N and beyond. identify says so per run, fits
/// each diverged run up to the onset, and still finds the delay within half a sample.
#[test]
fn identify_cuts_diverged_force_loops_at_the_onset_and_finds_the_delay() {
    let (v, t) = generate_and_identify(
        3,
        "step:1,closed_loop:2",
        "actuation_delay:delay=0.003",
        "actuation_delay",
    );
    let notes: Vec<&str> = v["notes"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|n| n.as_str())
        .filter(|n| n.contains("diverged"))
        .collect();
    assert_eq!(notes.len(), 2, "one note per closed-loop run: {notes:?}");
    assert!(notes.iter().all(|n| n.contains("closed_loop")), "{notes:?}");
    let tru = t["params"]["actuation_delay_s"].as_f64().unwrap();
    let est = v["params"]["actuation_delay_s"].as_f64().unwrap();
    assert!((est - tru).abs() < 0.5e-3, "delay {est} vs {tru}");
    assert!(
        v["fit_percent"].as_f64().unwrap() > 80.0,
        "{}",
        v["fit_percent"]
    );
    check_correlated(&v);
}

/// `correlated`: pairs with |r| ≥ 0.95 of free parameters with intervals, largest first, each
/// with a note.
fn check_correlated(v: &serde_json::Value) -> Vec<(String, String, f64)> {
    let corr = v["correlated"].as_array().expect("correlated");
    let mut last = 1.0;
    let mut out = Vec::new();
    for c in corr {
        let r = c["r"].as_f64().unwrap();
        assert!(
            (0.95..=1.0 + 1e-9).contains(&r.abs()) && r.abs() <= last + 1e-12,
            "{c}"
        );
        last = r.abs();
        for k in ["a", "b"] {
            let name = c[k].as_str().unwrap();
            assert!(v["intervals_95"].get(name).is_some(), "{name}: {c}");
        }
        let (a, b) = (c["a"].as_str().unwrap(), c["b"].as_str().unwrap());
        let note = format!("{a} and {b} are correlated");
        assert!(
            v["notes"]
                .as_array()
                .unwrap()
                .iter()
                .any(|n| n.as_str().unwrap().starts_with(&note)),
            "{note}"
        );
        out.push((a.to_string(), b.to_string(), r));
    }
    out
}

/// Torque steps turn the joint one way at moderate speed, where Coulomb friction τ_c·sign(θ̇)
/// and viscous b·θ̇ are nearly collinear: the fit must say that the two estimates trade off
/// (negatively correlated), not only give each an interval. With one `free_random` run for
/// the modes: on steps and a ramp alone they are barely excited, and the fit (19 % with the
/// coordinate-wise stage-1 friction grid, 37 % with the joint one; modes 50–85 % off) says
/// nothing about the friction's trade-off in particular (r = −0.98 before, a mode pair
/// after); with it every parameter comes out within 0.5 %, r = −0.999.
#[test]
fn identify_reports_the_coulomb_viscous_trade_off_of_step_runs() {
    let (v, _) = generate_and_identify(
        5,
        "step:2,torque_ramp:1,free_random:1",
        "joint_friction,modal_damping",
        "joint_friction,modal_damping",
    );
    let pairs = check_correlated(&v);
    let cv = pairs.iter().find(|(a, b, _)| {
        let mut n = [a.as_str(), b.as_str()];
        n.sort();
        n == ["friction_coulomb_nm", "friction_viscous_nms"]
    });
    let (_, _, r) = cv.unwrap_or_else(|| panic!("no Coulomb–viscous pair in {pairs:?}"));
    assert!(*r < -0.95, "{r}");
}

/// `datasets generate` (seed, runs, hidden effects) then `identify --effects fitted --json`:
/// the identify JSON and the truth file.
fn generate_and_identify(
    seed: u64,
    runs: &str,
    hidden: &str,
    fitted: &str,
) -> (serde_json::Value, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let camp = dir.path().join("camp");
    let truth = dir.path().join("truth.json");
    common::generate(&camp, &truth, seed, runs, Some(hidden));
    let v = common::json(&[
        "identify",
        camp.to_str().unwrap(),
        "--rig",
        "paper",
        "--effects",
        fitted,
        "--json",
    ]);
    (v, common::json_file(&truth))
}

/// `--regrid RATIO`: when the open-loop runs cost more than RATIO × n/2, the whole fit again
/// with the other `--friction-grid`, the lower cost kept and said in a note (the campaign of
/// the Coulomb–viscous test: there the coordinate grid's fit costs ×4000 the joint one's);
/// a negative ratio is refused.
#[test]
fn identify_regrid_refits_with_the_other_friction_grid_and_keeps_the_lower_cost() {
    let dir = tempfile::tempdir().unwrap();
    let camp = dir.path().join("camp");
    let truth = dir.path().join("truth.json");
    let runs = "step:2,torque_ramp:1,free_random:1";
    common::generate(&camp, &truth, 5, runs, Some("joint_friction,modal_damping"));
    let c = camp.to_str().unwrap();
    let base = [
        "identify",
        c,
        "--rig",
        "paper",
        "--effects",
        "joint_friction,modal_damping",
    ];
    let v = common::json(&[&base[..], &["--regrid", "0.5", "--json"]].concat());
    let notes: Vec<&str> = v["notes"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|n| n.as_str().filter(|s| s.starts_with("regrid:")))
        .collect();
    assert_eq!(notes.len(), 1, "{:#?}", v["notes"]);
    assert!(notes[0].contains("kept the joint grid's"), "{}", notes[0]);
    // Without it (the default), no second fit.
    let v0 = common::json(&[&base[..], &["--json"]].concat());
    assert!(
        !v0["notes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|n| n.as_str().unwrap().starts_with("regrid:")),
        "{:#?}",
        v0["notes"]
    );
    assert_eq!(v["params"], v0["params"]);
    let o = common::run(&[&base[..], &["--regrid=-1"]].concat());
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--regrid"), "{err}");
}

/// `--no-ridge-search`: the friction ridge search (on by default: its note or its profile
/// line is in every fit's notes where Coulomb and viscous friction are free) does not run,
/// and the parameter file's provenance says so.
/// `flexarm identify` on a 5-run campaign with and without `flag`: by default a note holds
/// `note`, with the flag none does, and the parameter file's `settings.<key>` says which.
fn default_step_turned_off_by(flag: &str, note: &str, key: &str) {
    let dir = tempfile::tempdir().unwrap();
    let camp = dir.path().join("camp");
    let truth = dir.path().join("truth.json");
    common::generate(
        &camp,
        &truth,
        5,
        "step:2,torque_ramp:1,free_random:1",
        Some("joint_friction,modal_damping"),
    );
    let c = camp.to_str().unwrap();
    let ran = |v: &serde_json::Value| {
        v["notes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|n| n.as_str().unwrap().contains(note))
    };
    for (flag, on) in [(None, true), (Some(flag), false)] {
        let pf = dir.path().join(format!("fit-{on}.json"));
        let mut args = vec![
            "identify",
            c,
            "--rig",
            "paper",
            "--effects",
            "joint_friction,modal_damping",
            "--params-out",
            pf.to_str().unwrap(),
            "--json",
        ];
        args.extend(flag);
        let v = common::json(&args);
        assert_eq!(ran(&v), on, "{flag:?}: {:#?}", v["notes"]);
        let p = common::json_file(&pf);
        assert_eq!(p["settings"][key], on, "{flag:?}");
    }
}

#[test]
fn identify_no_ridge_search_skips_the_search_and_records_it() {
    default_step_turned_off_by("--no-ridge-search", "friction ridge search", "ridge_search");
}

#[test]
fn identify_no_static_hold_skips_the_held_lm_and_records_it() {
    default_step_turned_off_by("--no-static-hold", "static level held", "static_hold");
}
