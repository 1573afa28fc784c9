//! Mode shapes that follow the hub inertia.
//!
//! The shapes of Eq. 2 depend on the hub: a heavier hub holds the root more nearly clamped.
//! Their integrals (`y_i(l)`, `E_i`, `C_ij`) and the gauge's curvatures therefore change
//! with `hub_inertia_kg_m2`, while the frequencies `ω_i` stay parameters of their own. When
//! a model built from a rig with a beam is given another hub inertia
//! ([`crate::ArmModel::with_params`]), each of those constants is multiplied by the ratio
//! of its Eq. 2 value at the new hub to its value at the old one. For shapes solved from the
//! beam this is the solution at the new hub exactly; for a table (the paper's Table 2, the
//! shapes of the rig file's hub) it is the table carried along Eq. 2, and it leaves the
//! table as given at the rig file's own hub. The ratios telescope, so the result does not
//! depend on the order of changes.

use crate::error::{Result, SimError};
use crate::model::ArmModel;
use crate::modes::{solve_modes, solve_modes_near, ModalData};
use crate::rig::Beam;
use std::sync::{Arc, Mutex, OnceLock};

/// Solutions kept (a fit moves the hub inertia along a few values at a time).
const KEEP: usize = 32;

type Key = [u64; 8];

/// The solutions kept, oldest first.
type Memo = Mutex<Vec<(Key, Arc<ModalData>)>>;

/// Eq. 2's modes of `beam` at `hub`, memoised: a fit asks for the same few hub values in
/// every Jacobian.
fn solved(beam: &Beam, hub: f64, n: usize) -> Result<Arc<ModalData>> {
    static MEMO: OnceLock<Memo> = OnceLock::new();
    let key: Key = [
        beam.length_m.to_bits(),
        beam.width_m.to_bits(),
        beam.thickness_m.to_bits(),
        beam.mass_kg.to_bits(),
        beam.youngs_modulus_pa.to_bits(),
        beam.tip_mass_kg.to_bits(),
        hub.to_bits(),
        n as u64,
    ];
    let memo = MEMO.get_or_init(|| Mutex::new(Vec::new()));
    // The roots of the same beam at the nearest hub kept: where the new ones are looked for.
    let mut guesses: Option<Vec<f64>> = None;
    if let Ok(m) = memo.lock() {
        if let Some((_, v)) = m.iter().find(|(k, _)| *k == key) {
            return Ok(v.clone());
        }
        guesses = m
            .iter()
            .filter(|(k, _)| k[..6] == key[..6] && k[7] == key[7])
            .min_by(|(a, _), (b, _)| {
                let d = |k: &Key| (f64::from_bits(k[6]) / hub).ln().abs();
                d(a).total_cmp(&d(b))
            })
            .and_then(|(_, v)| v.shapes.as_ref())
            .map(|sh| sh.iter().map(|s| s.beta_per_m * beam.length_m).collect());
    }
    let out = Arc::new(match guesses {
        Some(g) => solve_modes_near(beam, hub, n, &g)?,
        None => solve_modes(beam, hub, n)?,
    });
    if let Ok(mut m) = memo.lock() {
        if m.len() >= KEEP {
            m.remove(0);
        }
        m.push((key, out.clone()));
    }
    Ok(out)
}

/// `x` carried from `from` to `to`: by their ratio, or by their difference where `from` is
/// too small to divide by (an off-diagonal `C_ij` near 0).
fn carry(x: f64, from: f64, to: f64, scale: f64) -> f64 {
    if from.abs() > 1e-9 * scale {
        x * (to / from)
    } else {
        x + (to - from)
    }
}

