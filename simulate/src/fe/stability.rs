//! The finite-element link's locked-contact linear model (Eq. 6–8) for the stability analysis
//! of Eq. 9.
//!
//! The FE link locked to the sensor (`M + m_s J Jᵀ`, `K + k_s J Jᵀ`, J the tip row) is reduced
//! to its K lowest *locked* modes Ψ (mass-normalised with the locked mass): `η̈ + Ω² η = Ψᵀ g τ`,
//! g the hub row. The state is `(η, η̇)`, the output the contact force `k_s J Ψ η`, and the hub
//! angle and rate read `g Ψ η` and `g Ψ η̇` — the rows [`crate::stability::closed_loop_matrix`]
//! uses for the tachometer. The zero-order hold is [`crate::linalg::zoh`] (Eq. 8). Truncating
//! to the lowest locked modes is the locked-model analogue of the paper's two assumed modes,
//! without its hub coupling error (`../shared/seed/NOTES.md` item 5); modes far above the
//! Nyquist frequency would alias in a 1 kHz loop and are left to the full simulator.

use super::LinkStructure;
use crate::error::{Result, SimError};
use crate::model::{Discrete, StateSpace};

fn project(row: &[f64], psi: &nalgebra::DMatrix<f64>, k: usize) -> Vec<f64> {
    (0..k)
        .map(|c| row.iter().enumerate().map(|(i, r)| r * psi[(i, c)]).sum())
        .collect()
}

/// The continuous locked state space of `link` reduced to its `locked_modes` lowest locked
/// modes: state `(η, η̇)`, input the hub torque, `h_force` the contact force `k_s · tip`.
/// Errors: `locked_modes` 0 or more than the structure's coordinates, a sensor stiffness that
/// is not > 0, a sensor mass that is not ≥ 0.
pub fn locked_state_space(
    link: &LinkStructure,
    sensor_mass_kg: f64,
    sensor_stiffness_n_per_m: f64,
    locked_modes: usize,
) -> Result<StateSpace> {
    if locked_modes == 0 || locked_modes > link.n_q() {
        return Err(SimError::InvalidInput {
            what: "fe locked modes",
            value: locked_modes as f64,
            reason: "must be between 1 and the link's number of coordinates",
        });
    }
    if !(sensor_stiffness_n_per_m.is_finite() && sensor_stiffness_n_per_m > 0.0) {
        return Err(SimError::InvalidInput {
            what: "sensor stiffness_n_per_m",
            value: sensor_stiffness_n_per_m,
            reason: "the locked model needs a sensor spring > 0",
        });
    }
    let e = link.locked_eigen(sensor_mass_kg, sensor_stiffness_n_per_m)?;
    let nq = locked_modes;
    let nx = 2 * nq;
    let g = project(&link.hub_row, &e.shapes, nq);
    let tip = project(&link.tip_row, &e.shapes, nq);
    let mut a = vec![0.0; nx * nx];
    let mut b = vec![0.0; nx];
    for i in 0..nq {
        a[i * nx + nq + i] = 1.0;
        a[(nq + i) * nx + i] = -e.omega_sq[i];
        b[nq + i] = g[i];
    }
    let on_position = |r: &[f64]| {
        let mut v = vec![0.0; nx];
        v[..nq].copy_from_slice(r);
        v
    };
    let h_tip = on_position(&tip);
    let h_force = h_tip.iter().map(|v| v * sensor_stiffness_n_per_m).collect();
    let h_strain = link
        .strain_row
        .as_ref()
        .map(|r| on_position(&project(r, &e.shapes, nq)));
    let mut h_theta_dot = vec![0.0; nx];
    h_theta_dot[nq..].copy_from_slice(&g);
    Ok(StateSpace {
        n_q: nq,
        a,
        b,
        h_force,
        h_tip,
        h_strain,
        h_theta: on_position(&g),
        h_theta_dot,
    })
}

/// [`locked_state_space`] under a zero-order hold of period `sample_period_s` (Eq. 8), ready
/// for [`crate::stability::critical_kf`].
pub fn locked_discrete(
    link: &LinkStructure,
    sensor_mass_kg: f64,
    sensor_stiffness_n_per_m: f64,
    locked_modes: usize,
    sample_period_s: f64,
) -> Result<Discrete> {
    let ss = locked_state_space(link, sensor_mass_kg, sensor_stiffness_n_per_m, locked_modes)?;
    Discrete::of(ss, sample_period_s)
}
