//! A rig file's `[controller]`: the same discrete loop as a run's `controller_*` metadata
//! (the same filter, sample for sample), and every bad key refused naming the file and the
//! key.

use flexarm_simulate::controller::DiscreteController;
use flexarm_simulate::rig::{ControllerReference, Rig};

const KRAUSS: &str = include_str!("../rigs/krauss-slfr.toml");

#[test]
fn the_rig_files_loop_is_the_runs_metadata_loop() {
    let rig = Rig::from_toml_str(KRAUSS, "krauss-slfr.toml").unwrap();
    let c = rig.controller.as_ref().expect("[controller]");
    assert_eq!(
        c.reference,
        ControllerReference::Column("command_requested_counts".into())
    );
    let meta = c.metadata();
    let get = |k: &str| {
        meta.iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.as_str())
    };
    assert_eq!(get("controller"), Some("discrete"));
    assert_eq!(
        get("controller_num"),
        Some("2.9667286051580546 -2.8901177211136915")
    );
    assert_eq!(get("controller_den"), Some("1 -0.956763055693024"));
    assert_eq!(get("controller_output_min"), Some("-200"));
    // Written back, it reads the same.
    let back = Rig::from_toml_str(&rig.to_toml_string(), "back.toml").unwrap();
    assert_eq!(back.controller, rig.controller);
    // And it is the filter a run's metadata makes: the same first-order lag step response
    // (b0 = 2.9667, the pole 0.9568 and the zero 0.9742 of docs/realdata.md).
    let n = 50;
    let column = |_: &str| Some(vec![1.0; n]);
    let k = DiscreteController::from_metadata(&meta, &column).unwrap();
    assert_eq!((k.output_min, k.output_max), (Some(-200.0), Some(200.0)));
    let mut mem = k.memory();
    // The reference column is 1 throughout; feed back θ = 0: the error is 1.
    let y: Vec<f64> = (0..n).map(|i| k.step(&mut mem, i, 0.0, 0.0, 0.0)).collect();
    let (b0, b1, a1) = (2.9667286051580546, -2.8901177211136915, -0.956763055693024);
    let mut prev = (0.0, 0.0); // (e[k-1], y[k-1])
    for (i, yk) in y.iter().enumerate() {
        let want = b0 * 1.0 + b1 * prev.0 - a1 * prev.1;
        assert!((yk - want).abs() < 1e-12, "sample {i}: {yk} vs {want}");
        prev = (1.0, want);
    }
}

#[test]
fn bad_controller_tables_name_the_file_and_the_key() {
    let with = |table: &str| format!("{KRAUSS_HEAD}\n[controller]\n{table}\n");
    for (table, key) in [
        (
            "num = [1.0]\nden = [0.0, 1.0]\nreference = 0.0\nfeedback = \"theta\"",
            "den",
        ),
        (
            "num = [1.0]\nden = [1.0]\nreference = 0.0\nfeedback = \"angle\"",
            "feedback",
        ),
        (
            "num = [1.0]\nden = [1.0]\nreference = 0.0\nfeedback = \"theta\"\noutput_min = 5.0\noutput_max = 1.0",
            "output_min",
        ),
        ("num = [1.0]\nden = [1.0]\nfeedback = \"theta\"", "reference"),
        (
            "num = [1.0]\nden = [1.0]\nreference = 0.0\nfeedback = \"theta\"\ngain = 2.0",
            "gain",
        ),
    ] {
        let e = Rig::from_toml_str(&with(table), "lab.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("lab.toml") && e.contains(key), "{table}: {e}");
    }
}

/// The Krauss rig file without its tables (a rig to append one to).
const KRAUSS_HEAD: &str = r#"name = "x"
sample_period_s = 0.002
hub_inertia_kg_m2 = 2.0e-3

[beam]
length_m = 0.5
width_m = 0.025
thickness_m = 0.8e-3
mass_kg = 0.0785
youngs_modulus_pa = 200e9
"#;
