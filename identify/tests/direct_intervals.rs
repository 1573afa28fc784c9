//! `FitSettings::direct_intervals`: the closed-loop optimum refined with the direct replay,
//! each 95 % interval widened to the hull of the two. On the identify sweep's seed 3 (truth
//! drawn by the generator, rig perturbed per seed) the closed-loop fit's own intervals miss
//! the truth of four parameters (mode 1, the delay, the filter, static friction: the
//! replay's error of its realisation, `docs/intervals.md`); the hull holds every one, and
//! stays within a few times the closed-loop width. (On the path of the coordinate-wise
//! stage-1 friction grid, `FrictionGrid::Coordinate`, where the case was found: with the
//! default joint grid seed 3 ends elsewhere, its closed-loop stiffness interval collapsed to
//! 0.0005 % by a finite-difference step across an event, which the hull widens 53×.)

mod oe_common;
use oe_common as common;

use flexarm_identify::fit::{fit_campaign, FitResult, FitSettings, FrictionGrid};
use flexarm_simulate::Rig;

fn outside(fit: &FitResult, truth: &flexarm_datasets::Truth) -> Vec<String> {
    fit.estimates
        .iter()
        .filter_map(|e| {
            let t = truth.params[&e.name];
            let (a, b) = e.interval_95?;
            (!(a <= t && t <= b)).then(|| format!("{}: {t:.5e} outside [{a:.5e}, {b:.5e}]", e.name))
        })
        .collect()
}

#[test]
fn the_hull_of_the_two_replays_holds_the_truth_on_seed_3() {
    let seed = 3;
    let (data, truth) = common::campaign(&common::rig_of_seed(seed), common::EFFECTS, seed);
    let nominal = common::nominal(&Rig::paper(), common::EFFECTS);
    let closed = fit_campaign(
        &nominal,
        &data,
        &FitSettings {
            direct_intervals: false,
            friction_grid: FrictionGrid::Coordinate,
            ..FitSettings::default()
        },
    )
    .unwrap();
    let missed = outside(&closed, &truth);
    assert!(missed.len() >= 2, "the closed-loop intervals: {missed:#?}");
    let fit = fit_campaign(
        &nominal,
        &data,
        &FitSettings {
            friction_grid: FrictionGrid::Coordinate,
            ..FitSettings::default()
        },
    )
    .unwrap();
    assert!(
        fit.notes.iter().any(|n| n.starts_with("direct intervals:")),
        "{:#?}",
        fit.notes
    );
    let missed = outside(&fit, &truth);
    assert!(missed.is_empty(), "{missed:#?}\n{:#?}", fit.notes);
    for (e, c) in fit.estimates.iter().zip(&closed.estimates) {
        assert_eq!(e.name, c.name);
        // The estimates are the closed-loop fit's; the intervals only grow.
        assert_eq!(e.value, c.value, "{}", e.name);
        let ((a, b), (p, q)) = (e.interval_95.unwrap(), c.interval_95.unwrap());
        assert!(
            a <= p && q <= b,
            "{}: [{a}, {b}] against [{p}, {q}]",
            e.name
        );
        assert!(
            b - a <= 6.0 * (q - p),
            "{}: the hull [{a:.5e}, {b:.5e}] against the closed-loop [{p:.5e}, {q:.5e}]",
            e.name
        );
    }
}
