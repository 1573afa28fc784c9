//! `FitSettings::static_hold`: the cost is a staircase in the static
//! friction level, and LM can stop on a step's edge with the other parameters short of their
//! optimum. On seeds 9 and 20 of the identify sweep (truth drawn by the generator, rig
//! perturbed per seed; the fitter never sees the truth) the fit without it leaves the sensor
//! filter 15.8 and 21.0 % off; LM with the static level held goes on to a lower cost and
//! brings it within issue 5's 15 %, with the modal frequencies still within 1 %.

mod oe_common;
use oe_common as common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_simulate::Rig;

fn check(seed: u64) {
    let (data, truth) = common::campaign(&common::rig_of_seed(seed), common::EFFECTS, seed);
    let nominal = common::nominal(&Rig::paper(), common::EFFECTS);
    let without = fit_campaign(
        &nominal,
        &data,
        &FitSettings {
            static_hold: false,
            ..FitSettings::default()
        },
    )
    .unwrap();
    let held = fit_campaign(&nominal, &data, &FitSettings::default()).unwrap();
    assert!(
        held.notes
            .iter()
            .any(|n| n.contains("LM with the static level held went on to a lower cost")),
        "seed {seed}: {:#?}",
        held.notes
    );
    // The hold runs last, on the weights the fit without it ends with: the costs compare.
    assert!(
        held.cost[2] < without.cost[2],
        "seed {seed}: cost {:.1} held, {:.1} without",
        held.cost[2],
        without.cost[2]
    );
    let (e0, e1) = (
        common::rel_error(&without, &truth, "sensor_filter_hz"),
        common::rel_error(&held, &truth, "sensor_filter_hz"),
    );
    assert!(
        e1.abs() < 0.15 && e1.abs() < e0.abs(),
        "seed {seed}: sensor filter {:+.1} % held, {:+.1} % without",
        100.0 * e1,
        100.0 * e0
    );
    for name in ["mode1_hz", "mode2_hz"] {
        let e = common::rel_error(&held, &truth, name);
        assert!(e.abs() < 0.01, "seed {seed}: {name} {:+.3} %", 100.0 * e);
    }
    // The static level stays where the searches left it.
    assert_eq!(
        held.params.get("friction_static_nm"),
        without.params.get("friction_static_nm"),
        "seed {seed}"
    );
}

#[test]
fn holding_the_static_level_frees_seed_9s_filter() {
    check(9);
}

#[test]
fn holding_the_static_level_frees_seed_20s_filter() {
    check(20);
}
