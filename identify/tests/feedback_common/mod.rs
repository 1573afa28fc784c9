//! Closed-loop force-control campaigns whose measurement noise enters the feedback, for the
//! direct-versus-closed-loop bias study (`examples/feedback_bias.rs`, `tests/feedback_bias.rs`).
//!
//! The runs are simulated here, independently of the fitter's simulator: Eq. 9 of the seed
//! paper, `τ_k = K_f (f̃_k − f_d) − K_v θ̃̇_k + L f_d`, computed from the *measured* force and
//! velocity `f̃_k = f_k + e_k`, drives the zero-order-hold locked model Eq. 8
//! (`x_{k+1} = Φ x_k + Γ τ_k`). The noise `e_k` is white or first-order coloured
//! (`e_k = a e_{k−1} + w_k`, scaled to the same standard deviation): the coloured case is the
//! textbook one where output error with the logged input is biased (Ljung 1999 §13.4; Forssell
//! & Ljung 1999, "Closed-loop identification revisited", Automatica 35).
#![allow(dead_code)]

use flexarm_identify::campaign::FitData;
use flexarm_identify::fit::{fit_campaign, FitResult, FitSettings};
use flexarm_identify::problem::Method;
use flexarm_ingest::{Metadata, RunTable};
use flexarm_simulate::rng::Rng;
use flexarm_simulate::{
    ArmModel, Configuration, Effects, ExplicitForce, ModeSource, ParamSet, Rig,
};
use std::path::PathBuf;

/// The parameters fitted in the study.
pub const FREE: [&str; 5] = [
    "mode1_hz",
    "mode2_hz",
    "mode1_zeta",
    "mode2_zeta",
    "sensor_stiffness_n_per_m",
];

/// Measurement noise of the campaign.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// Standard deviation of the force noise, N.
    pub force_sd_n: f64,
    /// Standard deviation of the velocity noise, rad/s.
    pub theta_dot_sd_rad_s: f64,
    /// Standard deviation of the angle noise, rad.
    pub theta_sd_rad: f64,
    /// AR(1) pole `a` of every noise (0: white); the standard deviation stays as given.
    pub ar_pole: f64,
    /// Standard deviation of an unlogged torque disturbance at the joint (process noise), N·m.
    pub torque_disturbance_sd_nm: f64,
    /// AR(1) pole of the torque disturbance.
    pub disturbance_pole: f64,
}

impl Noise {
    /// White noise at the upper end of the generated campaigns' levels.
    pub fn white() -> Noise {
        Noise {
            force_sd_n: 0.02,
            theta_dot_sd_rad_s: 0.02,
            theta_sd_rad: 2e-5,
            ar_pole: 0.0,
            torque_disturbance_sd_nm: 0.0,
            disturbance_pole: 0.9,
        }
    }

    /// The same levels, coloured (first-order low-pass, pole 0.9).
    pub fn coloured() -> Noise {
        Noise {
            ar_pole: 0.9,
            ..Noise::white()
        }
    }

    /// White measurement noise plus a coloured torque disturbance (pole 0.9) of `sd_nm`.
    pub fn process(sd_nm: f64) -> Noise {
        Noise {
            torque_disturbance_sd_nm: sd_nm,
            ..Noise::white()
        }
    }
}

struct Ar1 {
    a: f64,
    gain: f64,
    state: f64,
}

impl Ar1 {
    fn new(sd: f64, a: f64, rng: &mut Rng) -> Ar1 {
        // stationary start: var = gain² / (1 − a²) = sd²
        let gain = sd * (1.0 - a * a).sqrt();
        Ar1 {
            a,
            gain,
            state: sd * rng.normal(),
        }
    }

    fn next(&mut self, rng: &mut Rng) -> f64 {
        self.state = self.a * self.state + self.gain * rng.normal();
        self.state
    }
}

/// The nominal model (paper rig, Table 2, modal damping at its default) the fits start from.
pub fn nominal() -> ArmModel {
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let e = Effects::parse(
        "modal_damping",
        base.n_modes(),
        base.rig_filter_hz,
        base.rig_torque_limit_nm,
    )
    .unwrap();
    base.with_effects(&rig, e).unwrap()
}

/// A truth drawn from `seed`: modal frequencies ×0.95–1.05, damping ratios 0.01–0.03,
/// sensor stiffness ×0.8–1.25.
pub fn draw_truth(seed: u64) -> (ArmModel, ParamSet) {
    let m = nominal();
    let mut rng = Rng::new(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ 0xfeed);
    let mut p = m.params();
    for i in 1..=m.n_modes() {
        let n = format!("mode{i}_hz");
        p.set(&n, p.get(&n).unwrap() * rng.range(0.95, 1.05))
            .unwrap();
        p.set(&format!("mode{i}_zeta"), rng.range(0.01, 0.03))
            .unwrap();
    }
    let ks = p.get("sensor_stiffness_n_per_m").unwrap() * rng.range(0.8, 1.25);
    p.set("sensor_stiffness_n_per_m", ks).unwrap();
    (m.with_params(&p).unwrap(), p)
}

