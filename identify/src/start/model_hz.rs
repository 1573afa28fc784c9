//! The model's frequencies for each configuration a [`Feature`](super::features::Feature)
//! can belong to: generalized eigenproblems of the free and locked link, the free link with
//! its hub held (the collocated zeros), and the eigenvalues of the discrete Eq. 9 loop.

use flexarm_simulate::model::Configuration;
use flexarm_simulate::stability::closed_loop_poles;
use flexarm_simulate::ArmModel;
use nalgebra::DMatrix;

use super::features::FeatureKind;

/// Closed-loop poles inside this modulus ring down within a few samples and show no peak.
const MIN_POLE_MODULUS: f64 = 0.5;

/// The model's frequencies (Hz, ascending) of a configuration; `None` where the model
/// cannot form it (no sensor for the locked link, a singular mass matrix).
pub fn model_hz(m: &ArmModel, kind: &FeatureKind) -> Option<Vec<f64>> {
    match *kind {
        FeatureKind::FreePole => {
            let (mm, kk) = m.free_matrices();
            ArmModel::natural_hz(&mm, &kk).ok()
        }
        FeatureKind::FreeZero => {
            let (mm, kk) = m.free_matrices();
            let n = held_hub_basis(&m.hub_row())?;
            let mc = n.transpose() * &mm * &n;
            let kc = n.transpose() * &kk * &n;
            ArmModel::natural_hz(&mc, &kc).ok()
        }
        FeatureKind::LockedPole => {
            let (mm, kk) = m.locked_matrices().ok()?;
            ArmModel::natural_hz(&mm, &kk).ok()
        }
        FeatureKind::ClosedLoopPole { kf, kv, period_s } => {
            let d = m.discretize(Configuration::Locked, period_s).ok()?;
            let mut hz: Vec<f64> = closed_loop_poles(&d, kf, kv)
                .into_iter()
                .filter(|z| z.im > 0.0 && z.norm() > MIN_POLE_MODULUS)
                .map(|z| z.arg() / (std::f64::consts::TAU * period_s))
                .collect();
            hz.sort_by(f64::total_cmp);
            Some(hz)
        }
    }
}

/// A basis (columns) of the coordinates that keep the hub angle `g · q` at zero.
fn held_hub_basis(g: &[f64]) -> Option<DMatrix<f64>> {
    let n = g.len();
    let (j, gj) = g
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))?;
    if n < 2 || gj == 0.0 {
        return None;
    }
    let mut basis = DMatrix::zeros(n, n - 1);
    for (col, i) in (0..n).filter(|&i| i != j).enumerate() {
        basis[(i, col)] = 1.0;
        basis[(j, col)] = -g[i] / gj;
    }
    Some(basis)
}

#[cfg(test)]
mod tests {
    use super::*;
    use flexarm_simulate::{ModeSource, Rig};

    fn paper() -> ArmModel {
        ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap()
    }

    #[test]
    fn held_hub_frequencies_are_the_modal_ones_for_a_diagonal_c() {
        // Paper formulation, C diagonal: holding θ leaves 2C ν̈ + diag(ω²) ν = 0, so the
        // zeros are ω_i / √(2 C_ii) with C_ii = 0.5: exactly the modal frequencies.
        let mut m = paper();
        m.modal.c = vec![vec![0.5, 0.0], vec![0.0, 0.5]];
        let z = model_hz(&m, &FeatureKind::FreeZero).unwrap();
        for (i, hz) in z.iter().enumerate() {
            let want = m.modal.omega_sq[i].sqrt() / std::f64::consts::TAU;
            assert!((hz / want - 1.0).abs() < 1e-12, "{hz} vs {want}");
        }
    }

    #[test]
    fn poles_and_zeros_interlace_for_the_collocated_response() {
        let m = paper();
        let p = model_hz(&m, &FeatureKind::FreePole).unwrap();
        let z = model_hz(&m, &FeatureKind::FreeZero).unwrap();
        assert_eq!((p.len(), z.len()), (2, 2));
        assert!(z[0] < p[0] && p[0] < z[1] && z[1] < p[1], "{z:?} {p:?}");
    }

    #[test]
    fn closed_loop_poles_tend_to_the_locked_ones_at_zero_gain() {
        let m = paper();
        let locked = model_hz(&m, &FeatureKind::LockedPole).unwrap();
        let cl = model_hz(
            &m,
            &FeatureKind::ClosedLoopPole {
                kf: 0.0,
                kv: 0.0,
                period_s: 1e-3,
            },
        )
        .unwrap();
        assert_eq!(cl.len(), locked.len());
        for (a, b) in cl.iter().zip(&locked) {
            assert!((a / b - 1.0).abs() < 1e-9, "{a} vs {b}");
        }
    }
}
