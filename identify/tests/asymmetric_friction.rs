//! Stiction per direction (issue 5: "static friction above Coulomb is recovered as such, in
//! each direction when they differ"): breakaway and Coulomb levels drawn per seed and per
//! direction, the fitter started from one symmetric guess with the per-direction
//! parameters on, the run files read back as `identify` reads them. A fast slice (seeds 3
//! and 6, picked before the sweep was run) of `examples/stiction_sweep.rs` (figures in
//! `identify/README.md`): on its 20 seeds the negative-direction breakaway is within 10 % on
//! 19 (seed 12: −11.1 %), the three other levels on 20; the breakaway intervals hold the
//! truth on 20/20 (positive) and 16/20 (negative), so the slice asks it of 3 of its 4 (seed
//! 3's negative level, −7.7 % since the joint stage-1 friction grid, misses; −3.2 % and
//! inside before).

mod oe_common;
use oe_common as common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_simulate::Rig;

#[test]
fn breakaway_and_coulomb_are_recovered_in_each_direction() {
    let rig = Rig::paper();
    let nominal = common::nominal(&rig, common::ASYMMETRIC_FRICTION_GUESS);
    let mut failures = Vec::new();
    let mut report = Vec::new();
    let (mut intervals, mut missed) = (0, Vec::new());
    for seed in [3u64, 6] {
        let spec = common::asymmetric_friction_spec(seed);
        let (data, truth) = common::campaign(&rig, &spec, seed);
        let fit = fit_campaign(&nominal, &data, &FitSettings::default()).unwrap();
        let get = |n: &str| fit.estimates.iter().find(|e| e.name == n).unwrap().value;
        for n in [
            "friction_static_nm",
            "friction_coulomb_nm",
            "friction_static_neg_nm",
            "friction_coulomb_neg_nm",
        ] {
            let (v, t) = (get(n), truth.params[n]);
            report.push(format!(
                "seed {seed} {n}: {v:.4} vs {t:.4} ({:+.1} %)",
                100.0 * (v / t - 1.0)
            ));
            if (v / t - 1.0).abs() > 0.1 {
                failures.push(format!("seed {seed} {n}: {v} vs {t}"));
            }
        }
        // Each direction's breakaway interval (the Jacobian's, hulled with the levels the
        // open-loop runs do not tell apart, that direction's alone) holds the truth: counted
        // over the slice (the sweep's 20 seeds: 20/20 positive, 16/20 negative).
        for n in ["friction_static_nm", "friction_static_neg_nm"] {
            let e = fit.estimates.iter().find(|e| e.name == n).unwrap();
            let t = truth.params[n];
            intervals += 1;
            if !e.interval_95.is_some_and(|(a, b)| a <= t && t <= b) {
                missed.push(format!("seed {seed} {n}: {:?} misses {t}", e.interval_95));
            }
        }
        // Stiction as its own regime: breakaway above Coulomb in each direction.
        if get("friction_static_nm") <= get("friction_coulomb_nm")
            || get("friction_static_neg_nm") <= get("friction_coulomb_neg_nm")
        {
            failures.push(format!("seed {seed}: static not above Coulomb"));
        }
    }
    eprintln!("{report:#?}");
    eprintln!("{missed:#?}");
    if 4 * missed.len() > intervals {
        failures.push(format!(
            "{} of {intervals} breakaway intervals miss the truth",
            missed.len()
        ));
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
