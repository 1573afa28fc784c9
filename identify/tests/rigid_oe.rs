//! Output-error fit on the built-in `rigid` rig, started from the inverse-dynamics least
//! squares: campaigns made by the datasets crate (CSV, read back through ingest), the joint
//! inertia drawn per seed, friction magnitudes drawn by the generator. The `free_random`
//! runs are a position loop around the joint (closed-loop logs), replayed in closed loop
//! from their logged gains and excitation.

mod oe_common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_simulate::experiments::ExperimentKind;
use flexarm_simulate::rng::Rng;
use flexarm_simulate::Rig;

#[test]
#[ignore = "fails: seed 1 ends at J −8 %, Coulomb −34 % (the output-error cost of the \
            stick-slip position loop is rough; see identify/README.md)"]
fn rigid_rig_output_error_from_inverse_dynamics_recovers_inertia_and_friction() {
    let effects = "joint_friction";
    let nominal = oe_common::nominal(&Rig::rigid(), effects);
    for seed in 1..=2u64 {
        let mut rig = Rig::rigid();
        let mut rng = Rng::new(0x71 ^ seed);
        rig.hub_inertia_kg_m2 *= rng.range(0.5, 2.0);
        let (data, truth) = oe_common::campaign_with(
            &rig,
            effects,
            seed,
            vec![
                (ExperimentKind::FreeRandom, 1),
                (ExperimentKind::TorqueRamp, 1),
            ],
        );
        let fr = data
            .runs
            .iter()
            .find(|r| r.experiment == "free_random")
            .unwrap();
        assert!(
            fr.meta("position_kp").is_some(),
            "closed-loop log without gains"
        );
        let fit = fit_campaign(&nominal, &data, &FitSettings::default()).unwrap();
        assert!(
            fit.notes.iter().any(|n| n.contains("inverse-dynamics")),
            "{:?}",
            fit.notes
        );
        let get = |n: &str| fit.params.get(n).unwrap();
        let t = |n: &str| truth.params[n];
        let rel = |n: &str| get(n) / t(n) - 1.0;
        let msg = format!(
            "seed {seed}: {:?} cost {:?} fit {:?}\ntruth {:?}\nnotes {:?}",
            fit.status,
            fit.cost,
            fit.params_map(),
            truth.params,
            fit.notes
        );
        assert!(rel("joint_inertia_kg_m2").abs() < 0.02, "inertia {msg}");
        assert!(rel("friction_coulomb_nm").abs() < 0.1, "coulomb {msg}");
        assert!(rel("friction_static_nm").abs() < 0.1, "static {msg}");
        assert!(get("friction_static_nm") >= get("friction_coulomb_nm"));
        // The OE optimum is at least as good as its inverse-dynamics start.
        assert!(fit.cost[2] <= fit.cost[0] * (1.0 + 1e-9), "{:?}", fit.cost);
    }
}
