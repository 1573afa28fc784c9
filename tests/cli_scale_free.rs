//! `flexarm identify` on an EMPS-like linear axis (issue 32, item 1): ~100 kg, ~20 N Coulomb,
//! ~200 N·s/m viscous, a −3 N offset, a position loop at 1 kHz, logged as `t, tau_cmd, theta`.
//! Fitted through the binary from the built-in `rigid` rig (the issue's command, which
//! failed with `friction_coulomb_nm = 280139497.5 outside [0, 5]`) and from a rig file that
//! states bounds (`docs/rig-params.md`); a start beyond a stated bound is refused naming
//! both, and a bound the fit ends on is a warning in the JSON.
//!
//! Tolerances as `identify/tests/scale_free.rs`: mass within 2 %, Coulomb within 10 %,
//! viscous within 5 %, the offset within 5 % of Coulomb.

mod common;
use common::{flexarm, ok, stdout_json};

use flexarm_simulate::hybrid::{HybridOptions, HybridSim};
use flexarm_simulate::model::{JointFriction, Measurement};
use flexarm_simulate::rng::Rng;
use flexarm_simulate::{ArmModel, Effects, Law, ModeSource, Rig, TorqueProfile};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The axis's rig: metres and newtons at 1 kHz, a 1 µm encoder, a 16-bit D/A of ≈ 0.011 N.
const EMPS_RIG: &str = r#"name = "emps"
sample_period_s = 0.001
hub_inertia_kg_m2 = 60.0

[signal_chain]
dac_v_per_count = 3.0517578125e-4
amp_a_per_v = 1.0
torque_const_nm_per_a = 35.15
force_v_per_n = 1.0
tacho_v_s_per_rad = 1.0
adc_counts_per_v = 3276.8
encoder_counts_per_rev = 6283185.307179586
"#;

struct Truth {
    mass: f64,
    coulomb: f64,
    viscous: f64,
    offset: f64,
}

/// One 5 s run: mass 90–110 kg, Coulomb 18–22 N (static 1.1×), viscous 180–220 N·s/m, offset
/// −3 N; a 10 Hz PD position loop on the quantised encoder tracking three sines (0.3–1.5 Hz,
/// 2–6 cm, faded in), the command through the D/A. Written as `t, tau_cmd, theta` with no
/// controller metadata, as the benchmark's logs are.
fn emps_csv(seed: u64, dir: &Path) -> (PathBuf, Truth) {
    let mut rng = Rng::new(0xe3b5 ^ seed);
    let truth = Truth {
        mass: rng.range(90.0, 110.0),
        coulomb: rng.range(18.0, 22.0),
        viscous: rng.range(180.0, 220.0),
        offset: -3.0,
    };
    let mut rig = Rig::from_toml_str(EMPS_RIG, "emps.toml").unwrap();
    rig.hub_inertia_kg_m2 = truth.mass;
    let base = ArmModel::from_rig(&rig, ModeSource::Solve, None).unwrap();
    let e = Effects {
        joint_friction: Some(JointFriction::symmetric(
            1.1 * truth.coulomb,
            truth.coulomb,
            truth.viscous,
        )),
        ..Effects::default()
    };
    let mut m = base.with_effects(&rig, e).unwrap();
    m.torque_offset_nm = truth.offset;
    m.measurement = Measurement {
        quantize: true,
        force_noise_n: 0.0,
        theta_noise_rad: 0.0,
        theta_dot_noise_rad_s: 0.0,
        strain_noise: 0.0,
    };
    let (dt, n) = (m.sample_period_s, 5001);
    let waves: Vec<(f64, f64, f64)> = (0..3)
        .map(|i| {
            let f = rng.range(0.3, 0.5) * (1.0 + i as f64);
            (
                rng.range(0.02, 0.06),
                f,
                rng.range(0.0, std::f64::consts::TAU),
            )
        })
        .collect();
    let wc = std::f64::consts::TAU * 10.0;
    let (kp, kd) = (truth.mass * wc * wc, 2.0 * 0.7 * truth.mass * wc);
    let r: Vec<f64> = (0..n)
        .map(|k| {
            let t = k as f64 * dt;
            let x = std::f64::consts::PI * (t / 0.5).min(1.0);
            let (w, wd) = (
                0.5 * (1.0 - x.cos()),
                if t < 0.5 {
                    std::f64::consts::PI * x.sin()
                } else {
                    0.0
                },
            );
            let (mut q, mut qd) = (0.0, 0.0);
            for &(amp, f, ph) in &waves {
                let om = std::f64::consts::TAU * f;
                q += amp * ((om * t + ph).sin() - ph.sin());
                qd += amp * om * (om * t + ph).cos();
            }
            kp * w * q + kd * (w * qd + wd * q)
        })
        .collect();
    let law = Law::PositionLoop {
        profile: TorqueProfile::Samples { torque_nm: r },
        kp,
        kd,
    };
    let tr = HybridSim::new(&m, false, HybridOptions::default())
        .unwrap()
        .run(&law, n, None)
        .unwrap();
    let mut s = String::from("# rig: emps\n# sample_period_s: 0.001\nt,tau_cmd,theta\n");
    for k in 0..tr.len() {
        writeln!(s, "{},{},{}", k as f64 * dt, tr.tau_cmd[k], tr.theta[k]).unwrap();
    }
    let path = dir.join("emps.csv");
    std::fs::write(&path, s).unwrap();
    (path, truth)
}

