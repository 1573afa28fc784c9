//! Rigid-joint inverse-dynamics least squares on closed-loop logs from an independent
//! integrator (tests/common), random truth per seed.

mod common;

use common::{simulate_rigid_open, simulate_rigid_pd, RigidTruth};
use flexarm_identify::initial::breakaway_torque;
use flexarm_identify::rigid::{fit_rigid_joint, RigidConfig, PARAM_NAMES};
use flexarm_identify::rng::SplitMix64;
use flexarm_identify::IdentifyError;

fn random_case(seed: u64) -> (RigidTruth, common::RigidLog, f64) {
    let mut rng = SplitMix64::new(50_000 + seed);
    let truth = RigidTruth {
        inertia: rng.log_range(0.002, 0.02),
        // Ranges keep every term's torque share above ~10 % (the error of a parameter scales
        // inversely with its share).
        viscous: rng.log_range(0.03, 0.1),
        coulomb: rng.log_range(0.05, 0.3),
        offset: rng.range(-0.1, 0.1),
        stiction: 0.0,
    };
    let truth = RigidTruth {
        stiction: truth.coulomb,
        ..truth
    };
    // Reference: three sines, 0.3–2 Hz, random phases; PD loop at ~15 Hz bandwidth.
    let freqs = [
        rng.range(0.3, 0.6),
        rng.range(0.8, 1.2),
        rng.range(1.5, 2.0),
    ];
    let amps = [
        rng.range(0.3, 0.6),
        rng.range(0.2, 0.4),
        rng.range(0.1, 0.2),
    ];
    let phases = [
        rng.range(0.0, std::f64::consts::TAU),
        rng.range(0.0, std::f64::consts::TAU),
        rng.range(0.0, std::f64::consts::TAU),
    ];
    let reference = move |t: f64| -> f64 {
        (0..3)
            .map(|i| amps[i] * (std::f64::consts::TAU * freqs[i] * t + phases[i]).sin())
            .sum()
    };
    let wc = std::f64::consts::TAU * 15.0;
    let (kp, kd) = (truth.inertia * wc * wc, 2.0 * 0.7 * truth.inertia * wc);
    let dt = 1e-3;
    let log = simulate_rigid_pd(
        truth,
        &reference,
        kp,
        kd,
        dt,
        20_000,
        20,
        std::f64::consts::TAU / (1 << 18) as f64,
    );
    (truth, log, dt)
}

#[test]
fn closed_loop_rigid_joint_parameters_recovered() {
    let mut worst = [0.0f64; 4];
    let mut covered = [0usize; 4];
    let seeds = 20;
    for seed in 0..seeds {
        let (truth, log, dt) = random_case(seed);
        let cfg = RigidConfig::new(dt).unwrap();
        let fit = fit_rigid_joint(&log.theta, &log.tau, &cfg).unwrap();
        assert!(fit.intervals().iter().all(|(_, iv)| iv.is_some()));
        let truth_v = [truth.inertia, truth.viscous, truth.coulomb, truth.offset];
        let est = fit.params();
        for j in 0..4 {
            // Relative error for the positive parameters; the offset relative to F_c.
            let scale = if j == 3 { truth.coulomb } else { truth_v[j] };
            let e = (est[j].1 - truth_v[j]).abs() / scale;
            worst[j] = worst[j].max(e);
            if let Some((lo, hi)) = fit.uncertainty.intervals[j] {
                if lo <= truth_v[j] && truth_v[j] <= hi {
                    covered[j] += 1;
                }
            }
        }
        assert!(
            fit.uncertainty.identifiable.iter().all(|v| *v),
            "seed {seed}: {fit:?} {truth:?}"
        );
        assert!(
            fit.torque_fit_percent > 90.0,
            "seed {seed}: {}",
            fit.torque_fit_percent
        );
        let tol = [0.02, 0.05, 0.05, 0.03];
        for j in 0..4 {
            let scale = if j == 3 { truth.coulomb } else { truth_v[j] };
            assert!(
                (est[j].1 - truth_v[j]).abs() < tol[j] * scale,
                "seed {seed}: {} = {} vs truth {} ({truth:?})",
                PARAM_NAMES[j],
                est[j].1,
                truth_v[j]
            );
        }
    }
    eprintln!(
        "rigid closed loop, {seeds} seeds: worst relative error J {:.4}, b {:.4}, Fc {:.4}, \
         offset/Fc {:.4}; 95 % intervals covering truth: {covered:?} of {seeds}",
        worst[0], worst[1], worst[2], worst[3]
    );
}

