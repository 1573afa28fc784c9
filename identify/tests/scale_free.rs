//! Scale-free starts and bounds (issue 32, item 1): rigid joints ×10⁻² and ×10⁴ of the
//! paper's inertia and friction, and an EMPS-like linear axis (Janot, Gautier & Brunot's
//! electro-mechanical positioning system: ~100 kg, ~20 N Coulomb, ~200 N·s/m viscous, a
//! position loop at 1 kHz), all fitted from the built-in `rigid` rig (1.2 g·m², 0.07 N·m
//! Coulomb): the inverse-dynamics start and the bounds placed around it carry the fit across
//! the four to five decades. The truth is drawn per seed; the runs are simulated by the
//! hybrid simulator, written as CSV and read back through ingest as the fitter would.
//!
//! Tolerances, those of `tests/rigid_oe.rs` (output-error fit of the rigid rig): inertia
//! within 2 %, Coulomb and static friction within 10 % (static on 4 of 5 seeds, as that test
//! asks 7 of 8); viscous friction and the offset within 10 % (of Coulomb, for the offset) on
//! the scaled paper rigs, whose viscous share is small; for the EMPS-like axis, whose viscous
//! term carries a third of the torque, viscous within 5 % and the offset within 5 % of
//! Coulomb (`tests/rigid.rs` holds the regression alone to 5 % and 3 %). The EMPS-like
//! axis's static level is not asked for: a tracking loop crosses it at a few reversals only
//! (the benchmark's reference model has none); static ≥ Coulomb is.

use flexarm_identify::campaign::FitData;
use flexarm_identify::error::BoundSide;
use flexarm_identify::fit::{check_start_bounds, fit_campaign, is_bound_warning, FitSettings};
use flexarm_identify::IdentifyError;
use flexarm_simulate::experiments::{run_experiment, Experiment, ExperimentKind};
use flexarm_simulate::hybrid::{HybridOptions, HybridSim};
use flexarm_simulate::model::{JointFriction, Measurement};
use flexarm_simulate::rng::Rng;
use flexarm_simulate::{ArmModel, Effects, Law, ModeSource, Rig, TorqueProfile};
use std::fmt::Write as _;
use std::path::Path;

/// One rigid axis's truth.
#[derive(Debug, Clone, Copy)]
struct Axis {
    inertia: f64,
    static_nm: f64,
    coulomb_nm: f64,
    viscous_nms: f64,
    offset_nm: f64,
}

/// The model that makes the data: `rig` with the axis's inertia, friction and offset, and
/// the measurement chain (quantised when the rig has a signal chain).
fn truth_model(rig: &Rig, a: &Axis, theta_dot_noise: f64) -> ArmModel {
    let mut rig = rig.clone();
    rig.hub_inertia_kg_m2 = a.inertia;
    let base = ArmModel::from_rig(&rig, ModeSource::Solve, None).unwrap();
    let e = Effects {
        joint_friction: Some(JointFriction::symmetric(
            a.static_nm,
            a.coulomb_nm,
            a.viscous_nms,
        )),
        ..Effects::default()
    };
    let mut m = base.with_effects(&rig, e).unwrap();
    m.torque_offset_nm = a.offset_nm;
    m.measurement = Measurement {
        quantize: m.chain.is_some(),
        force_noise_n: 0.0,
        theta_noise_rad: 0.0,
        theta_dot_noise_rad_s: theta_dot_noise,
        strain_noise: 0.0,
    };
    m
}

/// Writes one run as a run-format CSV (`# key: value` metadata, then the columns).
fn write_csv(dir: &Path, id: &str, md: &[(String, String)], cols: &[(&str, &[f64])]) {
    let mut s = String::new();
    for (k, v) in md {
        writeln!(s, "# {k}: {v}").unwrap();
    }
    let names: Vec<&str> = cols.iter().map(|c| c.0).collect();
    writeln!(s, "{}", names.join(",")).unwrap();
    for i in 0..cols[0].1.len() {
        let row: Vec<String> = cols.iter().map(|c| format!("{}", c.1[i])).collect();
        writeln!(s, "{}", row.join(",")).unwrap();
    }
    std::fs::write(dir.join(format!("{id}.csv")), s).unwrap();
}

