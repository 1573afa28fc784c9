//! The breakaway level is found again when LM starts on the wrong side of a jump of the
//! cost. The output-error cost is discontinuous in `friction_static_nm` (a breakaway flips
//! when a torque peak grazes the level; `examples/roughness.rs`), so LM alone stays near
//! where it starts; `fit_campaign` scans the level after LM (`fit::static_friction_scan`).
//!
//! Per seed the generator draws the truth, and the test starts the fit at the truth with
//! only the static level off by a factor drawn in 0.72–0.8 (even seeds) or 1.22–1.35 (odd) (no data-driven
//! start, no grids: LM and the scan alone). The direct replay (the plant driven by the
//! logged command) keeps the test to the static level: every other parameter starts right.

mod oe_common;
use oe_common as common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_identify::problem::Method;
use flexarm_identify::rng::SplitMix64;
use flexarm_simulate::Rig;

#[test]
fn a_wrong_breakaway_start_is_corrected() {
    let rig = Rig::paper();
    let mut failures = Vec::new();
    for seed in [2u64, 3] {
        let (data, truth) = common::campaign(&common::rig_of_seed(seed), common::EFFECTS, seed);
        let mut start = common::nominal(&rig, common::EFFECTS);
        let mut p = common::truth_params(&start, &truth);
        let mut rng = SplitMix64::new(77_000 + seed);
        // Below on even seeds, above on odd ones.
        let f = if seed % 2 == 0 {
            rng.range(0.72, 0.8)
        } else {
            rng.range(1.22, 1.35)
        };
        let st = truth.params["friction_static_nm"];
        p.set("friction_static_nm", st * f).unwrap();
        start = start.with_params(&p).unwrap();
        let settings = FitSettings {
            method: Method::Direct,
            initial_estimates: false,
            nelder_mead_iters: 0,
            ..FitSettings::default()
        };
        let fit = fit_campaign(&start, &data, &settings).unwrap();
        let v = fit.params.get("friction_static_nm").unwrap();
        if (v / st - 1.0).abs() > 0.03 {
            failures.push(format!(
                "seed {seed}: started ×{f:.3}, ended {v:.5} against {st:.5} ({:+.1} %)",
                100.0 * (v / st - 1.0)
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
