//! Speed of the identification building blocks on problem sizes of a flexarm campaign.
//!
//! `cargo bench -p flexarm-identify` (add `-- --quick` for a short run).

use criterion::{criterion_group, criterion_main, Criterion};
use flexarm_identify::lm::{levenberg_marquardt, LeastSquaresProblem, LmSettings};
use flexarm_identify::rigid::{fit_rigid_joint, RigidConfig};
use flexarm_identify::rng::SplitMix64;
use flexarm_identify::spectral::{find_resonances_frf, frf_h1, PeakConfig, WelchConfig};
use flexarm_identify::stats::{autocorrelation_test, cross_correlation_test};
use std::hint::black_box;

/// 20 s at 1 kHz of white noise through a lightly damped resonance.
fn resonant_record() -> (Vec<f64>, Vec<f64>) {
    let (rho, theta) = (0.995_f64, std::f64::consts::PI / 20.0);
    let mut rng = SplitMix64::new(1);
    let u = rng.normal_vec(20_000, 1.0);
    let mut y = vec![0.0; u.len()];
    for n in 2..u.len() {
        y[n] = 2.0 * rho * theta.cos() * y[n - 1] - rho * rho * y[n - 2] + u[n - 1];
    }
    (u, y)
}

struct Decay {
    t: Vec<f64>,
    y: Vec<f64>,
}

impl LeastSquaresProblem for Decay {
    fn residuals(&self, p: &[f64]) -> Vec<f64> {
        self.t
            .iter()
            .zip(&self.y)
            .map(|(&t, y)| p[0] * (-t / p[1].exp()).exp() + p[2] - y)
            .collect()
    }
}

fn bench(c: &mut Criterion) {
    let (u, y) = resonant_record();
    let cfg = WelchConfig::new(2048).unwrap();
    c.bench_function(
        "frf_h1 + resonances, 20 s at 1 kHz, 2048-sample segments",
        |b| {
            b.iter(|| {
                let frf = frf_h1(black_box(&u), black_box(&y), 1000.0, &cfg).unwrap();
                black_box(find_resonances_frf(&frf, &PeakConfig::default()))
            })
        },
    );

    let mut rng = SplitMix64::new(2);
    let t: Vec<f64> = (0..2000).map(|i| i as f64 * 1e-3).collect();
    let yd: Vec<f64> = t
        .iter()
        .map(|&t| 2.0 * (-t / 0.3f64).exp() + 0.1 + 1e-3 * rng.normal())
        .collect();
    let prob = Decay { t, y: yd };
    c.bench_function(
        "levenberg_marquardt, 3 params, 2000 residuals, FD Jacobian",
        |b| {
            b.iter(|| {
                levenberg_marquardt(&prob, vec![1.0, (0.6f64).ln(), 0.0], &LmSettings::default())
                    .unwrap()
            })
        },
    );

    // Rigid joint: 20 s of a smooth motion with friction, torque from inverse dynamics.
    let dt = 1e-3;
    let theta: Vec<f64> = (0..20_000)
        .map(|k| {
            let t = k as f64 * dt;
            0.5 * (std::f64::consts::TAU * 0.5 * t).sin()
                + 0.2 * (std::f64::consts::TAU * 1.3 * t).sin()
        })
        .collect();
    let tau: Vec<f64> = (0..20_000)
        .map(|k| {
            let t = k as f64 * dt;
            let w1 = std::f64::consts::TAU * 0.5;
            let w2 = std::f64::consts::TAU * 1.3;
            let v = 0.5 * w1 * (w1 * t).cos() + 0.2 * w2 * (w2 * t).cos();
            let a = -0.5 * w1 * w1 * (w1 * t).sin() - 0.2 * w2 * w2 * (w2 * t).sin();
            0.01 * a + 0.05 * v + 0.2 * v.signum() + 0.02
        })
        .collect();
    let rcfg = RigidConfig::new(dt).unwrap();
    c.bench_function("fit_rigid_joint, 20 s at 1 kHz", |b| {
        b.iter(|| fit_rigid_joint(black_box(&theta), black_box(&tau), &rcfg).unwrap())
    });

    let e = SplitMix64::new(3).normal_vec(20_000, 1.0);
    c.bench_function(
        "whiteness + cross-correlation tests, 20k samples, 25 lags",
        |b| {
            b.iter(|| {
                black_box(autocorrelation_test(&e, 25).unwrap());
                black_box(cross_correlation_test(&u, &e, 25).unwrap())
            })
        },
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