fn times(n: usize, dt: f64) -> Vec<f64> {
    (0..n).map(|k| k as f64 * dt).collect()
}

/// The rigid-rig campaign of `tests/rigid_oe.rs` at `scale` × the paper's inertia and
/// friction: a position-loop `free_random` run (its gains and excitation × `scale`, so the
/// motion is the paper's) and a torque ramp (× `scale`). Inertia ×0.5–2 of 1.2 g·m², static
/// friction 0.05–0.15 N·m, Coulomb 0.6–0.95 of it, viscous 0.5–5 mN·m·s/rad, offset within
/// ±10 % of Coulomb, all × `scale`; tachometer noise up to 0.02 rad/s.
fn scaled_campaign(scale: f64, seed: u64, dir: &Path) -> Axis {
    let mut rng = Rng::new(0x5ca1e ^ seed.wrapping_mul(0x9e37_79b9));
    let st = rng.range(0.05, 0.15);
    let co = st * rng.range(0.6, 0.95);
    let a = Axis {
        inertia: scale * 1.2e-3 * rng.range(0.5, 2.0),
        static_nm: scale * st,
        coulomb_nm: scale * co,
        viscous_nms: scale * rng.range(0.0005, 0.005),
        offset_nm: scale * co * rng.range(-0.1, 0.1),
    };
    let m = truth_model(&Rig::rigid(), &a, rng.range(0.0, 0.02));
    let mut free = Experiment::new(ExperimentKind::FreeRandom);
    free.seed = rng.next_u64();
    free.noise_std_nm = scale * rng.range(0.1, 0.3);
    free.position_kp *= scale;
    free.position_kd *= scale;
    let mut ramp = Experiment::new(ExperimentKind::TorqueRamp);
    ramp.seed = rng.next_u64();
    ramp.torque_nm = scale * rng.range(0.12, 0.25);
    for (exp, id) in [(free, "free_random-01"), (ramp, "torque_ramp-01")] {
        let r = run_experiment(&m, &exp, id, HybridOptions::default()).unwrap();
        let t = times(r.trace.len(), m.sample_period_s);
        write_csv(
            dir,
            id,
            &r.metadata,
            &[
                ("t", &t),
                ("tau_cmd", &r.trace.tau_cmd),
                ("theta", &r.trace.theta),
                ("theta_dot", &r.trace.theta_dot),
            ],
        );
    }
    a
}

/// The EMPS-like rig: a linear axis (metres, newtons) at 1 kHz with a 1 µm encoder, a 16-bit
/// D/A at 35.15 N/V (≈ 0.011 N a count) and a velocity A/D of 0.3 mm/s a count.
const EMPS_TOML: &str = r#"
name = "emps"
sample_period_s = 0.001
hub_inertia_kg_m2 = 95.0

[signal_chain]
dac_v_per_count = 3.0517578125e-4
amp_a_per_v = 1.0
torque_const_nm_per_a = 35.15
force_v_per_n = 1.0
tacho_v_s_per_rad = 1.0
adc_counts_per_v = 3276.8
encoder_counts_per_rev = 6283185.307179586
"#;

