//! The link as N Euler–Bernoulli elements with Hermite cubic shape functions, clamped to the
//! hub (issue 30).
//!
//! Coordinates, n = 2N + 1: `q₀ = φ = w'(0)`, the hub angle (the beam's root is clamped to the
//! hub, so the hub turns with the root slope; the root displacement is pinned, `w(0) = 0`),
//! then per node j = 1..N at `x_j = j l / N` the transverse displacement `w_j` (index 2j − 1)
//! and slope `w'_j` (index 2j). `w` is the linearised absolute transverse displacement, in
//! the sign of the modal model ([`crate::model`]: `w(x) = x θ + Σ y_i(x) ν_i`, a positive
//! torque turns φ positively and pushes the tip toward +w, the sensor).
//!
//! Element matrices (length h, DOFs `(w_a, w'_a, w_b, w'_b)`) are the standard consistent
//! ones, `K_e = EI/h³ [12, 6h, −12, 6h; …]`, `M_e = μh/420 [156, 22h, 54, −13h; …]`
//! (Przemieniecki, *Theory of Matrix Structural Analysis*, 1968, §5 and §11; Cook et al.,
//! *Concepts and Applications of Finite Element Analysis*, 4th ed., §4.2, §11.3). The hub
//! inertia I_h is added on φ, the tip mass of `beam.tip_mass_kg` on `w_N` (a point mass, as in
//! the tip condition of Eq. 2). Hermite cubics make the static deflection under end loads
//! exact at the nodes and the eigenvalues converge as h⁴ (Strang and Fix, *An Analysis of the
//! Finite Element Method*, 1973, §6.3).
//!
//! The gauge reads the surface strain `(h_t/2) w''(x_g)`, the second derivatives of the
//! element's shape functions at `x_g`: piecewise linear curvature, exact for end loads.

use super::LinkStructure;
use crate::error::{Result, SimError};
use crate::rig::{Beam, Rig};
use nalgebra::DMatrix;

/// The finite-element link of one rig.
#[derive(Debug, Clone, PartialEq)]
pub struct FeLink {
    /// Rig name.
    pub rig: String,
    /// Number of elements N (≥ 2).
    pub elements: usize,
    /// Element length h = l / N in m.
    pub element_length_m: f64,
    /// Hub inertia I_h in kg·m² (on coordinate 0).
    pub hub_inertia_kg_m2: f64,
    /// The beam as given by the rig.
    pub beam: Beam,
    /// Position of the strain gauge in m, if the rig has one.
    pub strain_x_m: Option<f64>,
    /// M, K and the hub, tip and strain rows in the nodal coordinates above.
    pub structure: LinkStructure,
}

/// Hermite cubic shape functions on an element of length h at `ξ = (x − x_a)/h ∈ [0, 1]`:
/// (values, second derivatives in 1/m²·(m or 1)) for DOFs `(w_a, w'_a, w_b, w'_b)`.
pub fn hermite(xi: f64, h: f64) -> ([f64; 4], [f64; 4]) {
    let (x2, x3) = (xi * xi, xi * xi * xi);
    let n = [
        1.0 - 3.0 * x2 + 2.0 * x3,
        h * (xi - 2.0 * x2 + x3),
        3.0 * x2 - 2.0 * x3,
        h * (x3 - x2),
    ];
    let d2 = [
        (12.0 * xi - 6.0) / (h * h),
        (6.0 * xi - 4.0) / h,
        (6.0 - 12.0 * xi) / (h * h),
        (6.0 * xi - 2.0) / h,
    ];
    (n, d2)
}

impl FeLink {
    /// Index of node j's displacement `w_j` (None for the pinned root, j = 0).
    pub fn w_index(node: usize) -> Option<usize> {
        (node > 0).then(|| 2 * node - 1)
    }
    /// Index of node j's slope `w'_j` (node 0's slope is the hub angle, index 0).
    pub fn slope_index(node: usize) -> usize {
        2 * node
    }

