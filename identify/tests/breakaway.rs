//! `FitSettings::breakaway_search`: the static friction level is resolved in whole counts of
//! the rig's torque quantiser (a breakaway happens when the applied, quantised torque exceeds
//! it, so every level within one count breaks away on the same sample of the torque ramp).
//! On the identify sweep's campaigns (truth drawn by the generator, rig perturbed per seed;
//! the fitter never sees the truth):
//! - seed 4's fit settles two counts high, with the Coulomb level traded against it; the
//!   search steps the level back and refits the sliding friction, and every friction
//!   parameter comes out at the truth within its interval (on the path of the
//!   coordinate-wise stage-1 friction grid, `FrictionGrid::Coordinate`, where this case was
//!   found; with the default joint grid the search steps seed 4 back two counts as well, but
//!   the fit ends in a worse optimum, Coulomb −0.14 % outside its interval: `identify/README.md`);
//! - seed 10's fit is on the truth's count but its Jacobian interval (a linearisation of a
//!   staircase) misses the truth; the likelihood-ratio range over the open-loop runs holds
//!   it, and is about one count wide, as the quantiser says it must be.

mod oe_common;
use oe_common as common;

use flexarm_identify::fit::{fit_campaign, FitResult, FitSettings, FrictionGrid};
use flexarm_simulate::Rig;

fn estimate(fit: &FitResult, name: &str) -> (f64, (f64, f64)) {
    let e = fit.estimates.iter().find(|e| e.name == name).unwrap();
    (e.value, e.interval_95.unwrap())
}

fn count(nominal: &flexarm_simulate::ArmModel) -> f64 {
    nominal.chain.as_ref().unwrap().torque_per_count_nm()
}

/// Sweep seed `seed`'s campaign and truth, the stock model, and its fit without the search
/// (with the stage-1 friction grid `grid`).
fn without_the_search(
    seed: u64,
    grid: FrictionGrid,
) -> (
    flexarm_identify::campaign::FitData,
    flexarm_datasets::Truth,
    flexarm_simulate::ArmModel,
    FitResult,
) {
    let (data, truth) = common::campaign(&common::rig_of_seed(seed), common::EFFECTS, seed);
    let nominal = common::nominal(&Rig::paper(), common::EFFECTS);
    let without = fit_campaign(
        &nominal,
        &data,
        &FitSettings {
            breakaway_search: false,
            friction_grid: grid,
            ..FitSettings::default()
        },
    )
    .unwrap();
    (data, truth, nominal, without)
}

const FRICTION: [&str; 3] = [
    "friction_static_nm",
    "friction_coulomb_nm",
    "friction_viscous_nms",
];

#[test]
fn a_breakaway_level_two_counts_off_is_stepped_back_on_seed_4() {
    let grid = FrictionGrid::Coordinate;
    let (data, truth, nominal, without) = without_the_search(4, grid);
    let q = count(&nominal);
    let st = truth.params["friction_static_nm"];
    let (s0, _) = estimate(&without, "friction_static_nm");
    assert!(
        (s0 - st) > q,
        "without the search: static {s0:.5e} against the truth {st:.5e} (count {q:.3e})"
    );
    let fit = fit_campaign(
        &nominal,
        &data,
        &FitSettings {
            friction_grid: grid,
            ..FitSettings::default()
        },
    )
    .unwrap();
    assert!(
        fit.notes
            .iter()
            .any(|n| n.contains("the breakaway level -") && n.contains("count(s) away")),
        "{:#?}",
        fit.notes
    );
    let (s1, _) = estimate(&fit, "friction_static_nm");
    assert!(
        (s1 - st).abs() < q,
        "static {s1:.5e} against the truth {st:.5e} (count {q:.3e})"
    );
    for name in FRICTION {
        let (v, (a, b)) = estimate(&fit, name);
        let t = truth.params[name];
        assert!(
            a <= t && t <= b,
            "{name}: {t:.5e} outside [{a:.5e}, {b:.5e}]"
        );
        if name != "friction_static_nm" {
            assert!(
                (v / t - 1.0).abs() < 1e-3,
                "{name}: {v:.5e} against {t:.5e}"
            );
        }
    }
    // The search and the final LM from it lower the cost on the fit's weights.
    assert!(
        fit.cost[2] < without.cost[2],
        "{:?} {:?}",
        fit.cost,
        without.cost
    );
}

#[test]
fn the_static_interval_spans_the_count_the_data_cannot_split_on_seed_10() {
    let (data, truth, nominal, without) = without_the_search(10, FrictionGrid::default());
    let q = count(&nominal);
    let st = truth.params["friction_static_nm"];
    let (v0, (a0, b0)) = estimate(&without, "friction_static_nm");
    assert!(
        !(a0 <= st && st <= b0),
        "the Jacobian interval [{a0:.5e}, {b0:.5e}] holds the truth {st:.5e}"
    );
    let fit = fit_campaign(&nominal, &data, &FitSettings::default()).unwrap();
    let (v, (a, b)) = estimate(&fit, "friction_static_nm");
    // The same count: the search found no better level, and the estimate stays.
    assert_eq!(v, v0);
    assert!(a <= st && st <= b, "{st:.5e} outside [{a:.5e}, {b:.5e}]");
    assert!(
        a <= a0 && b0 <= b,
        "[{a:.5e}, {b:.5e}] against [{a0:.5e}, {b0:.5e}]"
    );
    let width = (b - a) / q;
    assert!(
        (0.5..=2.0).contains(&width),
        "the interval is {width:.2} counts wide: [{a:.5e}, {b:.5e}], count {q:.3e}"
    );
    assert!(
        fit.notes
            .iter()
            .any(|n| n.starts_with("friction_static_nm: its 95 % interval")),
        "{:#?}",
        fit.notes
    );
}