/// `runs` closed-loop runs of `duration_s` each from rest (zero force), gains and `f_d`
/// drawn per run (K_f 0.01–0.05, K_v 0.03–0.08, f_d 0.3–2 N), on the locked model of `truth`
/// with the noise of `noise` entering the control law.
pub fn campaign(
    truth: &ArmModel,
    noise: &Noise,
    seed: u64,
    runs: usize,
    duration_s: f64,
) -> FitData {
    let ts = truth.sample_period_s;
    let d = truth.discretize(Configuration::Locked, ts).unwrap();
    let nx = d.n_x();
    let nq = d.continuous.n_q;
    let h = d.continuous.h_force.clone();
    let n = (duration_s / ts).round() as usize + 1;
    let mut rng = Rng::new(seed ^ 0xc105_ed10);
    let da_step = truth
        .chain
        .as_ref()
        .map(|c| c.torque_per_count_nm())
        .filter(|q| *q > 0.0 && q.is_finite());
    let mut tables = Vec::new();
    for r in 0..runs {
        let law = ExplicitForce {
            kf: rng.range(0.01, 0.05),
            kv: rng.range(0.03, 0.08),
            fd: rng.range(0.3, 2.0),
            length_m: truth.length_m,
        };
        let mut ef = Ar1::new(noise.force_sd_n, noise.ar_pole, &mut rng);
        let mut ev = Ar1::new(noise.theta_dot_sd_rad_s, noise.ar_pole, &mut rng);
        let mut et = Ar1::new(noise.theta_sd_rad, noise.ar_pole, &mut rng);
        let mut ed = Ar1::new(
            noise.torque_disturbance_sd_nm,
            noise.disturbance_pole,
            &mut rng,
        );
        let mut x = vec![0.0; nx];
        let mut xn = vec![0.0; nx];
        let (mut t, mut tau, mut th, mut thd, mut f) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for k in 0..n {
            let force = h.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() + ef.next(&mut rng);
            let theta_dot = x[nq] + ev.next(&mut rng);
            let theta = x[0] + et.next(&mut rng);
            let u = law.torque(force, theta_dot);
            t.push(k as f64 * ts);
            tau.push(u);
            th.push(theta);
            thd.push(theta_dot);
            f.push(force);
            // The hardware applies the D/A-quantised command (what the fitter's open-loop
            // replay of the logged command models too).
            let applied = da_step.map_or(u, |q| (u / q).round() * q) + ed.next(&mut rng);
            for (i, xi) in xn.iter_mut().enumerate() {
                let row = &d.phi[i * nx..(i + 1) * nx];
                *xi = row.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() + d.gamma[i] * applied;
            }
            std::mem::swap(&mut x, &mut xn);
        }
        let id = format!("closed_loop-{:02}", r + 1);
        let meta: Metadata = [
            ("run_id", id.clone()),
            ("rig", truth.rig.clone()),
            ("experiment", "closed_loop".into()),
            ("sample_period_s", format!("{ts}")),
            ("contact", "true".into()),
            ("controller", "explicit_force".into()),
            ("kf", format!("{}", law.kf)),
            ("kv", format!("{}", law.kv)),
            ("f_d", format!("{}", law.fd)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let path = PathBuf::from(format!("memory:{id}"));
        let cols = vec![
            ("tau_cmd".to_string(), tau),
            ("theta".to_string(), th),
            ("theta_dot".to_string(), thd),
            ("force".to_string(), f),
        ];
        tables.push((path.clone(), RunTable::new(t, cols, meta, &path).unwrap()));
    }
    FitData::from_tables(&tables).unwrap()
}

/// The start of the fits: the truth with each free parameter ×(1 ± `spread`) drawn per seed
/// (the study is about where each estimator's optimum lies, not about finding it).
pub fn start_model(truth: &ParamSet, seed: u64, spread: f64) -> ArmModel {
    let mut rng = Rng::new(seed ^ 0x57a7);
    let mut p = truth.clone();
    for name in FREE {
        let v = p.get(name).unwrap();
        p.set(name, v * (1.0 + rng.range(-spread, spread))).unwrap();
    }
    nominal().with_params(&p).unwrap()
}

/// Fits `data` by `method` from `start`, moving [`FREE`], Levenberg–Marquardt only.
// `..default()` keeps this compiling when the fitter's settings grow.
#[allow(clippy::needless_update)]
pub fn fit(start: &ArmModel, data: &FitData, method: Method, lm_iters: u64) -> FitResult {
    let settings = FitSettings {
        free: Some(FREE.iter().map(|s| s.to_string()).collect()),
        method,
        nelder_mead_iters: 0,
        lm_iters,
        initial_estimates: false,
        // The study compares the two methods under the same fixed noise weights.
        reweight_passes: 0,
        staged_start: false,
        ..FitSettings::default()
    };
    fit_campaign(start, data, &settings).unwrap()
}

/// Relative error `estimate / truth − 1` of every free parameter, in [`FREE`] order.
pub fn relative_errors(fit: &FitResult, truth: &ParamSet) -> Vec<f64> {
    FREE.iter()
        .map(|n| fit.params.get(n).unwrap() / truth.get(n).unwrap() - 1.0)
        .collect()
}
