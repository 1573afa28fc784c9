//! `--rig-spread`: the drawn rigs stay within the stated ranges, cover them log-uniformly,
//! are undamped on about half the seeds, and the campaign's truth is the drawn rig's
//! (modes solved from it through Eq. 2, not the paper's Table 2).

use flexarm_datasets::spread::{
    draw_rig, EI_FACTOR, HUB_INERTIA_FACTOR, SENSOR_STIFFNESS_FACTOR, UNDAMPED_PROBABILITY,
};
use flexarm_datasets::{generate, CampaignSpec, MemoryWriter};
use flexarm_simulate::experiments::ExperimentKind;
use flexarm_simulate::{solve_modes, Rig};

const SEEDS: u64 = 400;

/// Checks one factor's draws: inside the range, reaching near both ends, and log-uniform
/// (the mean of ln f within 4 standard errors of the range's log-midpoint; ln f uniform on a
/// width w has standard deviation w/√12).
fn check_factor(name: &str, draws: &[f64], (lo, hi): (f64, f64)) {
    assert!(
        draws.iter().all(|f| (lo..=hi).contains(f)),
        "{name}: a draw outside [{lo}, {hi}]"
    );
    let min = draws.iter().cloned().fold(f64::INFINITY, f64::min);
    let max = draws.iter().cloned().fold(0.0, f64::max);
    let w = (hi / lo).ln();
    // Out of 400 uniform draws the extremes lie within 2 % of the width of the ends
    // except with probability 2 · 0.98^400 ≈ 6e-4.
    assert!(
        min.ln() - lo.ln() < 0.02 * w && hi.ln() - max.ln() < 0.02 * w,
        "{name}: draws span [{min}, {max}] of [{lo}, {hi}]"
    );
    let mean_ln = draws.iter().map(|f| f.ln()).sum::<f64>() / draws.len() as f64;
    let mid = 0.5 * (lo.ln() + hi.ln());
    let se = w / 12f64.sqrt() / (draws.len() as f64).sqrt();
    assert!(
        (mean_ln - mid).abs() < 4.0 * se,
        "{name}: mean ln {mean_ln} vs log-midpoint {mid} (se {se})"
    );
}