/// Carries `model`'s mode-shape constants from hub inertia `from_hub` to the model's own
/// `hub_inertia_kg_m2`, along the solutions of Eq. 2 for `beam`.
pub fn follow_hub(model: &mut ArmModel, beam: &Beam, from_hub: f64) -> Result<()> {
    let to_hub = model.hub_inertia_kg_m2;
    let n = model.n_modes();
    if n == 0 || to_hub == from_hub {
        return Ok(());
    }
    if !(to_hub.is_finite() && to_hub > 0.0) {
        return Err(SimError::InvalidInput {
            what: "hub_inertia_kg_m2",
            value: to_hub,
            reason: "must be > 0",
        });
    }
    let (a, b) = (solved(beam, from_hub, n)?, solved(beam, to_hub, n)?);
    let md = &mut model.modal;
    let scale_y = a.y_tip.iter().fold(0.0_f64, |s, v| s.max(v.abs()));
    for i in 0..n {
        md.y_tip[i] = carry(md.y_tip[i], a.y_tip[i], b.y_tip[i], scale_y);
    }
    let scale_e = a.e.iter().fold(0.0_f64, |s, v| s.max(v.abs()));
    for i in 0..n {
        md.e[i] = carry(md.e[i], a.e[i], b.e[i], scale_e);
    }
    let scale_c = a.c.iter().flatten().fold(0.0_f64, |s, v| s.max(v.abs()));
    for i in 0..n {
        for j in 0..n {
            md.c[i][j] = carry(md.c[i][j], a.c[i][j], b.c[i][j], scale_c);
        }
    }
    if md.shapes.is_some() {
        md.shapes = b.shapes.clone();
    }
    if let Some((x, gains)) = model.strain_gain.as_mut() {
        if let (Some(ca), Some(cb)) = (a.curvatures(*x), b.curvatures(*x)) {
            let scale = ca.iter().fold(0.0_f64, |s, v| s.max(v.abs()));
            for (g, (u, v)) in gains.iter_mut().zip(ca.iter().zip(&cb)) {
                *g = carry(*g, *u, *v, scale);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ModeSource, Rig};

    fn paper_beam() -> Beam {
        Rig::paper().beam.unwrap()
    }

    #[test]
    fn solved_shapes_carried_to_another_hub_are_the_shapes_solved_there() {
        let beam = paper_beam();
        let h0 = Rig::paper().hub_inertia_kg_m2;
        for f in [0.6, 0.83, 1.0, 1.21, 1.9] {
            let mut m = ArmModel::from_rig(&Rig::paper(), ModeSource::Solve, Some(3)).unwrap();
            m.hub_inertia_kg_m2 = h0 * f;
            follow_hub(&mut m, &beam, h0).unwrap();
            let direct = solve_modes(&beam, h0 * f, 3).unwrap();
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * y.abs().max(1e-12);
            for i in 0..3 {
                assert!(close(m.modal.y_tip[i], direct.y_tip[i]), "f {f} y_tip {i}");
                assert!(close(m.modal.e[i], direct.e[i]), "f {f} e {i}");
                for j in 0..3 {
                    assert!(
                        (m.modal.c[i][j] - direct.c[i][j]).abs()
                            <= 1e-9 * direct.c[i][i].abs().max(direct.c[j][j].abs()),
                        "f {f} c {i}{j}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_table_is_kept_at_its_own_hub_and_carried_without_regard_to_the_path() {
        let beam = paper_beam();
        let rig = Rig::paper();
        let h0 = rig.hub_inertia_kg_m2;
        let table = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
        // There and back: the table again.
        let mut m = table.clone();
        m.hub_inertia_kg_m2 = 1.3 * h0;
        follow_hub(&mut m, &beam, h0).unwrap();
        assert!((m.modal.e[0] / table.modal.e[0] - 1.0).abs() > 1e-3);
        m.hub_inertia_kg_m2 = h0;
        follow_hub(&mut m, &beam, 1.3 * h0).unwrap();
        for i in 0..table.n_modes() {
            assert!((m.modal.e[i] / table.modal.e[i] - 1.0).abs() < 1e-12);
            assert!((m.modal.y_tip[i] / table.modal.y_tip[i] - 1.0).abs() < 1e-12);
        }
        // In two steps or one: the same constants.
        let mut two = table.clone();
        two.hub_inertia_kg_m2 = 0.9 * h0;
        follow_hub(&mut two, &beam, h0).unwrap();
        two.hub_inertia_kg_m2 = 0.75 * h0;
        follow_hub(&mut two, &beam, 0.9 * h0).unwrap();
        let mut one = table.clone();
        one.hub_inertia_kg_m2 = 0.75 * h0;
        follow_hub(&mut one, &beam, h0).unwrap();
        for i in 0..table.n_modes() {
            assert!((two.modal.e[i] / one.modal.e[i] - 1.0).abs() < 1e-12);
            for j in 0..table.n_modes() {
                assert!(
                    (two.modal.c[i][j] - one.modal.c[i][j]).abs() < 1e-12 * one.modal.c[i][i].abs()
                );
            }
        }
    }

    #[test]
    fn roots_found_near_a_guess_are_the_scanned_roots() {
        let beam = paper_beam();
        let h0 = Rig::paper().hub_inertia_kg_m2;
        let at = |h: f64| solve_modes(&beam, h, 3).unwrap();
        let bl = |m: &ModalData| -> Vec<f64> {
            m.shapes
                .as_ref()
                .unwrap()
                .iter()
                .map(|s| s.beta_per_m * beam.length_m)
                .collect()
        };
        for f in [0.5, 0.8, 1.25, 2.0] {
            let scanned = at(h0 * f);
            let near = solve_modes_near(&beam, h0 * f, 3, &bl(&at(h0))).unwrap();
            for (a, b) in bl(&scanned).iter().zip(bl(&near)) {
                assert!((a - b).abs() < 1e-12 * a, "f {f}: {a} vs {b}");
            }
            assert_eq!(scanned.y_tip.len(), near.y_tip.len());
            for (a, b) in scanned.e.iter().zip(&near.e) {
                assert!((a - b).abs() < 1e-10 * a.abs());
            }
        }
        // A guess far from any root falls back on the scan.
        let far = solve_modes_near(&beam, h0, 2, &[0.3, 40.0]).unwrap();
        let scanned = at(h0);
        assert!((bl(&far)[1] / bl(&scanned)[1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn orthogonality_holds_at_every_hub() {
        // The Eq. 2 shapes are orthogonal to the rigid rotation through the hub:
        // 2E_i + I_h y_i'(0) = 0 at the hub they were solved for (NOTES.md item 5).
        let beam = paper_beam();
        let h0 = Rig::paper().hub_inertia_kg_m2;
        for f in [0.7, 1.4] {
            let mut m = ArmModel::from_rig(&Rig::paper(), ModeSource::Solve, Some(2)).unwrap();
            m.hub_inertia_kg_m2 = h0 * f;
            follow_hub(&mut m, &beam, h0).unwrap();
            let slopes: Vec<f64> = m
                .modal
                .shapes
                .as_ref()
                .unwrap()
                .iter()
                .map(|s| s.derivative(1, 0.0))
                .collect();
            for i in 0..2 {
                let r = 2.0 * m.modal.e[i] + m.hub_inertia_kg_m2 * slopes[i];
                assert!(r.abs() < 1e-6 * m.modal.e[i].abs(), "f {f} mode {i}: {r}");
            }
        }
    }
}
