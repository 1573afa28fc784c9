//! Process-boundary tests of `flexarm datasets generate --generator fe` and `--rig-spread`:
//! the flags, the truth file's keys, the run metadata, and the refusals (each names the
//! option or the rig and what is wrong; nothing is written).

mod common;
use common::{json_file, ok, run, stdout_json, tmpdir};
use std::path::Path;

fn generate(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "datasets",
        "generate",
        "--seed",
        "4",
        "--runs",
        "free_random:1,step:1",
        "--effects",
        "modal_damping,contact_separation",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn fe_campaign_truth_and_metadata_through_the_binary() {
    let base = tmpdir("ds-fe");
    let out = base.join("fe");
    let o = generate(&out, &["--generator", "fe", "--fe-elements", "16"]);
    ok(&o);
    let v = stdout_json(&o);
    assert_eq!(v["generator"], "fe");
    assert_eq!(v["runs"], 2);
    let t = json_file(Path::new(v["truth"].as_str().unwrap()));
    assert_eq!(t["generator"], "fe");
    assert_eq!(t["fe"]["elements"], 16);
    assert!(t["fe"]["fe_modes"].is_null(), "full FE: {}", t["fe"]);
    let on: Vec<&str> = t["effects_on"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e.as_str().unwrap())
        .collect();
    assert!(on.contains(&"hub_root_coupling"), "{on:?}");
    assert!(on.contains(&"contact_separation") && on.contains(&"modal_damping"));
    let shows = t["fe"]["third_mode"]["shows"].as_bool().unwrap();
    assert_eq!(on.contains(&"unmodeled_mode"), shows);
    assert_eq!(t["params"].get("mode3_hz").is_some(), shows);
    // The contract's names, Eq. 2 in the sense of Table 2 (≈ 23.68 and 82.45 Hz for paper).
    let f1 = t["params"]["mode1_hz"].as_f64().unwrap();
    let f2 = t["params"]["mode2_hz"].as_f64().unwrap();
    assert!(
        (f1 - 23.68).abs() < 0.01 && (f2 - 82.45).abs() < 0.01,
        "{f1} {f2}"
    );
    assert!(t.get("rig_drawn").is_none());
    let csv = std::fs::read_to_string(out.join("step-01.csv")).unwrap();
    for line in [
        "# generator_model: fe",
        "# fe_elements: 16",
        "# fe_modes: full",
        "# experiment: step",
    ] {
        assert!(csv.lines().any(|l| l == line), "no `{line}` in step-01.csv");
    }
    // Reduced, with a drawn rig.
    let out = base.join("fe-k3");
    let o = generate(
        &out,
        &["--generator", "fe", "--fe-modes", "3", "--rig-spread"],
    );
    ok(&o);
    let t = json_file(Path::new(stdout_json(&o)["truth"].as_str().unwrap()));
    assert_eq!(t["fe"]["elements"], 12);
    assert_eq!(t["fe"]["fe_modes"], 3);
    assert_eq!(t["fe"]["free_hz"].as_array().unwrap().len(), 3);
    let d = &t["rig_drawn"];
    for key in [
        "youngs_modulus_pa",
        "sensor_stiffness_n_per_m",
        "hub_inertia_kg_m2",
        "undamped",
    ] {
        assert!(!d[key].is_null(), "rig_drawn.{key}: {d}");
    }
    assert_eq!(
        t["params"]["sensor_stiffness_n_per_m"],
        d["sensor_stiffness_n_per_m"]
    );
    let csv = std::fs::read_to_string(out.join("step-01.csv")).unwrap();
    assert!(csv.lines().any(|l| l == "# fe_modes: 3"));
    // The drawn rig's values stay out of the run files.
    assert!(!csv.contains(&d["youngs_modulus_pa"].to_string()));
    std::fs::remove_dir_all(&base).ok();
}

#[test]
fn bad_generator_options_are_refused_and_nothing_is_written() {
    let base = tmpdir("ds-fe-bad");
    let rig_file = base.join("no-beam.toml");
    std::fs::write(
        &rig_file,
        "name = \"bench-hub\"\nhub_inertia_kg_m2 = 0.002\n",
    )
    .unwrap();
    let rig_arg = rig_file.to_str().unwrap().to_string();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["--generator", "fe", "--fe-elements", "1"],
            vec!["--fe-elements", "at least 2"],
        ),
        (
            vec!["--generator", "fe", "--fe-modes", "0"],
            vec!["--fe-modes"],
        ),
        (vec!["--fe-modes", "2"], vec!["contradictory", "--fe-modes"]),
        (
            vec!["--fe-elements", "20"],
            vec!["contradictory", "--fe-elements"],
        ),
        (
            vec!["--generator", "fe", "--rig", &rig_arg],
            vec!["bench-hub", "no-beam.toml", "[beam]", "youngs_modulus_pa"],
        ),
        (vec!["--generator", "beam"], vec!["--generator"]),
    ];
    for (i, (extra, words)) in cases.iter().enumerate() {
        let out = base.join(format!("c{i}"));
        let o = generate(&out, extra);
        assert!(!o.status.success(), "{extra:?} accepted");
        let err = String::from_utf8_lossy(&o.stderr);
        for w in words {
            assert!(err.contains(w), "{extra:?}: `{w}` not in: {err}");
        }
        assert!(!out.exists(), "{extra:?}: {} written", out.display());
        assert!(!base.join(format!("c{i}.truth.json")).exists());
    }
    let left: Vec<_> = std::fs::read_dir(&base)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 1, "only the rig file: {left:?}");
    std::fs::remove_dir_all(&base).ok();
}

#[test]
fn regress_runs_a_case_on_both_generators_and_reports_each() {
    let base = tmpdir("ds-fe-regress");
    let set = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/regress/v2.toml");
    let o = run(&[
        "datasets",
        "regress",
        "--set",
        set.to_str().unwrap(),
        "--slice",
        "fast",
        "--max",
        "2",
        "--json",
        "--work",
        base.join("work").to_str().unwrap(),
    ]);
    ok(&o);
    let v = stdout_json(&o);
    assert_eq!(v["pass"], true, "{v}");
    // The first case of the fast slice, on each generator, against the committed baseline.
    let results = v["results"].as_object().unwrap();
    let keys: Vec<&String> = results.keys().collect();
    assert_eq!(keys, ["baseline-s11@fe", "baseline-s11@modal"]);
    assert_eq!(results["baseline-s11@fe"]["generator"], "fe");
    for g in ["modal", "fe"] {
        assert_eq!(v["generators"][g]["cases"], 1, "{}", v["generators"]);
        assert_eq!(v["generators"][g]["pass"], true);
        assert!(v["generators"][g]["checks"].as_u64().unwrap() >= 3);
    }
    // The paper's formulation fitted to FE data misses Eq. 2's first frequency by far more
    // than on the modal generator's campaign of the same seed.
    let err = |k: &str| results[k]["rel_err"]["mode1_hz"].as_f64().unwrap();
    assert!(err("baseline-s11@fe") > 100.0 * err("baseline-s11@modal"));
    std::fs::remove_dir_all(&base).ok();
}
