//! Step responses of an undamped linear structure `M q̈ + K q = b u(t)`, `y = c · q`, by modal
//! superposition, for comparing models (FE, the paper's formulation, the consistent one) on
//! one figure without a time integrator's own error.
//!
//! With mass-normalised modes φ_i (`Φᵀ M Φ = I`) a unit step from rest gives
//! `y(t) = Σ (c·φ_i)(φ_i·b) (1 − cos ω_i t)/ω_i²`, and `(c·φ_i)(φ_i·b) t²/2` for a rigid mode.
//! Modes above `dynamic_below_hz` keep only their static part `(c·φ_i)(φ_i·b)/ω_i²`: the
//! mode-acceleration correction (Craig and Kurdila, *Fundamentals of Structural Dynamics*,
//! 2nd ed. 2006, §12.3), exact at rest and off only by oscillations too fast for the times
//! asked for (a fine FE mesh has modes at MHz that a 0.1 s figure cannot show).

use super::generalized_eigen;
use crate::error::{Result, SimError};
use nalgebra::DMatrix;

/// Response `c · q(t)` at `times_s` to a unit step input on `b` applied at t = 0 from rest.
/// `dynamic_below_hz`: modes above it contribute statically (`None`: every mode dynamically).
/// Errors when the rows do not match the matrices or the matrices are not a structure.
pub fn step_response(
    m: &DMatrix<f64>,
    k: &DMatrix<f64>,
    input_row: &[f64],
    output_row: &[f64],
    times_s: &[f64],
    dynamic_below_hz: Option<f64>,
) -> Result<Vec<f64>> {
    let n = m.nrows();
    if input_row.len() != n || output_row.len() != n {
        return Err(SimError::InvalidInput {
            what: "step response row length",
            value: input_row.len().max(output_row.len()) as f64,
            reason: "input and output rows must have one entry per coordinate",
        });
    }
    let e = generalized_eigen(m, k)?;
    let w_cut = dynamic_below_hz.map(|f| f * std::f64::consts::TAU);
    let mut modes = Vec::with_capacity(n);
    let mut static_part = 0.0;
    for i in 0..n {
        let phi = e.shapes.column(i);
        let ci: f64 = output_row.iter().zip(phi.iter()).map(|(a, b)| a * b).sum();
        let bi: f64 = input_row.iter().zip(phi.iter()).map(|(a, b)| a * b).sum();
        let w2 = e.omega_sq[i];
        let w = w2.sqrt();
        if i >= e.rigid_modes && w_cut.is_some_and(|c| w > c) {
            static_part += ci * bi / w2;
        } else {
            modes.push((ci * bi, w, i < e.rigid_modes));
        }
    }
    Ok(times_s
        .iter()
        .map(|&t| {
            let dynamic: f64 = modes
                .iter()
                .map(|&(g, w, rigid)| {
                    if rigid {
                        0.5 * g * t * t
                    } else {
                        g * (1.0 - (w * t).cos()) / (w * w)
                    }
                })
                .sum();
            dynamic + if t > 0.0 { static_part } else { 0.0 }
        })
        .collect())
}
