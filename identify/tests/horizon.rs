//! k-step-ahead scores ([`flexarm_identify::horizon`]) against the free-run fit %: on noisy
//! data of a known model, the true model predicts 100 ms ahead well and a model with its
//! first modal frequency 5 % off clearly worse; on a closed force loop in a limit cycle the
//! free-run fit % is about 0 for the true and the wrong model alike, and only the horizon
//! score ranks them.
//!
//! The data are made here by the simulator (noise on the measurements, which also enters
//! the force loop's feedback) and handed to the scores as in-memory runs; the scores only
//! see the runs' signals and metadata.

use flexarm_identify::campaign::FitRun;
use flexarm_identify::fit::block_fits;
use flexarm_identify::horizon::{horizon_fits, HorizonFit, DEFAULT_HORIZONS_S};
use flexarm_identify::problem::{Method, OeProblem};
use flexarm_simulate::hybrid::{HybridOptions, HybridSim};
use flexarm_simulate::law::{ExplicitForce, Law, TorqueProfile};
use flexarm_simulate::{ArmModel, Effects, Measurement, ModeSource, Rig};
use std::path::PathBuf;

fn paper() -> (Rig, ArmModel) {
    let rig = Rig::paper();
    let m = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    (rig, m)
}

/// `model` with `name` scaled by `factor`.
fn scaled(model: &ArmModel, name: &str, factor: f64) -> ArmModel {
    let mut p = model.params();
    let v = p.get(name).unwrap();
    p.set(name, v * factor).unwrap();
    model.with_params(&p).unwrap()
}

/// A run of `law` on `model` with measurement noise (seeded), as a fit run with `metadata`.
fn noisy_run(
    model: &ArmModel,
    law: &Law,
    contact: bool,
    n: usize,
    seed: u64,
    id: &str,
    metadata: Vec<(String, String)>,
) -> FitRun {
    let mut m = model.clone();
    m.measurement = Measurement {
        quantize: false,
        force_noise_n: 0.01,
        theta_noise_rad: 2e-5,
        theta_dot_noise_rad_s: 2e-3,
        strain_noise: 0.0,
    };
    let opts = HybridOptions {
        seed,
        ..HybridOptions::default()
    };
    let tr = HybridSim::new(&m, contact, opts)
        .unwrap()
        .run(law, n, None)
        .unwrap();
    FitRun {
        run_id: id.into(),
        path: PathBuf::from(id),
        experiment: if contact {
            "closed_loop"
        } else {
            "free_random"
        }
        .into(),
        metadata,
        sample_period_s: model.sample_period_s,
        tau_cmd: tr.tau_cmd.clone(),
        theta: Some(tr.theta.clone()),
        theta_dot: Some(tr.theta_dot.clone()),
        force: contact.then(|| tr.force.clone()),
        contact,
        columns: Vec::new(),
    }
}

/// Mean free-run fit % of `model` on `runs` (the blocks of the output-error problem).
fn free_run(model: &ArmModel, runs: &[FitRun]) -> f64 {
    let p = model.params();
    let pr = OeProblem::new(model, &p, &["mode1_hz".into()], runs, Method::ClosedLoop).unwrap();
    let b = block_fits(&pr, &p);
    b.iter().map(|b| b.fit_percent).sum::<f64>() / b.len() as f64
}

fn at(fits: &[HorizonFit], h: f64) -> f64 {
    fits.iter()
        .find(|f| (f.horizon_s - h).abs() < 1e-12)
        .map(|f| f.fit_percent)
        .unwrap()
}

