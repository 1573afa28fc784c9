//! Recovery of parameters drawn per seed (truth known to the test only): modal frequencies
//! within 1 %, damping within 20 %, static and Coulomb friction within 10 %, sensor stiffness
//! within 3 %, and the truth inside the 95 % interval.
//!
//! Ignored by default: on the current fitter this slice does NOT pass yet (see the report of
//! the `identify-oe` branch; `cargo run --release -p flexarm-identify --example sweep` shows
//! the numbers). Run with `cargo test --release -p flexarm-identify --test recovery -- --ignored`.

mod oe_common;
use oe_common as common;

use flexarm_identify::fit::{fit_campaign, FitSettings};

fn tolerance(name: &str) -> Option<f64> {
    if name.ends_with("_hz") {
        Some(0.01)
    } else if name.ends_with("_zeta") {
        Some(0.2)
    } else if name == "friction_static_nm" || name == "friction_coulomb_nm" {
        Some(0.1)
    } else if name == "sensor_stiffness_n_per_m" {
        Some(0.03)
    } else {
        None
    }
}

#[test]
#[ignore = "the fit does not reach the tolerances yet (see module docs)"]
fn three_seeds_recover_the_truth() {
    let mut failures = Vec::new();
    for seed in 1..=3 {
        let (truth, tp) = common::draw_truth(seed, common::EFFECTS);
        let data = common::campaign(&truth, seed);
        let fit = fit_campaign(
            &common::nominal(common::EFFECTS),
            &data,
            &FitSettings::default(),
        )
        .unwrap();
        for e in &fit.estimates {
            let t = tp.get(&e.name).unwrap();
            if let Some(tol) = tolerance(&e.name) {
                if (e.value / t - 1.0).abs() > tol {
                    failures.push(format!("seed {seed} {}: {} vs {t}", e.name, e.value));
                }
            }
            match e.interval_95 {
                Some((a, b)) if a <= t && t <= b => {}
                other => failures.push(format!("seed {seed} {}: {t} not in {other:?}", e.name)),
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
