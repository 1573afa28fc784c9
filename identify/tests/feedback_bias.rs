//! Direct versus closed-loop output error on force-control data whose noise enters the
//! feedback (issue 5), truth drawn per seed; the full study is `examples/feedback_bias.rs`.
//!
//! What the study finds, and these tests hold:
//! - white *measurement* noise (even coloured measurement noise at the generated campaigns'
//!   levels): neither estimator is measurably biased. The plant is strictly proper, so the
//!   logged command at `k` depends on noise up to `k` only, and with white noise the residual
//!   at `k + 1` is uncorrelated with it (Ljung 1999 §13.4: the direct method is consistent
//!   when the noise model is right); and the noise-driven part of `tau_cmd` (`K_f e_k`,
//!   ~1e-3 N·m) is tiny against the deterministic excitation.
//! - an unlogged, coloured *torque disturbance* (process noise): the textbook case. In the
//!   loop the command reacts to the disturbance's effect on the force, so `tau_cmd` is
//!   correlated with the output error that output error with `H = 1` leaves, and the direct
//!   fit is biased — the first mode's damping comes out several times too large. Replaying
//!   the controller from the reference keeps the disturbance out of the simulated input, and
//!   the closed-loop fit stays unbiased.

mod feedback_common;
use feedback_common as common;

use flexarm_identify::problem::{Method, OeProblem};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[test]
fn the_generator_is_the_fitters_model_without_noise() {
    // The campaign is simulated outside the fitter (Eq. 8 ZOH, Eq. 9 in a loop written here):
    // noise-free, both methods must reproduce it at the true parameters.
    let (truth, tp) = common::draw_truth(3);
    let quiet = common::Noise {
        force_sd_n: 0.0,
        theta_dot_sd_rad_s: 0.0,
        theta_sd_rad: 0.0,
        ar_pole: 0.0,
        torque_disturbance_sd_nm: 0.0,
        disturbance_pole: 0.0,
    };
    let data = common::campaign(&truth, &quiet, 3, 2, 1.0);
    let free: Vec<String> = common::FREE.iter().map(|s| s.to_string()).collect();
    for method in [Method::Direct, Method::ClosedLoop] {
        let p = OeProblem::new(&common::nominal(), &tp, &free, &data.runs, method).unwrap();
        let sims = p.simulate_blocks(&tp);
        for (b, s) in p.blocks().iter().zip(&sims) {
            let y = p.measured(b);
            let s = s.as_ref().expect("simulated");
            let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let err = y
                .iter()
                .zip(s)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(
                err < 1e-6 * scale,
                "{method:?} run {} {}: max |Δ| {err:e} of {scale:e}",
                b.run,
                b.signal.as_str()
            );
        }
    }
}

/// Relative errors per seed of each method: `[direct, closed_loop][seed][parameter]`.
fn study(noise: &common::Noise, seeds: std::ops::RangeInclusive<u64>) -> [Vec<Vec<f64>>; 2] {
    let mut out = [Vec::new(), Vec::new()];
    for seed in seeds {
        let (truth, tp) = common::draw_truth(seed);
        let data = common::campaign(&truth, noise, seed, 3, 2.0);
        let start = common::start_model(&tp, seed, 0.02);
        for (m, method) in [Method::Direct, Method::ClosedLoop].into_iter().enumerate() {
            let fit = common::fit(&start, &data, method, 30);
            out[m].push(common::relative_errors(&fit, &tp));
        }
    }
    out
}

#[test]
fn white_measurement_noise_biases_neither_method() {
    let errs = study(&common::Noise::white(), 1..=5);
    for (m, name) in ["direct", "closed loop"].iter().enumerate() {
        let col = |j: usize| errs[m].iter().map(|e| e[j]).collect::<Vec<_>>();
        let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
        let (f1, z1) = (mean(col(0)), mean(col(2)));
        eprintln!("white noise, {name}: mean error mode1_hz {f1:+.2e}, mode1_zeta {z1:+.3}");
        assert!(f1.abs() < 5e-4, "{name}: mode1_hz bias {f1}");
        assert!(z1.abs() < 0.05, "{name}: mode1_zeta bias {z1}");
    }
}

#[test]
fn a_torque_disturbance_in_the_loop_biases_the_direct_fit_only() {
    let errs = study(&common::Noise::process(0.01), 1..=6);
    let zeta = |m: usize| errs[m].iter().map(|e| e[2]).collect::<Vec<_>>();
    let (direct, closed) = (zeta(0), zeta(1));
    eprintln!("mode1_zeta relative errors, direct: {direct:+.3?}\n  closed loop: {closed:+.3?}");
    // The direct fit overestimates the first mode's damping in (nearly) every seed...
    let high = direct.iter().filter(|e| **e > 0.3).count();
    assert!(
        high >= 5,
        "direct overestimated ζ₁ by >30 % in only {high} of 6 seeds"
    );
    // ...while the closed-loop fit stays near the truth.
    let closed_abs = median(closed.iter().map(|e| e.abs()).collect());
    assert!(
        closed_abs < 0.15,
        "closed loop: median |error| of ζ₁ {closed_abs}"
    );
    assert!(
        median(direct.clone()) > 4.0 * closed_abs,
        "direct {direct:?} vs closed loop {closed:?}"
    );
}
