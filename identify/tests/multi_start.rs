//! `FitSettings::starts`: the whole procedure from several starts, the optimum of lowest
//! cost on common weights kept. On the sweep's seed 1 (truth drawn by the generator, rig
//! perturbed per seed) the single start lands in a wrong basin: viscous friction ×5.7,
//! ζ₁ +66.8 %, the filter −77 % (README, identification table). Four starts find the basin
//! of the truth, and so do the further starts `FitSettings::stall_restarts` adds when LM
//! ends stalled within two iterations of the staged start, as it does there. (With the
//! coordinate-wise stage-1 friction grid, `FrictionGrid::Coordinate`, and without the
//! static-level hold, `FitSettings::static_hold`: the default joint grid starts seed 1 in
//! the truth's basin, with no stall to restart from, and with the hold the single start's
//! ζ₁ comes within tolerance.)

mod oe_common;
use oe_common as common;

use flexarm_datasets::Truth;
use flexarm_identify::fit::{fit_campaign, FitResult, FitSettings, FrictionGrid};

/// The default settings with the coordinate-wise stage-1 friction grid (the start that
/// lands seed 1 in its wrong basin) and without the static-level hold (which takes the
/// single start out of it).
fn coordinate() -> FitSettings {
    FitSettings {
        friction_grid: FrictionGrid::Coordinate,
        static_hold: false,
        ..FitSettings::default()
    }
}
use flexarm_simulate::Rig;

#[test]
fn four_starts_leave_the_wrong_basin_of_seed_1() {
    let seed = 1;
    let (data, truth) = common::campaign(&common::rig_of_seed(seed), common::EFFECTS, seed);
    let nominal = common::nominal(&Rig::paper(), common::EFFECTS);
    let settings = FitSettings {
        starts: 4,
        ..coordinate()
    };
    let fit = fit_campaign(&nominal, &data, &settings).unwrap();
    assert_the_best_start_is_within_tolerance(&fit, &truth);
}

#[test]
fn an_early_stall_restarts_and_leaves_the_wrong_basin_of_seed_1() {
    let seed = 1;
    let (data, truth) = common::campaign(&common::rig_of_seed(seed), common::EFFECTS, seed);
    let nominal = common::nominal(&Rig::paper(), common::EFFECTS);
    // Without the further starts: LM stalls at the staged start, in the wrong basin.
    let once = fit_campaign(
        &nominal,
        &data,
        &FitSettings {
            stall_restarts: 0,
            ..coordinate()
        },
    )
    .unwrap();
    // Stalled within two iterations, before the breakaway-level search's LM (which moves
    // the static level by a count here and adds its own iterations).
    assert!(
        once.stalled_early,
        "{:?} after {} iterations",
        once.status, once.lm_iterations
    );
    assert!(
        out_of_tolerance(&once, &truth)
            .iter()
            .any(|f| f.starts_with("mode1_zeta")),
        "{:#?}",
        once.params
    );
    // The default: the early stall is seen and three further starts are tried.
    let fit = fit_campaign(&nominal, &data, &coordinate()).unwrap();
    assert!(
        fit.notes
            .iter()
            .any(|n| n.contains("3 further start(s) tried")),
        "{:#?}",
        fit.notes
    );
    assert_the_best_start_is_within_tolerance(&fit, &truth);
}

/// `fit` came from several starts and every parameter is within tolerance.
fn assert_the_best_start_is_within_tolerance(fit: &FitResult, truth: &Truth) {
    assert!(
        fit.notes.iter().any(|n| n.starts_with("multi-start:")),
        "{:#?}",
        fit.notes
    );
    let failures = out_of_tolerance(fit, truth);
    assert!(failures.is_empty(), "{failures:#?}\n{:#?}", fit.notes);
}

/// The parameters outside the identify issue's tolerances (viscous friction: 20 %), each
/// with its value against the truth.
fn out_of_tolerance(fit: &FitResult, truth: &Truth) -> Vec<String> {
    let mut failures = Vec::new();
    for (name, tol) in [
        ("mode1_zeta", 0.2),
        ("mode2_zeta", 0.2),
        ("sensor_filter_hz", 0.15),
        ("friction_static_nm", 0.1),
        ("friction_coulomb_nm", 0.1),
        ("friction_viscous_nms", 0.2),
        ("mode1_hz", 0.01),
        ("mode2_hz", 0.01),
    ] {
        let (v, t) = (fit.params.get(name).unwrap(), truth.params[name]);
        if (v / t - 1.0).abs() > tol {
            failures.push(format!(
                "{name}: {v:.5e} vs {t:.5e} ({:+.1} %)",
                100.0 * (v / t - 1.0)
            ));
        }
    }
    failures
}