    /// Builds the FE link of `rig` with `elements` elements. Errors: fewer than 2 elements
    /// (`fe elements`), a rig without beam.
    pub fn new(rig: &Rig, elements: usize) -> Result<FeLink> {
        if elements < 2 {
            return Err(SimError::InvalidInput {
                what: "fe elements",
                value: elements as f64,
                reason: "the finite-element link needs at least 2 elements",
            });
        }
        let beam = rig.beam.clone().ok_or(SimError::MissingRigData {
            rig: rig.name.clone(),
            what: "beam",
        })?;
        let l = beam.length_m;
        let h = l / elements as f64;
        let ei = beam.ei_n_m2();
        let mu = beam.mu_kg_per_m();
        let n = 2 * elements + 1;
        let ke = {
            let c = ei / h.powi(3);
            let h2 = h * h;
            [
                [12.0, 6.0 * h, -12.0, 6.0 * h],
                [6.0 * h, 4.0 * h2, -6.0 * h, 2.0 * h2],
                [-12.0, -6.0 * h, 12.0, -6.0 * h],
                [6.0 * h, 2.0 * h2, -6.0 * h, 4.0 * h2],
            ]
            .map(|r| r.map(|v| c * v))
        };
        let me = {
            let c = mu * h / 420.0;
            let h2 = h * h;
            [
                [156.0, 22.0 * h, 54.0, -13.0 * h],
                [22.0 * h, 4.0 * h2, 13.0 * h, -3.0 * h2],
                [54.0, 13.0 * h, 156.0, -22.0 * h],
                [-13.0 * h, -3.0 * h2, -22.0 * h, 4.0 * h2],
            ]
            .map(|r| r.map(|v| c * v))
        };
        let mut m = DMatrix::zeros(n, n);
        let mut k = DMatrix::zeros(n, n);
        for e in 0..elements {
            let dofs = Self::element_dofs(e);
            for a in 0..4 {
                let Some(ia) = dofs[a] else { continue };
                for b in 0..4 {
                    let Some(ib) = dofs[b] else { continue };
                    m[(ia, ib)] += me[a][b];
                    k[(ia, ib)] += ke[a][b];
                }
            }
        }
        m[(0, 0)] += rig.hub_inertia_kg_m2;
        let tip = Self::w_index(elements).expect("tip node is not the root");
        m[(tip, tip)] += beam.tip_mass_kg;

        let mut hub_row = vec![0.0; n];
        hub_row[0] = 1.0;
        let mut tip_row = vec![0.0; n];
        tip_row[tip] = 1.0;
        let mut fe = FeLink {
            rig: rig.name.clone(),
            elements,
            element_length_m: h,
            hub_inertia_kg_m2: rig.hub_inertia_kg_m2,
            beam,
            strain_x_m: rig.strain_x_m,
            structure: LinkStructure {
                m,
                k,
                hub_row,
                tip_row,
                strain_row: None,
                length_m: l,
            },
        };
        if let Some(x) = rig.strain_x_m {
            let half_t = 0.5 * fe.beam.thickness_m;
            let curv = fe.curvature_row(x)?;
            fe.structure.strain_row = Some(curv.iter().map(|c| half_t * c).collect());
        }
        Ok(fe)
    }

    /// Global indices of element e's DOFs `(w_a, w'_a, w_b, w'_b)`; `None` for the pinned root
    /// displacement.
    pub fn element_dofs(e: usize) -> [Option<usize>; 4] {
        [
            Self::w_index(e),
            Some(Self::slope_index(e)),
            Self::w_index(e + 1),
            Some(Self::slope_index(e + 1)),
        ]
    }

    /// The element holding x and the local coordinate ξ ∈ [0, 1] (a node belongs to the
    /// element on its right, the tip to the last element). Errors off the beam.
    fn locate(&self, x_m: f64) -> Result<(usize, f64)> {
        let l = self.beam.length_m;
        if !(x_m.is_finite() && (0.0..=l).contains(&x_m)) {
            return Err(SimError::InvalidInput {
                what: "position on the link x_m",
                value: x_m,
                reason: "must lie on the beam, in [0, beam.length_m]",
            });
        }
        let h = self.element_length_m;
        let e = ((x_m / h).floor() as usize).min(self.elements - 1);
        Ok((e, (x_m - e as f64 * h) / h))
    }

    /// The row over q giving the transverse displacement `w(x)` (Hermite interpolation).
    pub fn displacement_row(&self, x_m: f64) -> Result<Vec<f64>> {
        let (e, xi) = self.locate(x_m)?;
        let (nv, _) = hermite(xi, self.element_length_m);
        Ok(self.scatter(e, &nv))
    }

    /// The row over q giving the curvature `w''(x)` in 1/m² (linear within an element).
    pub fn curvature_row(&self, x_m: f64) -> Result<Vec<f64>> {
        let (e, xi) = self.locate(x_m)?;
        let (_, d2) = hermite(xi, self.element_length_m);
        Ok(self.scatter(e, &d2))
    }

    fn scatter(&self, e: usize, local: &[f64; 4]) -> Vec<f64> {
        let mut row = vec![0.0; self.structure.n_q()];
        for (d, v) in Self::element_dofs(e).iter().zip(local) {
            if let Some(i) = d {
                row[*i] += v;
            }
        }
        row
    }

    /// Node positions x_j = j h in m, j = 0..N.
    pub fn node_x_m(&self) -> Vec<f64> {
        (0..=self.elements)
            .map(|j| j as f64 * self.element_length_m)
            .collect()
    }
}