fn identify(csv: &Path, rig: &str) -> std::process::Output {
    flexarm()
        .arg("identify")
        .arg(csv)
        .args(["--rig", rig, "--effects", "joint_friction", "--json"])
        .output()
        .unwrap()
}

fn check_recovered(v: &serde_json::Value, t: &Truth) {
    let p = |k: &str| {
        v["params"][k]
            .as_f64()
            .unwrap_or_else(|| panic!("{k}: {v}"))
    };
    let e = [
        p("joint_inertia_kg_m2") / t.mass - 1.0,
        p("friction_coulomb_nm") / t.coulomb - 1.0,
        p("friction_viscous_nms") / t.viscous - 1.0,
        (p("torque_offset_nm") - t.offset) / t.coulomb,
    ];
    eprintln!(
        "mass {:+.3} %, Coulomb {:+.3} %, viscous {:+.3} %, offset {:+.3} % of Coulomb",
        100.0 * e[0],
        100.0 * e[1],
        100.0 * e[2],
        100.0 * e[3]
    );
    let tol = [0.02, 0.10, 0.05, 0.05];
    for (i, name) in ["mass", "Coulomb", "viscous", "offset"].iter().enumerate() {
        assert!(e[i].abs() < tol[i], "{name} off by {:.4}: {v}", e[i]);
    }
}

/// The issue's command: `identify emps.csv --rig rigid --effects joint_friction`, from the
/// built-in rig's 1.2 g·m² and 0.07 N·m.
#[test]
fn the_builtin_rigid_rig_fits_an_emps_like_axis() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, truth) = emps_csv(1, dir.path());
    let out = identify(&csv, "rigid");
    ok(&out);
    let v = stdout_json(&out);
    check_recovered(&v, &truth);
    // The inertia's bounds were placed around the data's start, five decades from the rig's.
    let b = &v["bounds"]["joint_inertia_kg_m2"];
    assert!(b["upper"].as_f64().unwrap() > 1e4, "{b}");
    assert!(
        b["upper_from"].as_str().unwrap().starts_with("relative"),
        "{b}"
    );
    assert_eq!(v["warnings"].as_array().map(Vec::len), Some(0), "{v}");
}

