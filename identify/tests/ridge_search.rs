//! `FitSettings::ridge_search`: along the Coulomb–viscous ridge the cost of the stick-slip
//! runs has ledges LM stops on; probes of the Coulomb level moved by ±0.05–0.5 % along the
//! ridge and along its profile find a lower cost past them. On two campaigns of the identify
//! sweep (truth drawn by the generator, rig perturbed per seed; the fitter never sees the
//! truth) whose fits without the search end 1.5× above the cost they reach with it on the
//! data's noise levels:
//! - seed 4: the pair's ridge (the rest held) finds it;
//! - seed 19: only the profile (every free parameter following) does.
//!
//! With the search the fit's Coulomb and viscous levels come out closer to the truth, within
//! 0.2 %, and their intervals hold it. Both fits run without the static-level hold
//! (`FitSettings::static_hold`), which runs after the search: on these two seeds the hold
//! alone also takes LM off the ledge (to the same cost within 0.003 %).

mod oe_common;
use oe_common as common;

use flexarm_identify::fit::{common_cost, default_free, fit_campaign, FitResult, FitSettings};
use flexarm_simulate::Rig;

fn holds(fit: &FitResult, truth: &flexarm_datasets::Truth, name: &str) -> bool {
    let e = fit.estimates.iter().find(|e| e.name == name).unwrap();
    let t = truth.params[name];
    e.interval_95.is_some_and(|(a, b)| a <= t && t <= b)
}

/// Fits sweep seed `seed` with and without the search; checks the note names `direction`,
/// that the cost on the data's noise levels falls by a quarter or more, and the friction
/// levels.
fn check(seed: u64, direction: &str) {
    let (data, truth) = common::campaign(&common::rig_of_seed(seed), common::EFFECTS, seed);
    let nominal = common::nominal(&Rig::paper(), common::EFFECTS);
    let without = fit_campaign(
        &nominal,
        &data,
        &FitSettings {
            ridge_search: false,
            static_hold: false,
            ..FitSettings::default()
        },
    )
    .unwrap();
    let with = fit_campaign(
        &nominal,
        &data,
        &FitSettings {
            static_hold: false,
            ..FitSettings::default()
        },
    )
    .unwrap();
    let note = with
        .notes
        .iter()
        .find(|n| n.starts_with("friction ridge search:"))
        .unwrap_or_else(|| panic!("seed {seed}: no ridge-search note in {:#?}", with.notes));
    assert!(note.contains(direction), "seed {seed}: {note}");
    assert!(
        !without
            .notes
            .iter()
            .any(|n| n.starts_with("friction ridge search")),
        "seed {seed}: {:#?}",
        without.notes
    );
    let free = default_free(&nominal.params());
    let cost = |f: &FitResult| common_cost(&nominal, &data, &free, f.method, &f.params);
    let (c0, c1) = (cost(&without), cost(&with));
    assert!(
        c1 < 0.75 * c0,
        "seed {seed}: cost on the data's noise levels {c1:.1} with the search, {c0:.1} without"
    );
    for name in ["friction_coulomb_nm", "friction_viscous_nms"] {
        let (e0, e1) = (
            common::rel_error(&without, &truth, name),
            common::rel_error(&with, &truth, name),
        );
        assert!(
            e1.abs() < e0.abs() && e1.abs() < 2e-3,
            "seed {seed}: {name} {:+.3} % with the search, {:+.3} % without",
            100.0 * e1,
            100.0 * e0
        );
        assert!(holds(&with, &truth, name), "seed {seed}: {name}");
    }
}

#[test]
fn the_pair_ridge_moves_seed_4_off_its_ledge() {
    check(4, "the Coulomb–viscous ridge");
}

#[test]
fn the_profile_moves_seed_19_off_its_ledge() {
    check(19, "its profile");
}