#[test]
fn butterworth_differentiation_agrees() {
    for seed in 0..4 {
        let (truth, log, dt) = random_case(100 + seed);
        let cfg = RigidConfig::new(dt)
            .unwrap()
            .with_butterworth(30.0, 4)
            .unwrap();
        let fit = fit_rigid_joint(&log.theta, &log.tau, &cfg).unwrap();
        assert!(
            (fit.joint_inertia_kg_m2 / truth.inertia - 1.0).abs() < 0.03,
            "seed {seed}: {fit:?} {truth:?}"
        );
        assert!(
            (fit.friction_viscous_nms / truth.viscous - 1.0).abs() < 0.05,
            "seed {seed}: {fit:?} {truth:?}"
        );
        assert!(
            (fit.friction_coulomb_nm / truth.coulomb - 1.0).abs() < 0.05,
            "seed {seed}: {fit:?} {truth:?}"
        );
        assert!(
            (fit.torque_offset_nm - truth.offset).abs() < 0.05 * truth.coulomb,
            "seed {seed}: {fit:?} {truth:?}"
        );
    }
}

#[test]
fn unexcited_parameters_are_reported_not_invented() {
    // Constant-velocity motion (quantized encoder, noisy torque): acceleration is only
    // quantization noise, and θ̇, sign(θ̇) and 1 are collinear, so viscous, Coulomb and offset
    // cannot be separated and the inertia is undetermined.
    let dt = 1e-3;
    let n = 5000;
    let q = std::f64::consts::TAU / (1 << 18) as f64;
    let mut rng = SplitMix64::new(8);
    let theta: Vec<f64> = (0..n)
        .map(|k| ((2.0 * k as f64 * dt) / q).round() * q)
        .collect();
    let tau: Vec<f64> = (0..n)
        .map(|_| 0.05 * 2.0 + 0.2 + 0.03 + 0.01 * rng.normal())
        .collect();
    let fit = fit_rigid_joint(&theta, &tau, &RigidConfig::new(dt).unwrap()).unwrap();
    let unc = &fit.uncertainty;
    // sign(θ̇) ≡ 1: Coulomb and offset are exactly collinear.
    assert_eq!(&unc.identifiable[2..], &[false, false], "{unc:?}");
    assert!(unc.intervals[2].is_none() && unc.intervals[3].is_none());
    // θ̇ varies only by quantization noise: viscous friction and inertia are undetermined.
    for j in [0, 1] {
        let poor = !unc.identifiable[j] || unc.relative_std_err[j].unwrap() > 0.5;
        assert!(
            poor,
            "parameter {j} must be flagged as undetermined: {unc:?}"
        );
    }
}

#[test]
fn bad_logs_are_errors() {
    let cfg = RigidConfig::new(1e-3).unwrap();
    let theta = vec![0.0; 1000];
    assert!(matches!(
        fit_rigid_joint(&theta, &vec![0.0; 999], &cfg),
        Err(IdentifyError::LengthMismatch { .. })
    ));
    let mut t2 = theta.clone();
    t2[500] = f64::NAN;
    assert!(matches!(
        fit_rigid_joint(&t2, &vec![0.0; 1000], &cfg),
        Err(IdentifyError::NonFinite {
            name: "theta",
            index: 500,
            ..
        })
    ));
    // A joint that never moves: nothing to regress.
    assert!(matches!(
        fit_rigid_joint(&theta, &vec![0.0; 1000], &cfg),
        Err(IdentifyError::Underdetermined { .. })
    ));
    assert!(RigidConfig::new(0.0).is_err());
    assert!(RigidConfig::new(1e-3)
        .unwrap()
        .with_butterworth(600.0, 4)
        .is_err());
}