/// An EMPS-like run: mass 80–120 kg, Coulomb 15–25 N, static 1.05–1.3 × Coulomb, viscous
/// 150–250 N·s/m, offset −5 to −1 N; a PD position loop (10 Hz, ζ 0.7, on the quantised
/// encoder and velocity) tracking three sines of 0.3–1.5 Hz and 2–6 cm each (faded in over
/// 0.5 s: the axis moves both ways, stops at every reversal), 5 s at 1 kHz. Logged as the
/// EMPS benchmark logs it: `t, tau_cmd, theta`, no controller metadata (replayed open loop).
fn emps_run(seed: u64, dir: &Path, id: &str) -> Axis {
    let mut rng = Rng::new(0xe3b5 ^ seed.wrapping_mul(0x2545_f491_4f6c_dd1d));
    let co = rng.range(15.0, 25.0);
    let a = Axis {
        inertia: rng.range(80.0, 120.0),
        static_nm: co * rng.range(1.05, 1.3),
        coulomb_nm: co,
        viscous_nms: rng.range(150.0, 250.0),
        offset_nm: rng.range(-5.0, -1.0),
    };
    let rig = Rig::from_toml_str(EMPS_TOML, "emps.toml").unwrap();
    let m = truth_model(&rig, &a, 0.0);
    let dt = m.sample_period_s;
    let n = 5001;
    let waves: Vec<(f64, f64, f64)> = (0..3)
        .map(|i| {
            let f = rng.range(0.3, 0.6) * (1.0 + i as f64);
            (
                rng.range(0.02, 0.06),
                f,
                rng.range(0.0, std::f64::consts::TAU),
            )
        })
        .collect();
    let (q_ref, qd_ref): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|k| {
            let t = k as f64 * dt;
            let (w, wd) = if t < 0.5 {
                let x = std::f64::consts::PI * t / 0.5;
                (
                    0.5 * (1.0 - x.cos()),
                    0.5 * x.sin() * std::f64::consts::PI / 0.5,
                )
            } else {
                (1.0, 0.0)
            };
            let (mut q, mut qd) = (0.0, 0.0);
            for &(amp, f, ph) in &waves {
                let om = std::f64::consts::TAU * f;
                q += amp * ((om * t + ph).sin() - ph.sin());
                qd += amp * om * (om * t + ph).cos();
            }
            (w * q, w * qd + wd * q)
        })
        .unzip();
    let wc = std::f64::consts::TAU * 10.0;
    let (kp, kd) = (a.inertia * wc * wc, 2.0 * 0.7 * a.inertia * wc);
    let r: Vec<f64> = q_ref
        .iter()
        .zip(&qd_ref)
        .map(|(q, qd)| kp * q + kd * qd)
        .collect();
    let law = Law::PositionLoop {
        profile: TorqueProfile::Samples { torque_nm: r },
        kp,
        kd,
    };
    let mut sim = HybridSim::new(
        &m,
        false,
        HybridOptions {
            seed: rng.next_u64(),
            ..HybridOptions::default()
        },
    )
    .unwrap();
    let tr = sim.run(&law, n, None).unwrap();
    let md = vec![
        ("run_id".to_string(), id.to_string()),
        ("rig".to_string(), "emps".to_string()),
        ("sample_period_s".to_string(), format!("{dt}")),
    ];
    let t = times(tr.len(), dt);
    write_csv(
        dir,
        id,
        &md,
        &[("t", &t), ("tau_cmd", &tr.tau_cmd), ("theta", &tr.theta)],
    );
    a
}

/// The built-in `rigid` rig with `joint_friction` at its defaults (or `toml` appended to
/// its file): the start of every fit here.
fn nominal(extra_toml: &str) -> ArmModel {
    let rig = if extra_toml.is_empty() {
        Rig::rigid()
    } else {
        let text = format!("{}\n{extra_toml}", flexarm_simulate::rig::RIGID_TOML);
        Rig::from_toml_str(&text, "axis.toml").unwrap()
    };
    let base = ArmModel::from_rig(&rig, ModeSource::Solve, None).unwrap();
    let e = Effects::parse("joint_friction", 0, None, base.rig_torque_limit_nm).unwrap();
    base.with_effects(&rig, e)
        .unwrap()
        .with_stated_starts()
        .unwrap()
}

/// Relative errors of a fit against the truth: J, Coulomb, static, viscous, offset / Coulomb.
fn errors(fit: &flexarm_identify::fit::FitResult, a: &Axis) -> [f64; 5] {
    let g = |n: &str| fit.params.get(n).unwrap();
    [
        g("joint_inertia_kg_m2") / a.inertia - 1.0,
        g("friction_coulomb_nm") / a.coulomb_nm - 1.0,
        g("friction_static_nm") / a.static_nm - 1.0,
        g("friction_viscous_nms") / a.viscous_nms - 1.0,
        (g("torque_offset_nm") - a.offset_nm) / a.coulomb_nm,
    ]
}

