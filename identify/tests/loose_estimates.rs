//! Issue 5: "report only what the data can identify (say when a parameter is not)". A
//! parameter can be identifiable in the rank sense and still be bounded only loosely: sweep
//! seed 14 hides a 1.76 kHz sensor filter at 1 kHz sampling (a lag of 0.13 samples, which
//! the delay can carry), and the fit runs the cut-off up towards its 100 kHz bound with a
//! 95 % interval many decades wide. The fit's notes must say so for that parameter, and for
//! no parameter of a seed whose estimates are all tight (seed 2).

mod oe_common;

use flexarm_identify::fit::{fit_campaign, is_loose_estimate_note, FitSettings};
use flexarm_simulate::Rig;

fn loose_notes(seed: u64) -> Vec<String> {
    let (data, _) = oe_common::campaign(&oe_common::rig_of_seed(seed), oe_common::EFFECTS, seed);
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
    let loose = loose_notes(14);
    assert_eq!(loose.len(), 1, "{loose:#?}");
    assert!(loose[0].starts_with("sensor_filter_hz"), "{}", loose[0]);
    assert!(loose_notes(2).is_empty());
}
