//! The staged start's wide mode grid (×0.5–1.6 of the start) cannot reach a mode that
//! starts at half its value; when its best point is the grid's edge it runs again from
//! there. The starts are those of `sweep --seeds 1 --first 2 --starts 25` (every free
//! parameter ×0.5–1.5, the same random stream): before the repeat, start 2 (mode 2 at ×0.49)
//! ended with mode 1 at +117 % and start 6 (×0.49, with mode 1 and the stiffness at ×0.6)
//! with mode 1 at +91 %. The fitter sees only the run files; the truth only scores.

mod oe_common;

use flexarm_identify::fit::{default_free, fit_campaign, perturbed_start, FitSettings};
use flexarm_simulate::rng::Rng;
use flexarm_simulate::Rig;

#[test]
fn modes_started_at_half_their_value_are_reached() {
    let seed = 2u64;
    let (data, truth) =
        oe_common::campaign(&oe_common::rig_of_seed(seed), oe_common::EFFECTS, seed);
    let nominal = oe_common::nominal(&Rig::paper(), oe_common::EFFECTS);
    let free = default_free(&nominal.params());
    let mut rng = Rng::new(0x5747 ^ seed);
    let starts: Vec<_> = (0..7)
        .map(|_| perturbed_start(&nominal, &free, &mut || rng.range(0.5, 1.5)).unwrap())
        .collect();
    for i in [2usize, 6] {
        let start = &starts[i];
        let f = start.params().get("mode2_hz").unwrap() / truth.params["mode2_hz"];
        assert!(f < 0.6, "start {i}: mode 2 at ×{f:.3} of the truth");
        let fit = fit_campaign(start, &data, &FitSettings::default()).unwrap();
        assert!(
            fit.notes.iter().any(|n| n.contains("at the edge of the")),
            "start {i}: no edge repeat: {:#?}",
            fit.notes
        );
        for name in ["mode1_hz", "mode2_hz"] {
            let (e, t) = (fit.params.get(name).unwrap(), truth.params[name]);
            assert!(
                (e / t - 1.0).abs() < 0.01,
                "start {i} (mode 2 ×{f:.3}): {name} {e} against {t}"
            );
        }
    }
}