/// Stiction as its own regime: a slow torque ramp each way from rest breaks away at
/// `τ₀ ± F_s`, above the Coulomb level the regression sees once moving.
#[test]
fn breakaway_on_torque_ramps_finds_static_friction() {
    for seed in 0..10 {
        let mut rng = SplitMix64::new(60_000 + seed);
        let coulomb = rng.range(0.05, 0.3);
        let truth = RigidTruth {
            inertia: rng.log_range(0.002, 0.02),
            viscous: rng.log_range(0.01, 0.1),
            coulomb,
            offset: rng.range(-0.05, 0.05),
            stiction: coulomb * rng.range(1.1, 1.6),
        };
        let dt = 1e-3;
        let rate = 0.2; // N m/s
        for dir in [1.0, -1.0] {
            let tau: Vec<f64> = (0..5000).map(|k| dir * rate * k as f64 * dt).collect();
            let theta = simulate_rigid_open(truth, &tau, dt, 10);
            let q = std::f64::consts::TAU / (1 << 18) as f64;
            let theta_q: Vec<f64> = theta.iter().map(|t| (t / q).round() * q).collect();
            let b = breakaway_torque(&theta_q, &tau, 3.0 * q).unwrap().unwrap();
            let expect = truth.offset + dir * truth.stiction;
            // The ramp rises 2e-4 N m per sample; detection lags a few samples.
            assert!(
                (b.torque_nm - expect).abs() < 0.01 * truth.stiction + 0.003,
                "seed {seed} dir {dir}: {} vs {expect} ({truth:?})",
                b.torque_nm
            );
            assert!(b.torque_nm.abs() > (truth.offset + dir * truth.coulomb).abs());
        }
    }
}

/// A one-way torque ramp alone cannot tell the Coulomb level from the offset (its sign
/// column equals its constant column); stacked with a position-loop log, the regression
/// recovers all four parameters (within 5 %; the offset within 5 % of the Coulomb level).
#[test]
fn stacked_runs_separate_coulomb_from_offset() {
    use flexarm_identify::rigid::fit_rigid_joint_runs;
    for seed in 1..=10 {
        let (truth, log, dt) = random_case(seed);
        let cfg = RigidConfig::new(dt).unwrap();
        // Ramp from the offset (no net torque) to well past breakaway: one way only.
        let tau: Vec<f64> = (0..4000)
            .map(|k| truth.offset + 3.0 * truth.stiction * k as f64 / 4000.0)
            .collect();
        let q = std::f64::consts::TAU / (1 << 18) as f64;
        let theta: Vec<f64> = simulate_rigid_open(truth, &tau, dt, 10)
            .iter()
            .map(|t| (t / q).round() * q)
            .collect();
        let ramp_alone = fit_rigid_joint(&theta, &tau, &cfg).unwrap();
        assert!(
            !(ramp_alone.uncertainty.identifiable[2] && ramp_alone.uncertainty.identifiable[3]),
            "seed {seed}: a one-way ramp claims to separate Coulomb and offset"
        );
        let both = fit_rigid_joint_runs(&[
            (&theta, &tau, cfg.clone()),
            (&log.theta, &log.tau, cfg.clone()),
        ])
        .unwrap();
        let pd = fit_rigid_joint(&log.theta, &log.tau, &cfg).unwrap();
        assert_eq!(both.rows, ramp_alone.rows + pd.rows);
        let want = [truth.inertia, truth.viscous, truth.coulomb, truth.offset];
        for (j, name) in PARAM_NAMES.iter().enumerate() {
            let (_, v) = both.params()[j];
            let scale = if j == 3 { truth.coulomb } else { want[j] };
            assert!(
                (v - want[j]).abs() < 0.05 * scale,
                "seed {seed} {name}: {v} vs {} ({truth:?})",
                want[j]
            );
        }
    }
}
