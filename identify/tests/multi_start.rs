//! `FitSettings::starts`: the whole procedure from several starts, the optimum of lowest
//! cost on common weights kept. On the sweep's seed 1 (truth drawn by the generator, rig
//! perturbed per seed) the single start lands in a wrong basin: viscous friction ×5.7,
//! ζ₁ +66.8 %, the filter −77 % (README, identification table). Four starts find the basin
//! of the truth.

mod oe_common;
use oe_common as common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_simulate::Rig;

#[test]
fn four_starts_leave_the_wrong_basin_of_seed_1() {
    let seed = 1;
    let (data, truth) = common::campaign(&common::rig_of_seed(seed), common::EFFECTS, seed);
    let nominal = common::nominal(&Rig::paper(), common::EFFECTS);
    let settings = FitSettings {
        starts: 4,
        ..FitSettings::default()
    };
    let fit = fit_campaign(&nominal, &data, &settings).unwrap();
    assert!(
        fit.notes.iter().any(|n| n.starts_with("multi-start:")),
        "{:#?}",
        fit.notes
    );
    let mut failures = Vec::new();
    for (name, tol) in [
        ("mode1_zeta", 0.2),
        ("mode2_zeta", 0.2),
        ("sensor_filter_hz", 0.15),
        ("friction_static_nm", 0.1),
        ("friction_coulomb_nm", 0.1),
        ("friction_viscous_nms", 0.2),
        ("mode1_hz", 0.01),
        ("mode2_hz", 0.01),
    ] {
        let (v, t) = (fit.params.get(name).unwrap(), truth.params[name]);
        if (v / t - 1.0).abs() > tol {
            failures.push(format!(
                "{name}: {v:.5e} vs {t:.5e} ({:+.1} %)",
                100.0 * (v / t - 1.0)
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}\n{:#?}", fit.notes);
}
