//! The generalized symmetric eigenproblem `K φ = ω² M φ` of a finite-element or modal link,
//! solved so that the low and the high ends of a wide spectrum both keep their digits.
//!
//! A dense solver on `L⁻¹ K L⁻ᵀ` (`M = L Lᵀ`) has an absolute eigenvalue error of about
//! `ε λ_max`, which for a fine Hermite mesh (`λ_max / λ₁ ~ 10¹¹` at N = 160) leaves the first
//! mode only ~5 digits. Shift–invert with a shift σ, i.e. the standard problem
//! `L_σ⁻¹ M L_σ⁻ᵀ u = (λ + σ)⁻¹ u` with `K + σ M = L_σ L_σᵀ`, has a relative error of about
//! `ε (λ + σ)² / (σ λ)` in mode λ; σ = √(λ₁ λ_max) balances the two ends at `ε √(λ_max / λ₁)`
//! (Parlett, *The Symmetric Eigenvalue Problem*, SIAM 1998, §15.2 on spectral
//! transformation; Bathe, *Finite Element Procedures*, 2nd ed. 2014, §11.2). A first,
//! eigenvalues-only pass on `L⁻¹ K L⁻ᵀ` estimates λ₁ and λ_max for the shift.

use crate::error::{Result, SimError};
use nalgebra::DMatrix;

/// Eigenvalues below `RIGID_REL × σ` (σ the balanced shift) are rigid-body modes: their
/// computed value is `O(ε σ)`, ~10⁶ times smaller than this threshold, while a flexible mode is
/// above `σ √(λ₁/λ_max)`, which is larger than this for any mesh below ~10⁴ elements.
pub const RIGID_REL: f64 = 1e-10;

/// Solution of `K φ = ω² M φ`: eigenvalues `ω²` in rad²/s², ascending, and the mass-normalised
/// eigenvectors as columns (`Φᵀ M Φ = I`, `Φᵀ K Φ = diag(ω²)`).
#[derive(Debug, Clone, PartialEq)]
pub struct Eigen {
    /// ω² in rad²/s², ascending; rigid-body modes are set to exactly 0.
    pub omega_sq: Vec<f64>,
    /// Mass-normalised mode shapes, one column per eigenvalue.
    pub shapes: DMatrix<f64>,
    /// Number of rigid-body (ω = 0) modes at the start of the list.
    pub rigid_modes: usize,
}

fn not_square(what: &'static str) -> SimError {
    SimError::Singular { context: what }
}

/// Solves `K φ = ω² M φ` for symmetric positive definite M and symmetric positive
/// semi-definite K (both n × n). The shapes keep the solver's signs (the callers fix a
/// convention that means something physically, e.g. a positive hub rotation).
pub fn generalized_eigen(m: &DMatrix<f64>, k: &DMatrix<f64>) -> Result<Eigen> {
    let n = m.nrows();
    if m.ncols() != n || k.nrows() != n || k.ncols() != n || n == 0 {
        return Err(not_square(
            "generalized eigenproblem (M, K not square of one size)",
        ));
    }
    let sym = |a: &DMatrix<f64>| (a + a.transpose()) * 0.5;
    let m = sym(m);
    let k = sym(k);
    // Pass 1: spectrum bounds from L⁻¹ K L⁻ᵀ.
    let l = m.clone().cholesky().ok_or(SimError::Singular {
        context: "mass matrix (not positive definite)",
    })?;
    let lm = l.l();
    let x = lm
        .solve_lower_triangular(&k)
        .ok_or(not_square("Cholesky factor of M"))?;
    let s1 = lm
        .solve_lower_triangular(&x.transpose())
        .ok_or(not_square("Cholesky factor of M"))?;
    let ev1 = sym(&s1).symmetric_eigenvalues();
    let lam_max = ev1.iter().copied().fold(0.0_f64, f64::max);
    let sigma = if lam_max > 0.0 {
        let floor = 1e3 * f64::EPSILON * lam_max * n as f64;
        let lam_lo = ev1
            .iter()
            .copied()
            .filter(|&v| v > floor)
            .fold(lam_max, f64::min);
        (lam_lo * lam_max).sqrt()
    } else {
        1.0
    };
    // Pass 2: shift–invert.
    let a = &k + &m * sigma;
    let la = a.cholesky().ok_or(SimError::Singular {
        context: "K + σM (K not positive semi-definite)",
    })?;
    let la = la.l();
    let y = la
        .solve_lower_triangular(&m)
        .ok_or(not_square("Cholesky factor of K + σM"))?;
    let s2 = la
        .solve_lower_triangular(&y.transpose())
        .ok_or(not_square("Cholesky factor of K + σM"))?;
    let eig = sym(&s2).symmetric_eigen();
    let mut order: Vec<usize> = (0..n).collect();
    // Largest μ = 1/(λ+σ) first, i.e. ascending λ.
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let lt = la.transpose();
    let mut omega_sq = Vec::with_capacity(n);
    let mut shapes = DMatrix::zeros(n, n);
    let mut rigid_modes = 0;
    for (c, &i) in order.iter().enumerate() {
        let mu = eig.eigenvalues[i];
        if !(mu.is_finite() && mu > 0.0) {
            return Err(SimError::Singular {
                context: "shift-inverted mass matrix (not positive definite)",
            });
        }
        let u = eig.eigenvectors.column(i).into_owned();
        let v = lt
            .solve_upper_triangular(&u)
            .ok_or(not_square("Cholesky factor of K + σM"))?;
        shapes.set_column(c, &(v / mu.sqrt()));
        let lam = 1.0 / mu - sigma;
        if lam < -RIGID_REL * sigma {
            return Err(SimError::Singular {
                context: "stiffness matrix (not positive semi-definite)",
            });
        }
        if lam < RIGID_REL * sigma {
            rigid_modes += 1;
            omega_sq.push(0.0);
        } else {
            omega_sq.push(lam);
        }
    }
    Ok(Eigen {
        omega_sq,
        shapes,
        rigid_modes,
    })
}
