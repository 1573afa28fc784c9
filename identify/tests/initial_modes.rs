//! The data-driven start of mode 1: a start whose mode 1 is far off (a rig file
//! far from the arm) is moved onto the free-motion FRF's peaks before the staged grids, which
//! search only ×0.5–1.6 around the start. Truth and start factors drawn per seed; the fitter
//! sees only the run files.

mod oe_common;

use flexarm_identify::fit::{default_free, initial_estimates};
use flexarm_simulate::experiments::ExperimentKind;
use flexarm_simulate::rng::Rng;

#[test]
fn far_off_modal_starts_are_moved_onto_the_free_motion_peaks() {
    let mut moved_count = std::collections::BTreeMap::new();
    let seeds = [3u64, 8, 21];
    for seed in seeds {
        let rig = oe_common::rig_of_seed(seed);
        let (data, truth) = oe_common::campaign_with(
            &rig,
            "joint_friction,modal_damping",
            seed,
            vec![(ExperimentKind::FreeRandom, 2)],
        );
        let nominal = oe_common::nominal(
            &flexarm_simulate::Rig::paper(),
            "joint_friction,modal_damping",
        );
        let mut p = nominal.params();
        // Each mode off by a factor in [0.5, 0.75] or [1.3, 1.5], beyond the ±15 % the match
        // by proximity accepts.
        let mut rng = Rng::new(seed ^ 0x5eed);
        for name in ["mode1_hz", "mode2_hz"] {
            let f = if rng.uniform() < 0.5 {
                rng.range(0.5, 0.75)
            } else {
                rng.range(1.3, 1.5)
            };
            let v = p.get(name).unwrap();
            p.set(name, v * f).unwrap();
        }
        let start = nominal.with_params(&p).unwrap();
        let free = default_free(&p);
        let notes = initial_estimates(&start, &data, &mut p, &free);
        for name in ["mode1_hz", "mode2_hz"] {
            let est = p.get(name).unwrap();
            let tru = truth.params[name];
            let moved = notes
                .iter()
                .any(|n| n.starts_with(&format!("{name}: start moved")));
            // Moved: within ±20 % (the staged grids then search ×0.5–1.6 around it): the
            // free-motion frequency is matched with mode 2 still at its start, off by up to
            // ×1.5, and friction shifts the peak by a few percent.
            if moved {
                assert!(
                    (est / tru - 1.0).abs() < 0.20,
                    "seed {seed} {name}: start moved to {est}, truth {tru}; notes {notes:?}"
                );
                *moved_count.entry(name).or_insert(0) += 1;
            } else {
                assert_ne!(name, "mode1_hz", "seed {seed}: mode 1 not moved: {notes:?}");
            }
        }
    }
    assert_eq!(moved_count.get("mode1_hz"), Some(&seeds.len()));
    // Mode 2 is never moved (its free-motion peak is distorted by stick-slip).
    assert_eq!(moved_count.get("mode2_hz"), None, "{moved_count:?}");
}
