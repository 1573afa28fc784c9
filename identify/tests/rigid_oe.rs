//! Output-error fit on the built-in `rigid` rig, started from the inverse-dynamics least
//! squares: campaigns made by the datasets crate (CSV, read back through ingest), the joint
//! inertia drawn per seed, friction magnitudes drawn by the generator. The `free_random`
//! runs are a position loop around the joint (closed-loop logs), replayed in closed loop
//! from their logged gains and excitation.

mod oe_common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_simulate::Rig;

/// Seeds 1–8: the inertia within 2 %, Coulomb and static friction within 10 % on at least
/// 7 of them (the output-error cost of the stick-slip position loop and the open-loop ramp
/// is rough, and seed 1 ends in a neighbouring basin: Coulomb +15 %, the offset at
/// 0.014 N·m); on every seed static ≥ Coulomb and the optimum no worse than its start.
/// Before the regression rows of all runs were stacked, 1 of these 8 passed.
#[test]
fn rigid_rig_output_error_from_inverse_dynamics_recovers_inertia_and_friction() {
    let nominal = oe_common::nominal(&Rig::rigid(), oe_common::RIGID_EFFECTS);
    let mut within = Vec::new();
    let mut report = String::new();
    for seed in 1..=8u64 {
        let (data, truth) = oe_common::rigid_campaign(seed);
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
        let line = format!(
            "seed {seed}: {:?} J {:+.2} %, Coulomb {:+.2} %, static {:+.2} %; fit {:?}; truth {:?}",
            fit.status,
            100.0 * rel("joint_inertia_kg_m2"),
            100.0 * rel("friction_coulomb_nm"),
            100.0 * rel("friction_static_nm"),
            fit.params_map(),
            truth.params,
        );
        report.push_str(&line);
        report.push('\n');
        assert!(
            get("friction_static_nm") >= get("friction_coulomb_nm"),
            "{line}"
        );
        // The OE optimum is at least as good as its inverse-dynamics start.
        assert!(
            fit.cost[2] <= fit.cost[0] * (1.0 + 1e-9),
            "{:?} {line}",
            fit.cost
        );
        if rel("joint_inertia_kg_m2").abs() < 0.02
            && rel("friction_coulomb_nm").abs() < 0.1
            && rel("friction_static_nm").abs() < 0.1
        {
            within.push(seed);
        }
    }
    assert!(
        within.len() >= 7,
        "within tolerance on {within:?} only\n{report}"
    );
}

/// `--starts 4` on the rigid rig: the further starts scale the inverse-dynamics start (which
/// sets every free parameter, so a start perturbed before it would repeat the first), and
/// the lowest common cost wins. Seed 1's single start ends at Coulomb +15 %; with four
/// starts it is within tolerance, from one of the perturbed starts. (This checks the
/// mechanism. Over 20 seeds four starts are no better than one, 18/20 either way on other
/// seeds: the lowest cost is not always the optimum nearest the truth; identify/README.md.)
#[test]
fn rigid_rig_further_starts_scale_the_inverse_dynamics_start() {
    let nominal = oe_common::nominal(&Rig::rigid(), oe_common::RIGID_EFFECTS);
    let seed = 1u64;
    let (data, truth) = oe_common::rigid_campaign(seed);
    let settings = FitSettings {
        starts: 4,
        ..FitSettings::default()
    };
    let fit = fit_campaign(&nominal, &data, &settings).unwrap();
    let perturbed = fit
        .notes
        .iter()
        .filter(|n| n.contains("start perturbed after the data-driven estimates"))
        .count();
    let multi = fit
        .notes
        .iter()
        .find(|n| n.starts_with("multi-start:"))
        .cloned()
        .unwrap_or_default();
    let rel = |n: &str| fit.params.get(n).unwrap() / truth.params[n] - 1.0;
    let msg = format!(
        "{multi}\nfit {:?}\ntruth {:?}",
        fit.params_map(),
        truth.params
    );
    assert!(rel("joint_inertia_kg_m2").abs() < 0.02, "{msg}");
    assert!(rel("friction_coulomb_nm").abs() < 0.1, "{msg}");
    assert!(rel("friction_static_nm").abs() < 0.1, "{msg}");
    // The further starts ran, and the notes are the kept fit's own: a perturbed start's
    // carry its perturbation. (Until the torque offset's start took the model's sign, the
    // single start missed on this seed and a perturbed one won; now either may.)
    assert!(!multi.is_empty(), "{:#?}", fit.notes);
    let kept_first = multi.contains("kept: start 0;");
    assert_eq!(perturbed, usize::from(!kept_first), "{:#?}", fit.notes);
}
