//! Issue 5: "report only what the data can identify (say when a parameter is not)". A
//! parameter can be identifiable in the rank sense and still be bounded only loosely: a
//! 50 kHz sensor filter at 1 kHz sampling lags the force by 0.005 samples, which the delay
//! carries, and the fit's 95 % interval for the cut-off spans more than a decade
//! (13.6–553 kHz here; a 20 kHz filter still gets 15–82 kHz, under a decade). The fit's
//! notes must say so for that parameter, and for no parameter of a seed whose estimates are
//! all tight (seed 2). (Sweep seed 14's 1.76 kHz filter was this test's case until the
//! stage-1 friction grid went joint: it was a wrong basin, not the data; the fit now finds
//! it within 2.2 %.)

mod oe_common;

use flexarm_identify::fit::{fit_campaign, is_loose_estimate_note, FitSettings};
use flexarm_simulate::Rig;

fn loose_notes(seed: u64, effects: &str) -> Vec<String> {
    let (data, _) = oe_common::campaign(&oe_common::rig_of_seed(seed), effects, seed);
    let nominal = oe_common::nominal(&Rig::paper(), oe_common::EFFECTS);
    let fit = fit_campaign(&nominal, &data, &FitSettings::default()).unwrap();
    // Every note is about a parameter that does have a (wide) interval or sits on a bound.
    fit.notes
        .into_iter()
        .filter(|n| is_loose_estimate_note(n))
        .collect()
}

#[test]
fn a_filter_far_above_nyquist_is_reported_as_loosely_bounded() {
    let far = oe_common::EFFECTS.replace("sensor_filter", "sensor_filter:hz=50000");
    let loose = loose_notes(14, &far);
    assert_eq!(loose.len(), 1, "{loose:#?}");
    assert!(loose[0].starts_with("sensor_filter_hz"), "{}", loose[0]);
    assert!(loose_notes(2, oe_common::EFFECTS).is_empty());
}