#[test]
fn draws_stay_in_range_log_uniform_and_undamped_on_about_half() {
    let paper = Rig::paper();
    let (e0, k0, i0) = (
        paper.beam.as_ref().unwrap().youngs_modulus_pa,
        paper.sensor.as_ref().unwrap().stiffness_n_per_m,
        paper.hub_inertia_kg_m2,
    );
    let f0 = solve_modes(paper.beam.as_ref().unwrap(), i0, 2)
        .unwrap()
        .modal_hz();
    let (mut ei, mut ks, mut ih, mut undamped) = (vec![], vec![], vec![], 0usize);
    let mut freq_ratio = vec![];
    let hz = |r: &Rig| {
        solve_modes(r.beam.as_ref().unwrap(), r.hub_inertia_kg_m2, 2)
            .unwrap()
            .modal_hz()
    };
    for seed in 0..SEEDS {
        let (rig, d) = draw_rig(&paper, seed).unwrap();
        let b = rig.beam.as_ref().unwrap();
        // The factors are the ones applied, measured on the drawn rig itself.
        ei.push(b.youngs_modulus_pa / e0);
        ks.push(rig.sensor.as_ref().unwrap().stiffness_n_per_m / k0);
        ih.push(rig.hub_inertia_kg_m2 / i0);
        assert!((d.ei_factor / ei.last().unwrap() - 1.0).abs() < 1e-12);
        assert!(rig.modal_table.is_none(), "seed {seed}: Table 2 kept");
        undamped += usize::from(d.undamped);
        if seed % 10 == 0 {
            let f = hz(&rig);
            freq_ratio.push(f[0] / f0[0]);
            freq_ratio.push(f[1] / f0[1]);
            // EI alone scales Eq. 2's frequencies by its square root exactly (I_h ω² / EI
            // and μ ω² / EI are then unchanged): the issue's ×0.7–1.4.
            let mut ei_only = rig.clone();
            ei_only.hub_inertia_kg_m2 = i0;
            let g = hz(&ei_only);
            for i in 0..2 {
                assert!((g[i] / f0[i] / d.ei_factor.sqrt() - 1.0).abs() < 1e-6);
            }
        }
    }
    check_factor("EI", &ei, EI_FACTOR);
    check_factor("k_s", &ks, SENSOR_STIFFNESS_FACTOR);
    check_factor("I_h", &ih, HUB_INERTIA_FACTOR);
    // Binomial(400, ½): standard deviation 10; 4 of them.
    let expect = UNDAMPED_PROBABILITY * SEEDS as f64;
    assert!(
        (undamped as f64 - expect).abs() <= 40.0,
        "undamped on {undamped} of {SEEDS} seeds"
    );
    // With the hub drawn too, the frequencies stay between the corners of the ranges
    // (stiffest beam on the lightest hub, softest on the heaviest).
    let corner = |e: f64, h: f64| {
        let mut r = paper.clone();
        r.beam.as_mut().unwrap().youngs_modulus_pa *= e;
        r.hub_inertia_kg_m2 *= h;
        let f = hz(&r);
        [f[0] / f0[0], f[1] / f0[1]]
    };
    let low = corner(EI_FACTOR.0, HUB_INERTIA_FACTOR.1);
    let high = corner(EI_FACTOR.1, HUB_INERTIA_FACTOR.0);
    let (lo, hi) = (low[0].min(low[1]), high[0].max(high[1]));
    assert!(lo > 0.6 && hi < 1.6, "corners {low:?} {high:?}");
    assert!(
        freq_ratio.iter().all(|r| (lo..=hi).contains(r)),
        "frequency ratios outside the corners [{lo}, {hi}]"
    );
}

#[test]
fn the_truth_is_the_drawn_rig_and_undamped_seeds_drop_modal_damping() {
    let mut seen = [false, false];
    for seed in 1..40 {
        let mut spec = CampaignSpec::new(
            Rig::paper(),
            Some("modal_damping,joint_friction".into()),
            seed,
        );
        spec.runs = vec![(ExperimentKind::Step, 1)];
        spec.rig_spread = true;
        let (rig, d) = draw_rig(&Rig::paper(), seed).unwrap();
        if seen[usize::from(d.undamped)] {
            continue;
        }
        seen[usize::from(d.undamped)] = true;
        let c = generate(&spec, &mut MemoryWriter::default()).unwrap();
        let t = &c.truth;
        assert_eq!(t.rig_drawn.as_ref(), Some(&d));
        let f = solve_modes(rig.beam.as_ref().unwrap(), rig.hub_inertia_kg_m2, 2)
            .unwrap()
            .modal_hz();
        assert_eq!(t.params["mode1_hz"], f[0]);
        assert_eq!(t.params["mode2_hz"], f[1]);
        assert_eq!(
            t.params["sensor_stiffness_n_per_m"],
            rig.sensor.as_ref().unwrap().stiffness_n_per_m
        );
        assert_eq!(
            t.effects_on.contains(&"modal_damping".to_string()),
            !d.undamped,
            "seed {seed}: {:?}",
            t.effects_on
        );
        assert_eq!(t.params.contains_key("mode1_zeta"), !d.undamped);
        assert!(t.effects_on.contains(&"joint_friction".to_string()));
        // The campaign stream is the spread's own: the same experiments as without it.
        spec.rig_spread = false;
        let plain = generate(&spec, &mut MemoryWriter::default()).unwrap();
        assert_eq!(
            plain.truth.runs[0].experiment, t.runs[0].experiment,
            "seed {seed}"
        );
        assert_eq!(
            plain.truth.params["friction_static_nm"],
            t.params["friction_static_nm"]
        );
        assert!(plain.truth.rig_drawn.is_none());
        if seen == [true, true] {
            return;
        }
    }
    panic!("39 seeds without both a damped and an undamped draw");
}
