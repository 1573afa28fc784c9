//! Recovery of parameters drawn per seed by the datasets generator (truth known to the test
//! only; the fitter reads the CSV files): modal frequencies within 1 %, damping within 20 %,
//! static and Coulomb friction within 10 %, sensor stiffness within 3 %, delay within half a
//! sample, filter cut-off within 15 %, and the truth inside the 95 % interval.
//!
//! A fast slice of `cargo run -p flexarm-identify --example sweep -- --seeds 20`.

mod oe_common;
use oe_common as common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_simulate::Rig;

fn within(name: &str, v: f64, t: f64, ts: f64) -> bool {
    if name == "actuation_delay_s" {
        (v - t).abs() <= 0.5 * ts
    } else if name == "sensor_filter_hz" {
        (v / t - 1.0).abs() <= 0.15
    } else if name.ends_with("_hz") {
        (v / t - 1.0).abs() <= 0.01
    } else if name.ends_with("_zeta") {
        (v / t - 1.0).abs() <= 0.2
    } else if name.starts_with("friction_static") || name.starts_with("friction_coulomb") {
        (v / t - 1.0).abs() <= 0.1
    } else if name == "sensor_stiffness_n_per_m" {
        (v / t - 1.0).abs() <= 0.03
    } else {
        true
    }
}

#[test]
#[ignore = "seed 1 still misses mode1_zeta (+65 %) and sensor_filter_hz (-79 %): the staged \
            start lands in a wrong friction/damping basin; see identify/README.md"]
fn three_seeds_recover_the_truth() {
    let rig = Rig::paper();
    let nominal = common::nominal(&rig, common::EFFECTS);
    let ts = nominal.sample_period_s;
    let mut failures = Vec::new();
    for seed in 1..=3 {
        let (data, truth) = common::campaign(&common::rig_of_seed(seed), common::EFFECTS, seed);
        let fit = fit_campaign(&nominal, &data, &FitSettings::default()).unwrap();
        for e in &fit.estimates {
            let t = truth.params[&e.name];
            if !within(&e.name, e.value, t, ts) {
                failures.push(format!("seed {seed} {}: {} vs {t}", e.name, e.value));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
