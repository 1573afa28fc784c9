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
