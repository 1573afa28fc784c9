//! `identify --free +NAME` (the default parameters and NAME) on campaigns of drawn rigs
//! (`datasets generate --rig-spread`: EI ×0.5–2, sensor stiffness ×0.5–2, hub inertia
//! ×0.8–1.25, drawn per seed, the modes solved for the drawn hub). The fit starts from the
//! paper's rig file and never sees the truth file; with the hub inertia freed, its mode
//! shapes follow it (`simulate/src/hub_shapes.rs`), and the modes, the sensor stiffness and
//! the hub come back within the identify tolerances (docs/foreign-sweeps.md: 15 of 20 seeds
//! of the sweep; these three are among them).

mod common;
use common::{json_file, ok, run, stdout_json, tmpdir};

const RUNS: &str = "free_random:1,torque_ramp:1,step:1,closed_loop:2,open_then_closed:1";

#[test]
fn the_hub_inertia_freed_beside_the_defaults_brings_drawn_rigs_back() {
    let base = tmpdir("free-hub");
    for seed in [4u64, 12, 17] {
        let out = base.join(format!("s{seed}"));
        let truth = base.join(format!("s{seed}.truth.json"));
        let o = run(&[
            "datasets",
            "generate",
            "--rig-spread",
            "--seed",
            &seed.to_string(),
            "--runs",
            RUNS,
            "--out",
            out.to_str().unwrap(),
            "--truth-out",
            truth.to_str().unwrap(),
        ]);
        ok(&o);
        let t = json_file(&truth);
        let drawn = t["rig_drawn"]["hub_inertia_factor"].as_f64().unwrap();
        let o = run(&[
            "identify",
            out.to_str().unwrap(),
            "--rig",
            "paper",
            "--free",
            "+hub_inertia_kg_m2",
            "--json",
        ]);
        ok(&o);
        let v = stdout_json(&o);
        for (name, tol) in [
            ("mode1_hz", 0.01),
            ("mode2_hz", 0.01),
            ("sensor_stiffness_n_per_m", 0.03),
            ("hub_inertia_kg_m2", 0.01),
        ] {
            let got = v["params"][name].as_f64().unwrap();
            let want = t["params"][name].as_f64().unwrap();
            assert!(
                (got / want - 1.0).abs() < tol,
                "seed {seed} (hub ×{drawn:.3}) {name}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn plus_names_and_plain_names_together_are_refused() {
    let base = tmpdir("free-hub-mixed");
    let out = base.join("c");
    let truth = base.join("c.truth.json");
    common::generate(&out, &truth, 3, "free_random:1", None);
    let o = run(&[
        "identify",
        out.to_str().unwrap(),
        "--rig",
        "paper",
        "--free",
        "+hub_inertia_kg_m2,mode1_hz",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--free") && err.contains('+'), "{err}");
}