fn line(label: &str, e: &[f64; 5]) -> String {
    format!(
        "{label}: J {:+.2} %, Coulomb {:+.2} %, static {:+.2} %, viscous {:+.2} %, offset \
         {:+.2} % of Coulomb",
        100.0 * e[0],
        100.0 * e[1],
        100.0 * e[2],
        100.0 * e[3],
        100.0 * e[4]
    )
}

/// ×10⁻² and ×10⁴ of the paper's inertia and friction, five seeds each, from the built-in
/// rig's start (×50 too high and ×10⁴ too low): on every seed inertia within 2 %, Coulomb
/// and viscous friction within 10 %, the offset within 10 % of Coulomb; static friction
/// within 10 % on at least 4 of the 5 (the breakaway level is crossed a few times a run;
/// `tests/rigid_oe.rs` asks 7 of 8 at the paper's scale). Measured (2026-12-25), |error| at
/// most: ×10⁻² J 1.4 %, Coulomb 0.5 %, static 13.8 % (seed 1; the others 9.8 %), viscous
/// 5.2 %, offset 4.1 % of Coulomb; ×10⁴ J 1.4 %, Coulomb 1.1 %, static 13.7 % (seed 1; the
/// others 8.3 %), viscous 5.1 %, offset 3.7 %. (The two scales differ only where the fit is
/// not scale-free yet: the offset is the one parameter LM moves linearly.) Before the bounds
/// followed the start, every ×10⁴ fit failed with `friction_coulomb_nm = 1.7e16 outside
/// [0, 5]`.
#[test]
fn rigid_axes_at_a_hundredth_and_ten_thousand_times_the_paper_are_recovered() {
    let mut report = String::new();
    let mut failures = Vec::new();
    for scale in [1e-2, 1e4] {
        let mut static_misses = Vec::new();
        for seed in 1..=5u64 {
            let dir = tempfile::tempdir().unwrap();
            let a = scaled_campaign(scale, seed, dir.path());
            let data = FitData::load(&[dir.path().to_path_buf()]).unwrap();
            let fit = fit_campaign(&nominal(""), &data, &FitSettings::default())
                .unwrap_or_else(|e| panic!("×{scale:e} seed {seed}: {e}"));
            let e = errors(&fit, &a);
            let l = line(&format!("×{scale:e} seed {seed}"), &e);
            writeln!(report, "{l}").unwrap();
            assert!(
                fit.notes.iter().any(|n| n.contains("inverse-dynamics")),
                "{l}: {:?}",
                fit.notes
            );
            assert!(
                !fit.notes.iter().any(|n| is_bound_warning(n)),
                "{l}: {:?}",
                fit.notes
            );
            if e[2].abs() >= 0.10 {
                static_misses.push(l.clone());
            }
            if !(e[0].abs() < 0.02 && e[1].abs() < 0.10 && e[3].abs() < 0.10 && e[4].abs() < 0.10) {
                failures.push(l);
            }
        }
        if static_misses.len() > 1 {
            failures.extend(static_misses);
        }
    }
    eprintln!("{report}");
    assert!(
        failures.is_empty(),
        "outside tolerance:\n{failures:#?}\n{report}"
    );
}

/// The EMPS-like axis, five seeds, from the built-in `rigid` rig (the command of the issue:
/// `identify emps.csv --rig rigid --effects joint_friction`): mass within 2 %, Coulomb within
/// 10 %, viscous within 5 %, the offset within 5 % of Coulomb, static ≥ Coulomb.
#[test]
fn emps_like_axis_is_recovered_from_the_builtin_rigid_rig() {
    let mut report = String::new();
    let mut failures = Vec::new();
    for seed in 1..=5u64 {
        let dir = tempfile::tempdir().unwrap();
        let a = emps_run(seed, dir.path(), "emps");
        let data = FitData::load(&[dir.path().join("emps.csv")]).unwrap();
        let fit = fit_campaign(&nominal(""), &data, &FitSettings::default())
            .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let e = errors(&fit, &a);
        let l = line(&format!("EMPS-like seed {seed} (truth {a:?})"), &e);
        writeln!(report, "{l}").unwrap();
        assert!(
            fit.params.get("friction_static_nm") >= fit.params.get("friction_coulomb_nm"),
            "{l}"
        );
        if !(e[0].abs() < 0.02 && e[1].abs() < 0.10 && e[3].abs() < 0.05 && e[4].abs() < 0.05) {
            failures.push(format!("{l}\n  notes {:?}", fit.notes));
        }
    }
    eprintln!("{report}");
    assert!(
        failures.is_empty(),
        "outside tolerance:\n{failures:#?}\n{report}"
    );
}

