//! Modal reduction of a link structure to its rigid rotation and K lowest flexible free modes.
//!
//! With the free modes Φ (mass-normalised, `Φᵀ M Φ = I`, `Φᵀ K Φ = diag(ω²)`) and `q = Φ_r η`
//! for the retained columns, the link becomes `η̈ + diag(ω²) η = Φ_rᵀ(hub_row τ + tip_row f)`:
//! a Craig–Bampton-free, plain modal truncation (Craig and Kurdila, *Fundamentals of
//! Structural Dynamics*, 2nd ed. 2006, §10.1). The hub, tip and gauge rows are projected, so a
//! contact with the sensor still acts on the physical tip displacement `tip_row · Φ_r η` and
//! couples the modes (the locked modes are not the free ones). Keeping every mode reproduces
//! the full structure's frequencies exactly; dropping the high ones is what the paper does
//! with its two assumed modes, but with the hub coupled correctly.

use super::LinkStructure;
use crate::error::{Result, SimError};
use nalgebra::DMatrix;

/// A reduced link and the basis it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct ModalReduction {
    /// Circular frequencies ω of the retained free modes in rad/s, ascending, the rigid
    /// rotation's exact 0 first.
    pub omega_rad_s: Vec<f64>,
    /// The retained mass-normalised free modes as columns (n_full × (1 + K)): `q = basis η`.
    pub basis: DMatrix<f64>,
    /// The structure in modal coordinates η: M = I, K = diag(0, ω₁², …), rows projected.
    pub structure: LinkStructure,
}

fn project(row: &[f64], basis: &DMatrix<f64>) -> Vec<f64> {
    (0..basis.ncols())
        .map(|c| row.iter().enumerate().map(|(i, r)| r * basis[(i, c)]).sum())
        .collect()
}

impl LinkStructure {
    /// Reduces to the rigid rotation and the `flexible_modes` lowest flexible free modes.
    /// Errors when more flexible modes are asked for than the structure has.
    pub fn modal_reduction(&self, flexible_modes: usize) -> Result<ModalReduction> {
        let e = self.free_eigen()?;
        let available = self.n_q() - e.rigid_modes;
        if flexible_modes > available {
            return Err(SimError::InvalidInput {
                what: "fe modes",
                value: flexible_modes as f64,
                reason: "more flexible modes than the finite-element link has (2 N)",
            });
        }
        let keep = e.rigid_modes + flexible_modes;
        let basis = e.shapes.columns(0, keep).into_owned();
        let omega_sq = &e.omega_sq[..keep];
        let structure = LinkStructure {
            m: DMatrix::identity(keep, keep),
            k: DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(omega_sq)),
            hub_row: project(&self.hub_row, &basis),
            tip_row: project(&self.tip_row, &basis),
            strain_row: self.strain_row.as_ref().map(|r| project(r, &basis)),
            length_m: self.length_m,
        };
        Ok(ModalReduction {
            omega_rad_s: omega_sq.iter().map(|w2| w2.sqrt()).collect(),
            basis,
            structure,
        })
    }

    /// The structure reduced to the rigid rotation and `flexible_modes` lowest flexible free
    /// modes (see [`LinkStructure::modal_reduction`]).
    pub fn reduced(&self, flexible_modes: usize) -> Result<LinkStructure> {
        Ok(self.modal_reduction(flexible_modes)?.structure)
    }
}
