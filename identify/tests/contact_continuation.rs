//! Stage 2's contact continuation under separation: on diagnose sweep seed 44 (a 3 µm gap
//! with restitution 0.28, a 371 Hz sensor filter and the beam's third mode, all drawn by the
//! sweep's generator) the whole records' output-error cost in the gap and the restitution is
//! a field of needles; the staged start from the rig's values must still reach the truth's
//! basin. The fitter is given the effects, not their magnitudes, and reads the runs only.
//! Without the continuation this fit ended at a 10 µm gap with restitution 0.6 (the first
//! grid's point), the sensor damping at the rig's 0.02 against 0.045 and the filter +25 %;
//! with it the gap is within 0.6 µm (fits started at the truth end 0.3–0.4 µm off).

mod diagnose_common;
use diagnose_common as common;

use flexarm_identify::fit::{fit_campaign, FitSettings};

#[test]
fn the_contact_parameters_are_found_through_short_windows() {
    let (data, truth, stock) = common::with_true_effects(
        44,
        &["contact_separation", "sensor_filter", "unmodeled_mode"],
    );
    let fit = fit_campaign(&stock, &data, &FitSettings::default()).unwrap();
    let note = fit
        .notes
        .iter()
        .find(|n| n.starts_with("stage 2 contact continuation"))
        .expect("a note on the continuation");
    assert!(note.ends_with(": kept"), "{note}");
    let get = |n: &str| fit.params.get(n).unwrap();
    let mut failures = Vec::new();
    let g = get("contact_gap_m");
    if (g - truth.params["contact_gap_m"]).abs() > 1e-6 {
        failures.push(format!("gap {g}"));
    }
    for (n, tol) in [
        ("mode1_hz", 0.01),
        ("mode2_hz", 0.01),
        ("mode3_hz", 0.01),
        ("sensor_stiffness_n_per_m", 0.03),
        ("sensor_filter_hz", 0.15),
        ("contact_restitution", 0.15),
        ("sensor_zeta", 0.10),
    ] {
        let (v, t) = (get(n), truth.params[n]);
        if (v / t - 1.0).abs() > tol {
            failures.push(format!("{n} {v} against {t}"));
        }
    }
    assert!(failures.is_empty(), "{failures:?}\n{:#?}", fit.notes);
}
