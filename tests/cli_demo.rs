//! `flexarm demo` end to end: the README's main job, checked against the paper's numbers and
//! the generator's truth; the demo runs through the batch pipeline, whose outputs are checked
//! here, and a second run with the same seed skips the pipeline's work.

use std::process::Command;

#[test]
fn demo_runs_end_to_end_and_its_numbers_match_the_paper() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let o = Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args(["demo", "--json", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "demo failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    // Table 2 from Table 1 through Eq. 2, within the 0.5 % of issue 2.
    assert!(s["table2_worst_rel_dev"].as_f64().unwrap() < 0.005, "{s}");
    // The locked-contact critical gain at K_v = 0.05 (NOTES.md: about 0.07).
    let kf = s["critical_kf"]["locked_linear"].as_f64().unwrap();
    assert!((kf - 0.0704).abs() < 5e-4, "{kf}");
    // Every generated run was read back through the MCAP reader and written as Parquet.
    let runs = s["campaign"]["runs"].as_u64().unwrap();
    assert!(runs >= 5);
    assert_eq!(s["ingest"]["runs"].as_u64().unwrap(), runs);
    let tables_dir = std::path::PathBuf::from(s["ingest"]["tables"].as_str().unwrap());
    assert!(tables_dir.starts_with(&out));
    let tables = std::fs::read_dir(&tables_dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "parquet")
        })
        .count() as u64;
    assert_eq!(tables, runs);
    // The pipeline's outputs: report with figures, replay MCAP, JSON + TOML parameter files,
    // the summary.
    let p = &s["pipeline"];
    for k in ["report", "mcap"] {
        assert!(
            std::path::Path::new(p[k].as_str().unwrap()).is_file(),
            "{k}: {p}"
        );
    }
    let camp = out.join("pipeline").join("as-measured");
    assert_eq!(p["fit_stage"], "diagnose");
    assert!(camp.join("diagnose/params.json").is_file());
    assert!(camp.join("diagnose/params.toml").is_file());
    assert!(camp.join("diagnose/report/report.html").is_file());
    assert!(out.join("pipeline/summary.parquet").is_file());
    assert!(
        p["stages"]
            .as_array()
            .unwrap()
            .iter()
            .all(|st| st["action"] == "ran"),
        "{p}"
    );
    // The fitted first mode against the generator's truth (read only here).
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("truth.json")).unwrap()).unwrap();
    // Diagnosis against the hidden effects: every effect it names was hidden (no false
    // positive on this campaign), and the strongest ones, contact separation and friction,
    // are among them; the extended model fits the held-out runs better than the baseline.
    let hidden: Vec<&str> = truth["effects_on"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let named: Vec<&str> = p["fit"]["effects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for n in &named {
        assert!(hidden.contains(n), "{n} named but not hidden ({hidden:?})");
    }
    for h in ["contact_separation", "joint_friction"] {
        assert!(named.contains(&h), "{h} not named: {named:?}");
    }
    let before = p["fit"]["fit_percent_before"].as_f64().unwrap();
    let after = p["fit"]["fit_percent"].as_f64().unwrap();
    assert!(after > before + 10.0, "{before} -> {after}");
    let est = p["fit"]["params"]["mode1_hz"].as_f64().unwrap();
    let tru = truth["params"]["mode1_hz"].as_f64().unwrap();
    assert!(
        (est / tru - 1.0).abs() < 0.01,
        "mode1_hz {est} vs truth {tru}"
    );
    // The force loop: the rig's locked-linear limit is the paper's (Eq. 8-9), and the fitted
    // model (with its damping, friction and contact) was replayed to a finite limit.
    let ck = &p["stability"]["critical_kf"];
    assert!(
        (ck["rig_locked_linear"].as_f64().unwrap() - 0.0704).abs() < 5e-4,
        "{ck}"
    );
    let fitted = ck["fitted"].as_f64().unwrap();
    assert!(fitted > 0.0 && fitted <= 1.0, "{ck}");
    // The spectrum of the free runs finds the first free mode of Appendix A (32.07 Hz).
    let res = s["spectrum"]["resonances"].as_array().unwrap();
    assert!(
        res.iter()
            .any(|r| (r["hz"].as_f64().unwrap() - 32.07).abs() < 0.03 * 32.07),
        "{res:?}"
    );
    // The step runs show the paper's delay: force arrives 5-20 ms after the torque step
    // while the joint has already turned.
    let steps = s["steps"].as_array().unwrap();
    assert!(!steps.is_empty());
    for st in steps {
        let d = st["force_delay_s"].as_f64().unwrap();
        assert!((0.005..0.020).contains(&d), "{st}");
        assert!(st["theta_at_force_rad"].as_f64().unwrap() > 1e-3, "{st}");
    }
    // Summary files are written whole, the truth file lies outside the campaign folder.
    assert!(out.join("summary.json").is_file() && out.join("summary.md").is_file());
    assert!(out.join("truth.json").is_file());
    assert!(!out.join("campaign").join("truth.json").exists());
    // Again with the same seed: the campaign is byte-identical, the pipeline skips it all.
    let o = Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args(["demo", "--json", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s2: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let st = s2["pipeline"]["stages"].as_array().unwrap();
    assert!(st.iter().all(|st| st["action"] == "skipped"), "{st:?}");
    assert_eq!(s2["pipeline"]["fit"], s["pipeline"]["fit"]);
}
