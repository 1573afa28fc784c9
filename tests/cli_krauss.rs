//! The Krauss ruler arm end to end (docs/realdata.md): its real logs
//! (`../shared/realdata/krauss-slfr/`, device counts, a position loop) ingested through its
//! profile, identified on the ten swept sines with the rig file's loop (`[controller]`)
//! replayed around the simulated arm and scored on the
//! held-out steps and fixed sines, then diagnosed as a campaign. The bands are around what
//! the release build measures, wide enough for the optimiser's path to move, narrow enough
//! that a fitter that stops explaining the real arm fails here.

mod common;
use common::{json, tmpdir};

use std::path::{Path, PathBuf};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The logs ingested with the Krauss profile (no controller keys: the rig file's loop applies).
fn ingested(tag: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = root.join("../shared/realdata/krauss-slfr");
    assert!(
        data.is_dir(),
        "{} is absent: the real-data tests need the shared data folder",
        data.display()
    );
    let out = tmpdir(tag).join("runs");
    let _ = std::fs::remove_dir_all(&out);
    let mut args: Vec<String> = vec!["ingest".into()];
    let mut files: Vec<String> = std::fs::read_dir(&data)
        .unwrap()
        .map(|e| s(&e.unwrap().path()).to_string())
        .filter(|p| p.ends_with(".txt"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 16, "{files:?}");
    args.extend(files);
    let profile = root.join("ingest/profiles/krauss-slfr.toml");
    args.extend(["--profile".into(), s(&profile).into()]);
    args.extend(["--out".into(), s(&out).into()]);
    let a: Vec<&str> = args.iter().map(|x| x.as_str()).collect();
    let o = common::run(&a);
    common::ok(&o);
    out
}

fn rig() -> String {
    s(&Path::new(env!("CARGO_MANIFEST_DIR")).join("simulate/rigs/krauss-slfr.toml")).to_string()
}

fn identify(runs: &Path, effects: Option<&str>) -> serde_json::Value {
    let mut args: Vec<String> = vec!["identify".into()];
    for i in 1..=10 {
        args.push(s(&runs.join(format!("swept{i}-0-10hz.parquet"))).into());
    }
    args.extend(["--rig".into(), rig(), "--json".into(), "--validate".into()]);
    for r in [
        "step1",
        "step2",
        "step3",
        "fixed1-5hz",
        "fixed2-5hz",
        "fixed3-5hz",
    ] {
        args.push(s(&runs.join(format!("{r}.parquet"))).into());
    }
    if let Some(e) = effects {
        args.extend(["--effects".into(), e.into()]);
    }
    let a: Vec<&str> = args.iter().map(|x| x.as_str()).collect();
    json(&a)
}

fn num(v: &serde_json::Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{what}: not a number: {v}"))
}

#[test]
fn identify_on_the_swept_sines_predicts_the_held_out_steps_and_sines() {
    let runs = ingested("krauss-identify");
    // The free-link modal model alone (the gain, the hub and the first mode fitted).
    let plain = identify(&runs, None);
    let plain_held = num(&plain["validation"]["fit_percent"], "plain held-out fit");
    // With joint friction (measured: 87.2 % on the sweeps, 91.5 % held out; without it
    // -26 % and 5 %).
    let fit = identify(&runs, Some("joint_friction"));
    let est = num(&fit["fit_percent"], "fit %");
    let held = num(&fit["validation"]["fit_percent"], "held-out fit %");
    assert!(est > 80.0, "swept sines fitted to {est:.1} %");
    assert!(
        held > 85.0,
        "held-out steps and sines predicted to {held:.1} %"
    );
    assert!(
        held - plain_held > 40.0,
        "friction's held-out gain {:.1} points ({plain_held:.1} → {held:.1} %)",
        held - plain_held
    );
    let v = fit["validation"]["runs"].as_array().unwrap();
    assert_eq!(v.len(), 6, "{v:?}");
    for b in v {
        let f = num(&b["fit_percent"], "run fit %");
        let f0 = num(&b["fit_percent_start"], "run start fit %");
        assert!(f > 80.0 && f > f0, "{b}");
    }
    // The parameters, in bands around the measured values (gain 1.03, first mode 2.49 Hz in
    // the paper's formulation, viscous 0.071 per count/s: the motor's back-EMF and amplifier).
    let p = &fit["params"];
    let g = num(&p["command_gain"], "command_gain");
    assert!((0.8..1.3).contains(&g), "command_gain {g}");
    let f1 = num(&p["mode1_hz"], "mode1_hz");
    assert!((2.3..2.7).contains(&f1), "mode1_hz {f1}");
    let cv = num(&p["friction_viscous_nms"], "friction_viscous_nms");
    assert!((0.05..0.1).contains(&cv), "friction_viscous_nms {cv}");
}

#[test]
fn diagnose_names_joint_friction_on_the_real_arm() {
    let runs = ingested("krauss-diagnose");
    let d = json(&["diagnose", s(&runs), "--rig", &rig(), "--json"]);
    let base = num(&d["baseline"]["fit_percent"], "baseline held-out fit %");
    let fin = num(&d["final"]["fit_percent"], "final held-out fit %");
    // Measured: -32.6 % → 86.4 %, joint friction's own gain -32.6 → 52.8 %.
    assert!((-70.0..10.0).contains(&base), "baseline {base:.1} %");
    assert!(fin > 80.0, "final {fin:.1} %");
    let named: Vec<&str> = d["effects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["name"].as_str().unwrap())
        .collect();
    assert_eq!(named, ["joint_friction"], "{}", d["finding"]);
    let e = &d["effects"][0]["gain"];
    let gain = num(&e["fit_percent_after"], "after") - num(&e["fit_percent_before"], "before");
    assert!(
        gain > 50.0,
        "joint friction's held-out gain {gain:.1} points"
    );
    assert!(
        d["finding"]
            .as_str()
            .unwrap()
            .contains("free-link baseline"),
        "{}",
        d["finding"]
    );
    // What the rig cannot have is said so, not screened.
    for r in d["rejected"].as_array().unwrap() {
        let name = r["name"].as_str().unwrap();
        let why = r["why"].as_str().unwrap();
        if ["contact_separation", "sensor_filter"].contains(&name) {
            assert!(why.starts_with("not applicable"), "{name}: {why}");
        } else {
            assert!(!why.starts_with("not applicable"), "{name}: {why}");
        }
    }
    // No signature can read these logs (no force, no joint rate, no run-format steps):
    // the note says the candidates were screened by their fit instead.
    let notes = d["notes"].as_array().unwrap();
    assert!(
        notes.iter().any(|n| n
            .as_str()
            .unwrap()
            .contains("screened by their fit every round")),
        "{notes:?}"
    );
}
