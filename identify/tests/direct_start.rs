//! `FitSettings::direct_start` on a campaign whose replayed loops the closed-loop staged
//! start cannot follow from the rig's values: diagnose sweep seed 38 (a 1.9 ms delay, the
//! beam's third mode and a 0.34 N·m torque limit, all drawn by the sweep's generator). The
//! fitter is given the effects, not their magnitudes, and reads the runs only.

mod diagnose_common;
use diagnose_common as common;

use flexarm_identify::fit::{fit_campaign, FitSettings};

#[test]
fn the_direct_replay_start_reaches_the_basin_the_closed_loop_start_misses() {
    let (data, truth, stock) = common::with_true_effects(
        38,
        &["actuation_delay", "torque_saturation", "unmodeled_mode"],
    );
    let fit = fit_campaign(
        &stock,
        &data,
        &FitSettings {
            direct_start: true,
            ..FitSettings::default()
        },
    )
    .unwrap();
    let note = fit
        .notes
        .iter()
        .find(|n| n.starts_with("direct start:"))
        .expect("a note on the two fits");
    assert!(note.contains("kept the direct-replay start"), "{note}");
    let get = |n: &str| fit.params.get(n).unwrap();
    let ts = data.runs[0].sample_period_s;
    let mut failures = Vec::new();
    let d = get("actuation_delay_s");
    if (d - truth.params["actuation_delay_s"]).abs() > 0.5 * ts {
        failures.push(format!("delay {d}"));
    }
    for (n, tol) in [
        ("mode1_hz", 0.01),
        ("mode2_hz", 0.01),
        ("mode3_hz", 0.01),
        ("sensor_stiffness_n_per_m", 0.03),
        ("torque_limit_nm", 0.02),
    ] {
        let (v, t) = (get(n), truth.params[n]);
        if (v / t - 1.0).abs() > tol {
            failures.push(format!("{n} {v} against {t}"));
        }
    }
    assert!(failures.is_empty(), "{failures:?}\n{:#?}", fit.notes);
}
