//! A torque limit below the commands, found by `identify` from the rig's limit (7.5 N·m,
//! above every command: there the cost is flat in the limit and LM alone never moves it).
//! The test draws the limit per seed; the fitter reads the run files only. The rig is the
//! paper's own (on the rigs of `oe_common::rig_of_seed`, modes and stiffness scaled by up
//! to 8 % and 25 %, the limit is still found within 2 % on seeds 4 and 9 but mode 2 and the
//! stiffness are not: `identify/README.md`, Saturation and contact gap).

mod oe_common;
use oe_common as common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_identify::rng::SplitMix64;
use flexarm_simulate::Rig;

#[test]
fn a_hidden_torque_limit_is_recovered_from_the_rigs_limit() {
    let rig = Rig::paper();
    let nominal = common::nominal(&rig, "torque_saturation");
    assert!(nominal.params().get("torque_limit_nm").unwrap() > 5.0);
    let mut failures = Vec::new();
    for seed in [4u64, 9] {
        let limit = SplitMix64::new(90_000 + seed).range(0.3, 0.45);
        let spec = format!("torque_saturation:limit={limit}");
        let (data, truth) = common::campaign(&rig, &spec, seed);
        assert_eq!(truth.params["torque_limit_nm"], limit);
        let fit = fit_campaign(&nominal, &data, &FitSettings::default()).unwrap();
        let get = |n: &str| fit.estimates.iter().find(|e| e.name == n).unwrap();
        let l = get("torque_limit_nm");
        if (l.value / limit - 1.0).abs() > 0.02 {
            failures.push(format!("seed {seed}: limit {} vs {limit}", l.value));
        }
        for n in ["mode1_hz", "mode2_hz"] {
            let (v, t) = (get(n).value, truth.params[n]);
            if (v / t - 1.0).abs() > 0.01 {
                failures.push(format!("seed {seed}: {n} {v} vs {t}"));
            }
        }
        let (k, kt) = (
            get("sensor_stiffness_n_per_m").value,
            truth.params["sensor_stiffness_n_per_m"],
        );
        if (k / kt - 1.0).abs() > 0.03 {
            failures.push(format!("seed {seed}: stiffness {k} vs {kt}"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