/// A rig file that states bounds and starts: recovered, the stated bounds in the JSON with
/// the table they came from, no warning.
#[test]
fn a_rig_file_that_states_bounds_fits_an_emps_like_axis() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, truth) = emps_csv(2, dir.path());
    let rig = dir.path().join("emps.toml");
    std::fs::write(
        &rig,
        format!(
            "{EMPS_RIG}\n[params.joint_inertia_kg_m2]\nlower = 10.0\nupper = 1000.0\n\n\
             [params.friction_coulomb_nm]\nstart = 10.0\nlower = 0.0\nupper = 200.0\n\n\
             [params.friction_static_nm]\nstart = 12.0\n\n\
             [params.friction_viscous_nms]\nstart = 100.0\nlower = 1.0\nupper = 2000.0\n"
        ),
    )
    .unwrap();
    let out = identify(&csv, rig.to_str().unwrap());
    ok(&out);
    let v = stdout_json(&out);
    check_recovered(&v, &truth);
    let b = &v["bounds"]["friction_coulomb_nm"];
    assert_eq!(
        (b["lower"].as_f64(), b["upper"].as_f64()),
        (Some(0.0), Some(200.0))
    );
    assert!(
        b["upper_from"]
            .as_str()
            .unwrap()
            .ends_with("emps.toml [params.friction_coulomb_nm]"),
        "{b}"
    );
    assert_eq!(
        v["bounds"]["joint_inertia_kg_m2"]["upper"].as_f64(),
        Some(1000.0)
    );
    // The stated starts are the fit's reported starts.
    let start = v["initial"]["friction_coulomb_nm"].as_f64().unwrap();
    assert!((start / 10.0 - 1.0).abs() < 1e-12, "{v}");
    assert_eq!(v["warnings"].as_array().map(Vec::len), Some(0), "{v}");
}

/// A stated upper bound below the axis's Coulomb level: the fit ends on it, exits 0, and
/// the JSON's `warnings` name the parameter, its start and the bound's table.
#[test]
fn a_bound_the_fit_ends_on_is_a_warning_naming_parameter_start_and_bound() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, truth) = emps_csv(3, dir.path());
    let upper = (0.8 * truth.coulomb).round();
    let rig = dir.path().join("tight.toml");
    std::fs::write(
        &rig,
        format!("{EMPS_RIG}\n[params.friction_coulomb_nm]\nstart = 2.0\nupper = {upper:.1}\n"),
    )
    .unwrap();
    let out = identify(&csv, rig.to_str().unwrap());
    ok(&out);
    let v = stdout_json(&out);
    let warnings: Vec<&str> = v["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|w| w.as_str())
        .collect();
    let ended = warnings
        .iter()
        .find(|w| w.contains("ended on its upper bound"))
        .unwrap_or_else(|| panic!("{v}"));
    assert!(
        ended.starts_with("friction_coulomb_nm")
            && ended.contains(&format!("{upper:.4e}"))
            && ended.contains("tight.toml [params.friction_coulomb_nm]")
            && ended.contains("from the start 2.0000e0"),
        "{ended}"
    );
}

/// A start beyond a stated bound (the effect's default 0.07 N against `lower = 1`) is an
/// error before the fit, naming the parameter, the start and where it came from, and the
/// bound and its table.
#[test]
fn a_start_beyond_a_stated_bound_is_refused_naming_both() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, _) = emps_csv(4, dir.path());
    let rig = dir.path().join("low.toml");
    std::fs::write(
        &rig,
        format!("{EMPS_RIG}\n[params.friction_coulomb_nm]\nlower = 1.0\nupper = 200.0\n"),
    )
    .unwrap();
    let out = identify(&csv, rig.to_str().unwrap());
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    for want in [
        "friction_coulomb_nm",
        "the start 0.07",
        "--effects joint_friction",
        "lower bound 1",
        "low.toml [params.friction_coulomb_nm]",
    ] {
        assert!(err.contains(want), "missing `{want}`: {err}");
    }
    // A stated start beyond its own table's bound is refused when the rig loads.
    std::fs::write(
        &rig,
        format!("{EMPS_RIG}\n[params.friction_coulomb_nm]\nstart = 300.0\nupper = 200.0\n"),
    )
    .unwrap();
    let out = identify(&csv, rig.to_str().unwrap());
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("low.toml") && err.contains("params.friction_coulomb_nm.start"),
        "{err}"
    );
}
