//! Closed-loop poles of the discrete locked model under Eq. 9, the critical gain, and sweeps.
//!
//! With `u_k = K_f (H x_k − f_d) − K_v θ̇_k + l f_d`, the homogeneous part of the loop is
//! `x_{k+1} = (Φ + Γ (K_f H − K_v e_θ̇ᵀ)) x_k`; its eigenvalues are the closed-loop poles.

use crate::linalg;
use crate::model::Discrete;
use nalgebra::Complex;
use serde::{Deserialize, Serialize};

/// Closed-loop matrix `Φ + Γ (K_f H − K_v e_θ̇ᵀ)` (row-major).
pub fn closed_loop_matrix(d: &Discrete, kf: f64, kv: f64) -> Vec<f64> {
    let nx = d.n_x();
    let nq = d.continuous.n_q;
    let mut a = d.phi.clone();
    for i in 0..nx {
        for j in 0..nx {
            let mut kj = kf * d.continuous.h_force[j];
            if j == nq {
                kj -= kv;
            }
            a[i * nx + j] += d.gamma[i] * kj;
        }
    }
    a
}

/// Closed-loop poles (eigenvalues of the closed-loop matrix), by modulus, largest first.
pub fn closed_loop_poles(d: &Discrete, kf: f64, kv: f64) -> Vec<Complex<f64>> {
    let nx = d.n_x();
    let m = linalg::from_flat(&closed_loop_matrix(d, kf, kv), nx, nx);
    let mut p: Vec<Complex<f64>> = m.complex_eigenvalues().iter().copied().collect();
    p.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    p
}

/// Largest pole modulus.
pub fn spectral_radius(d: &Discrete, kf: f64, kv: f64) -> f64 {
    closed_loop_poles(d, kf, kv)
        .first()
        .map(|p| p.norm())
        .unwrap_or(0.0)
}

/// Pole moduli within this of 1 count as on the unit circle (the undamped model at `K_f = 0`
/// has its poles exactly there).
pub const UNIT_CIRCLE_TOL: f64 = 1e-9;

/// Smallest `K_f ≥ 0` at which the closed loop has a pole of modulus ≥ 1 (cli.md), to `tol`.
/// Scans `K_f` on a grid of step 1e-3 up to `kf_max`, then bisects the first unstable cell.
/// `None` when the loop is stable on the whole range.
pub fn critical_kf(d: &Discrete, kv: f64, kf_max: f64, tol: f64) -> Option<f64> {
    let unstable = |kf: f64| spectral_radius(d, kf, kv) >= 1.0 - UNIT_CIRCLE_TOL;
    if unstable(0.0) {
        return Some(0.0);
    }
    let step = 1e-3;
    let mut lo = 0.0;
    let mut k = 1;
    loop {
        let hi = (k as f64 * step).min(kf_max);
        if unstable(hi) {
            let (mut a, mut b) = (lo, hi);
            while b - a > tol {
                let m = 0.5 * (a + b);
                if unstable(m) {
                    b = m;
                } else {
                    a = m;
                }
            }
            return Some(0.5 * (a + b));
        }
        if hi >= kf_max {
            return None;
        }
        lo = hi;
        k += 1;
    }
}

/// One cell of a `K_f × K_v` sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepCell {
    /// K_f.
    pub kf: f64,
    /// K_v.
    pub kv: f64,
    /// Largest closed-loop pole modulus.
    pub spectral_radius: f64,
    /// True when every pole is strictly inside the unit circle.
    pub stable: bool,
}

/// Spectral radius over the grid `kfs × kvs` (row-major: kv outer, kf inner).
pub fn sweep(d: &Discrete, kfs: &[f64], kvs: &[f64]) -> Vec<SweepCell> {
    let mut out = Vec::with_capacity(kfs.len() * kvs.len());
    for &kv in kvs {
        for &kf in kfs {
            let r = spectral_radius(d, kf, kv);
            out.push(SweepCell {
                kf,
                kv,
                spectral_radius: r,
                stable: r < 1.0 - UNIT_CIRCLE_TOL,
            });
        }
    }
    out
}

/// Outcome of one replay run of the cli.md `fitted` test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayCheck {
    /// K_f of the run.
    pub kf: f64,
    /// Peak-to-peak contact force over the last second, N.
    pub last_second_p2p_n: f64,
    /// Whether the tip stayed on the sensor over the last second.
    pub in_contact: bool,
    /// The cli.md verdict: p2p < 10 % of f_d and in contact.
    pub stable: bool,
}

/// One replay of cli.md's test: 5 s of Eq. 9 from rest in light contact, every effect of the
/// model on, measurement noise off (quantisation kept, it is deterministic).
pub fn replay_check(
    model: &crate::ArmModel,
    kf: f64,
    kv: f64,
    fd: f64,
) -> crate::Result<ReplayCheck> {
    let mut m = model.clone();
    m.measurement.force_noise_n = 0.0;
    m.measurement.theta_noise_rad = 0.0;
    m.measurement.theta_dot_noise_rad_s = 0.0;
    m.measurement.strain_noise = 0.0;
    let law = crate::Law::Explicit {
        law: crate::ExplicitForce {
            kf,
            kv,
            fd,
            length_m: m.length_m,
        },
    };
    let n = (5.0 / m.sample_period_s).round() as usize + 1;
    let mut sim = crate::hybrid::HybridSim::new(&m, true, crate::hybrid::HybridOptions::default())?;
    let tr = sim.run(&law, n, None)?;
    let w = ((1.0 / m.sample_period_s).round() as usize).min(tr.force.len());
    let last = &tr.force[tr.force.len() - w..];
    let finite = last.iter().all(|v| v.is_finite()) && tr.len() == n;
    let p2p = if finite {
        last.iter().cloned().fold(f64::MIN, f64::max)
            - last.iter().cloned().fold(f64::MAX, f64::min)
    } else {
        f64::INFINITY
    };
    let in_contact = match &tr.in_contact {
        Some(c) => c[c.len() - w..].iter().all(|&c| c),
        None => last.iter().all(|&f| f > 0.0),
    };
    Ok(ReplayCheck {
        kf,
        last_second_p2p_n: p2p,
        in_contact,
        stable: finite && in_contact && p2p < 0.1 * fd.abs(),
    })
}

/// cli.md's `fitted` critical gain: the smallest `K_f ≥ 0` at which [`replay_check`] is not
/// stable, to `tol` (scan in steps of 0.005 up to `kf_max`, then bisection). `None` when
/// every run up to `kf_max` is stable. The replay is nonlinear, so stability need not be
/// monotone in `K_f`; this is the first failure on the grid.
pub fn replay_critical_kf(
    model: &crate::ArmModel,
    kv: f64,
    fd: f64,
    kf_max: f64,
    tol: f64,
) -> crate::Result<Option<f64>> {
    let step = 0.005;
    let mut lo = 0.0;
    if !replay_check(model, 0.0, kv, fd)?.stable {
        return Ok(Some(0.0));
    }
    let mut k = 1;
    loop {
        let hi = (k as f64 * step).min(kf_max);
        if !replay_check(model, hi, kv, fd)?.stable {
            let (mut a, mut b) = (lo, hi);
            while b - a > tol {
                let m = 0.5 * (a + b);
                if replay_check(model, m, kv, fd)?.stable {
                    a = m;
                } else {
                    b = m;
                }
            }
            return Ok(Some(0.5 * (a + b)));
        }
        if hi >= kf_max {
            return Ok(None);
        }
        lo = hi;
        k += 1;
    }
}
