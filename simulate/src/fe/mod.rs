//! A finite-element reference link (issue 30): the hub and an Euler–Bernoulli beam in Hermite
//! cubic elements, as a linear structure `M q̈ + K q = hub_row τ + tip_row f`.
//!
//! The modal model of [`crate::model`] takes its shapes from Eq. 2 and then, as Appendix A
//! does, puts the hub inertia and the torque on θ alone; this module builds the same link
//! without assumed shapes, so that its frequencies converge to the exact roots of Eq. 2
//! (`../shared/seed/NOTES.md` item 5) and show what the paper's formulation gets wrong.
//!
//! - [`beam`]: the full FE ([`FeLink`]), the beam clamped to the hub, hub inertia on the root
//!   slope, optional tip mass, the strain gauge as curvature × half thickness.
//! - [`eigen`]: the generalized eigenproblem, shift–inverted so that fine meshes keep the
//!   low modes' digits.
//! - [`reduce`]: modal reduction to the rigid rotation and the K lowest flexible free modes.
//! - [`stability`]: the locked model reduced to its lowest locked modes as an Eq. 8
//!   [`crate::Discrete`], for the critical gain of Eq. 9.
//! - [`response`]: exact step responses of undamped structures by modal superposition.
//!
//! Every structure is a [`LinkStructure`]: mass, stiffness and the three rows through which
//! the world acts on it (hub angle, tip displacement, gauge strain), in whatever coordinates
//! (FE nodal or modal). The sensor is not in it: [`LinkStructure::locked_matrices`] adds the
//! locked-contact sensor of Eq. 6 (`m_s`, `k_s` on the tip), and a simulator may instead keep
//! the sensor as its own mass–spring behind a unilateral contact.

pub mod beam;
pub mod contact;
pub mod eigen;
pub mod experiment;
pub mod friction;
pub mod newmark;
pub mod options;
pub mod reduce;
pub mod response;
pub mod sim;
pub mod stability;

pub use beam::FeLink;
pub use eigen::{generalized_eigen, Eigen};
pub use reduce::ModalReduction;

use crate::error::{Result, SimError};
use nalgebra::DMatrix;

/// A linear link structure in some coordinates q (the full FE, or a modal reduction of it).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkStructure {
    /// Mass matrix M (n × n), hub + beam (+ tip mass), no sensor.
    pub m: nalgebra::DMatrix<f64>,
    /// Stiffness matrix K (n × n).
    pub k: nalgebra::DMatrix<f64>,
    /// Hub angle = hub_row · q (the motor torque and joint friction act through it; the encoder and tachometer read it).
    pub hub_row: Vec<f64>,
    /// Tip transverse displacement = tip_row · q (the contact with the sensor acts through it).
    pub tip_row: Vec<f64>,
    /// Surface strain at the gauge = strain_row · q, if the rig has a gauge.
    pub strain_row: Option<Vec<f64>>,
    /// Link length l in m.
    pub length_m: f64,
}

/// `a += w r rᵀ`.
fn add_outer(a: &mut DMatrix<f64>, r: &[f64], w: f64) {
    for i in 0..r.len() {
        if r[i] == 0.0 {
            continue;
        }
        for j in 0..r.len() {
            a[(i, j)] += w * r[i] * r[j];
        }
    }
}

impl LinkStructure {
    /// Number of coordinates n.
    pub fn n_q(&self) -> usize {
        self.m.nrows()
    }

    /// Free-motion modes (nothing at the tip): eigenvalues ω² ascending with the rigid hub
    /// rotation first (ω = 0), and mass-normalised shapes as columns, each signed so that it
    /// turns the hub positively (`hub_row · φ ≥ 0`).
    pub fn free_eigen(&self) -> Result<Eigen> {
        let mut e = generalized_eigen(&self.m, &self.k)?;
        orient(&mut e.shapes, &self.hub_row);
        Ok(e)
    }

    /// Free-motion modes as (ω in rad/s including the rigid rotation's 0, ascending;
    /// mass-normalised shapes as columns, `hub_row · φ ≥ 0`). Modal damping ζ_i applies to
    /// these modes.
    pub fn free_modes(&self) -> Result<(Vec<f64>, DMatrix<f64>)> {
        let e = self.free_eigen()?;
        Ok((e.omega_sq.iter().map(|w2| w2.sqrt()).collect(), e.shapes))
    }

    /// Free-motion natural frequencies in Hz, ascending, the rigid rotation left out.
    pub fn free_hz(&self) -> Result<Vec<f64>> {
        let e = self.free_eigen()?;
        Ok(hz_of(&e))
    }

    /// Mass and stiffness with the force sensor locked to the tip (Eq. 6):
    /// `M + m_s J Jᵀ`, `K + k_s J Jᵀ` with J = `tip_row`.
    pub fn locked_matrices(
        &self,
        sensor_mass_kg: f64,
        sensor_stiffness_n_per_m: f64,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut m = self.m.clone();
        let mut k = self.k.clone();
        add_outer(&mut m, &self.tip_row, sensor_mass_kg);
        add_outer(&mut k, &self.tip_row, sensor_stiffness_n_per_m);
        (m, k)
    }

    /// Locked-contact modes (sensor mass and spring on the tip), ascending, mass-normalised
    /// with the locked mass, `hub_row · φ ≥ 0`. Errors if the sensor values are not finite
    /// and ≥ 0.
    pub fn locked_eigen(
        &self,
        sensor_mass_kg: f64,
        sensor_stiffness_n_per_m: f64,
    ) -> Result<Eigen> {
        check_sensor(sensor_mass_kg, sensor_stiffness_n_per_m)?;
        let (m, k) = self.locked_matrices(sensor_mass_kg, sensor_stiffness_n_per_m);
        let mut e = generalized_eigen(&m, &k)?;
        orient(&mut e.shapes, &self.hub_row);
        Ok(e)
    }

    /// Locked-contact natural frequencies in Hz, ascending (a rigid mode, if the spring is 0,
    /// left out).
    pub fn locked_hz(
        &self,
        sensor_mass_kg: f64,
        sensor_stiffness_n_per_m: f64,
    ) -> Result<Vec<f64>> {
        Ok(hz_of(
            &self.locked_eigen(sensor_mass_kg, sensor_stiffness_n_per_m)?,
        ))
    }
}

fn check_sensor(m_s: f64, k_s: f64) -> Result<()> {
    if !(m_s.is_finite() && m_s >= 0.0) {
        return Err(SimError::InvalidInput {
            what: "sensor mass_kg",
            value: m_s,
            reason: "must be finite and >= 0",
        });
    }
    if !(k_s.is_finite() && k_s >= 0.0) {
        return Err(SimError::InvalidInput {
            what: "sensor stiffness_n_per_m",
            value: k_s,
            reason: "must be finite and >= 0",
        });
    }
    Ok(())
}

fn hz_of(e: &Eigen) -> Vec<f64> {
    e.omega_sq[e.rigid_modes..]
        .iter()
        .map(|w2| w2.sqrt() / std::f64::consts::TAU)
        .collect()
}

/// Flips each column so that `row · φ ≥ 0`.
fn orient(shapes: &mut DMatrix<f64>, row: &[f64]) {
    for c in 0..shapes.ncols() {
        let d: f64 = row
            .iter()
            .enumerate()
            .map(|(i, r)| r * shapes[(i, c)])
            .sum();
        if d < 0.0 {
            shapes.column_mut(c).neg_mut();
        }
    }
}