/// Free motion under band-limited noise torque (open loop, replayed from `tau_cmd`):
/// the true model predicts 100 ms ahead at more than 90 %, a first mode 5 % off clearly
/// worse, at both horizons.
#[test]
fn true_model_predicts_and_a_detuned_mode_does_not() {
    let (_, model) = paper();
    let ts = model.sample_period_s;
    let law = Law::OpenLoop {
        profile: TorqueProfile::band_limited_noise(0.05, 100.0, 2.0, ts, 7),
    };
    let runs = vec![noisy_run(&model, &law, false, 2000, 1, "free-1", vec![])];
    let wrong = scaled(&model, "mode1_hz", 1.05);
    let t = horizon_fits(&model, &runs, Method::ClosedLoop, &DEFAULT_HORIZONS_S, None).unwrap();
    let w = horizon_fits(&wrong, &runs, Method::ClosedLoop, &DEFAULT_HORIZONS_S, None).unwrap();
    eprintln!(
        "free motion: true {:.2} / {:.2} %, wrong {:.2} / {:.2} % (free run {:.2} / {:.2})",
        at(&t, 0.02),
        at(&t, 0.1),
        at(&w, 0.02),
        at(&w, 0.1),
        free_run(&model, &runs),
        free_run(&wrong, &runs)
    );
    assert!(at(&t, 0.1) > 90.0, "{t:?}");
    assert!(at(&t, 0.1) > at(&w, 0.1) + 5.0, "{t:?} {w:?}");
    assert!(at(&t, 0.02) > at(&w, 0.02), "{t:?} {w:?}");
}

/// Eq. 9 above the locked model's critical gain (0.12 against about 0.07 at K_v = 0.05) with
/// a torque limit, regulating zero force: the measurement noise in the feedback seeds the
/// unstable loop, which grows into a limit cycle of a phase set by the noise alone. The
/// noise-free replay from rest stays at rest, so the free-run fit % is about 0 for the
/// true model and for one with the sensor stiffness 5 % off, right or wrong; predicted
/// 100 ms ahead from the measured state, the true model wins.
#[test]
fn horizon_ranks_models_of_a_limit_cycle() {
    let (rig, base) = paper();
    let e = Effects::parse(
        "torque_saturation",
        base.n_modes(),
        base.rig_filter_hz,
        base.rig_torque_limit_nm,
    )
    .unwrap();
    let model = base.with_effects(&rig, e).unwrap();
    let mut p = model.params();
    p.set("torque_limit_nm", 0.3).unwrap();
    let model = model.with_params(&p).unwrap();
    let (kf, kv, fd) = (0.12, 0.05, 0.0);
    let law = Law::Explicit {
        law: ExplicitForce {
            kf,
            kv,
            fd,
            length_m: model.length_m,
        },
    };
    let meta = vec![
        ("contact".to_string(), "true".to_string()),
        ("controller".to_string(), "explicit_force".to_string()),
        ("f_d".to_string(), fd.to_string()),
        ("kf".to_string(), kf.to_string()),
        ("kv".to_string(), kv.to_string()),
    ];
    let runs = vec![noisy_run(&model, &law, true, 6000, 3, "closed-1", meta)];
    let f = runs[0].force.as_ref().unwrap();
    let tail = &f[4000..];
    let (lo, hi) = tail
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let wrong = scaled(&model, "sensor_stiffness_n_per_m", 1.05);
    let (ft, fw) = (free_run(&model, &runs), free_run(&wrong, &runs));
    let t = horizon_fits(&model, &runs, Method::ClosedLoop, &DEFAULT_HORIZONS_S, None).unwrap();
    let w = horizon_fits(&wrong, &runs, Method::ClosedLoop, &DEFAULT_HORIZONS_S, None).unwrap();
    eprintln!(
        "limit cycle: force p2p {:.2} N over the last 2 s; free run true {ft:.2} %, wrong \
         {fw:.2} %; horizons true {:.2} / {:.2} %, wrong {:.2} / {:.2} %",
        hi - lo,
        at(&t, 0.02),
        at(&t, 0.1),
        at(&w, 0.02),
        at(&w, 0.1)
    );
    assert!(hi - lo > 1.0, "not a limit cycle: {:.3} N p2p", hi - lo);
    assert!(ft.abs() < 10.0 && fw.abs() < 10.0, "free run {ft} {fw}");
    assert!(at(&t, 0.1) > at(&w, 0.1) + 5.0, "{t:?} {w:?}");
    assert!(at(&t, 0.1) > 50.0, "{t:?}");
}