/// A rig file's upper bound below the truth (Coulomb ≤ 0.8 × the true level): the
/// inverse-dynamics estimate beyond it starts on it, the fit ends on it, and the notes say
/// both, naming the parameter, the start and the bound's table; the fit is a result, not an
/// error.
#[test]
fn a_stated_bound_the_fit_ends_on_is_reported_with_parameter_start_and_bound() {
    let dir = tempfile::tempdir().unwrap();
    let a = emps_run(3, dir.path(), "emps");
    let data = FitData::load(&[dir.path().join("emps.csv")]).unwrap();
    let upper = (0.8 * a.coulomb_nm).round();
    let model = nominal(&format!(
        "[params.friction_coulomb_nm]\nstart = 1.0\nupper = {upper:.1}\n"
    ));
    let fit = fit_campaign(&model, &data, &FitSettings::default()).unwrap();
    let bound_notes: Vec<&String> = fit.notes.iter().filter(|n| is_bound_warning(n)).collect();
    let started = bound_notes
        .iter()
        .find(|n| n.contains("the fit starts on the bound"))
        .unwrap_or_else(|| panic!("{:#?}", fit.notes));
    assert!(
        started.starts_with("friction_coulomb_nm:")
            && started.contains("inverse-dynamics")
            && started.contains(&format!("{upper:.5e}"))
            && started.contains("axis.toml [params.friction_coulomb_nm]"),
        "{started}"
    );
    let ended = bound_notes
        .iter()
        .find(|n| n.contains(" ended on its "))
        .unwrap_or_else(|| panic!("{:#?}", fit.notes));
    assert!(
        ended.starts_with("friction_coulomb_nm ended on its upper bound")
            && ended.contains(&format!("{upper:.4e}"))
            && ended.contains("axis.toml [params.friction_coulomb_nm]")
            && ended.contains("from the start 1.0000e0"),
        "{ended}"
    );
    let c = fit.params.get("friction_coulomb_nm").unwrap();
    assert!((c / upper - 1.0).abs() < 1e-4, "{c} vs the bound {upper}");
}

/// A start beyond a stated bound is an error before the fit, naming the parameter, the
/// start, the bound and the table it is stated in.
#[test]
fn a_start_beyond_a_stated_bound_is_an_error_naming_both() {
    let model = nominal("[params.friction_coulomb_nm]\nlower = 1.0\nupper = 200.0\n");
    let err = check_start_bounds(&model.params(), &|n| format!("the default of {n}")).unwrap_err();
    let IdentifyError::StartOutOfBounds {
        name,
        start,
        bound,
        side,
        bound_from,
        ..
    } = &err
    else {
        panic!("{err:?}");
    };
    assert_eq!(
        (name.as_str(), *start, *bound, *side),
        ("friction_coulomb_nm", 0.07, 1.0, BoundSide::Lower)
    );
    assert!(
        bound_from.contains("axis.toml [params.friction_coulomb_nm]"),
        "{err}"
    );
    let msg = err.to_string();
    assert!(msg.contains("the default of friction_coulomb_nm"), "{msg}");
    // Within the bounds: no error; the rule's bounds are never in the way of a start.
    let model = nominal("[params.friction_coulomb_nm]\nstart = 20.0\nlower = 1.0\n");
    check_start_bounds(&model.params(), &|_| String::new()).unwrap();
}
