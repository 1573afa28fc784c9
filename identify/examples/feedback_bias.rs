//! Direct versus closed-loop output error on closed-loop force-control data whose measurement
//! noise enters the feedback (issue 5): over many seeds (truth drawn per seed), the mean
//! relative error ± its spread of each estimator per parameter, for white and for coloured
//! noise.
//!
//! `cargo run --release -p flexarm-identify --example feedback_bias -- --seeds 20`
//! (`--runs 3 --duration-s 2 --lm-iters 30 --spread 0.02`; the debug build of this workspace
//! optimises the identify crate, so `cargo run` works too, more slowly).
//!
//! Direct: the plant driven by the logged `tau_cmd` (which carries the noise the controller
//! saw). Closed loop: Eq. 9 with the logged gains replayed with the simulated plant from
//! `f_d`, so no noise enters the simulation.
//!
//! Findings (`--seeds 20 --disturbance-nm 0.01`, 3 runs × 2 s per seed, start at the truth
//! ±2 %; mean relative error ± spread over seeds, `*` where |mean| > 3 standard errors):
//!
//! | noise | parameter | direct | closed loop |
//! |---|---|---|---|
//! | white measurement (σ_f 0.02 N, σ_θ̇ 0.02 rad/s) | mode1_hz | +0.001 ± 0.006 % | −0.000 ± 0.006 % |
//! | | mode1_zeta | +0.07 ± 0.32 % | +0.95 ± 1.33 % * |
//! | coloured measurement (AR(1) 0.9, same σ) | mode1_hz | −0.003 ± 0.021 % | −0.019 ± 0.054 % |
//! | | mode1_zeta | +0.41 ± 1.89 % | +4.3 ± 5.2 % * |
//! | white measurement + unlogged torque disturbance (0.01 N·m, AR(1) 0.9) | mode1_hz | +0.10 ± 0.08 % * | −0.002 ± 0.066 % |
//! | | mode1_zeta | +191 ± 187 % * | −1.7 ± 32.6 % |
//! | | mode2_hz | +0.8 ± 1.9 % | −0.05 ± 0.65 % |
//! | | sensor_stiffness_n_per_m | −0.43 ± 1.36 % | +0.00 ± 0.34 % |
//!
//! So: measurement noise that enters the force loop does *not* bias the direct fit measurably
//! (the plant is strictly proper, and the noise part of `tau_cmd` is small); an unmeasured
//! torque disturbance in the loop does, strongly in the first mode's damping (ζ₁ 1.6 to 7
//! times too large), while the closed-loop fit stays unbiased (only noisier: its information
//! is the transient from rest). The closed-loop fit's small ζ₁ excess under measurement noise
//! (+1 %, +4 %) is within its spread per seed and the 20 % tolerance of issue 5.

#[path = "cli_args/mod.rs"]
mod cli_args;
#[path = "../tests/feedback_common/mod.rs"]
mod common;

use flexarm_identify::problem::Method;

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, var.sqrt())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| cli_args::flag(&args, k);
    let seeds: u64 = get("--seeds").and_then(|s| s.parse().ok()).unwrap_or(20);
    let runs: usize = get("--runs").and_then(|s| s.parse().ok()).unwrap_or(3);
    let duration_s: f64 = get("--duration-s")
        .and_then(|s| s.parse().ok())
        .unwrap_or(2.0);
    let lm_iters: u64 = get("--lm-iters").and_then(|s| s.parse().ok()).unwrap_or(30);
    let spread: f64 = get("--spread").and_then(|s| s.parse().ok()).unwrap_or(0.02);
    let dist: f64 = get("--disturbance-nm")
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.05);
    let scale: f64 = get("--noise-scale")
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.0);
    let scaled = |mut n: common::Noise| {
        n.force_sd_n *= scale;
        n.theta_dot_sd_rad_s *= scale;
        n.theta_sd_rad *= scale;
        n
    };
    let t0 = std::time::Instant::now();
    println!(
        "closed-loop force control, {runs} runs × {duration_s} s per seed, {seeds} seeds, \
         start = truth ×(1 ± {spread}), LM ≤ {lm_iters} iterations"
    );
    for (label, noise) in [
        ("white measurement noise", scaled(common::Noise::white())),
        (
            "coloured measurement noise (AR(1), pole 0.9)",
            scaled(common::Noise::coloured()),
        ),
        (
            "white measurement noise + unlogged torque disturbance (AR(1), pole 0.9)",
            scaled(common::Noise::process(dist)),
        ),
    ] {
        println!(
            "\n{label}: σ_force {} N, σ_θ̇ {} rad/s, σ_θ {} rad, σ_disturbance {} N·m",
            noise.force_sd_n,
            noise.theta_dot_sd_rad_s,
            noise.theta_sd_rad,
            noise.torque_disturbance_sd_nm
        );
        let mut errs = [vec![Vec::new(); 5], vec![Vec::new(); 5]];
        let mut not_converged = [0usize; 2];
        for seed in 1..=seeds {
            let (truth, tp) = common::draw_truth(seed);
            let data = common::campaign(&truth, &noise, seed, runs, duration_s);
            let start = common::start_model(&tp, seed, spread);
            for (m, method) in [Method::Direct, Method::ClosedLoop].into_iter().enumerate() {
                let fit = common::fit(&start, &data, method, lm_iters);
                if !matches!(fit.status, flexarm_identify::lm::FitStatus::Converged) {
                    not_converged[m] += 1;
                }
                for (j, e) in common::relative_errors(&fit, &tp).into_iter().enumerate() {
                    errs[m][j].push(e);
                }
            }
        }
        println!(
            "  {:<26} {:>24} {:>24}",
            "parameter", "direct: bias ± sd [%]", "closed loop: bias ± sd [%]"
        );
        for (j, name) in common::FREE.iter().enumerate() {
            let (md, sd) = mean_sd(&errs[0][j]);
            let (mc, sc) = mean_sd(&errs[1][j]);
            // the bias is significant when |mean| exceeds 3 standard errors
            let sig = |m: f64, s: f64| {
                if m.abs() > 3.0 * s / (seeds as f64).sqrt() {
                    "*"
                } else {
                    " "
                }
            };
            println!(
                "  {name:<26} {:>+10.3} ± {:<9.3}{} {:>+10.3} ± {:<9.3}{}",
                100.0 * md,
                100.0 * sd,
                sig(md, sd),
                100.0 * mc,
                100.0 * sc,
                sig(mc, sc)
            );
        }
        println!(
            "  (* : |mean| > 3 standard errors, a bias; not converged within the iterations: \
             direct {}, closed loop {})",
            not_converged[0], not_converged[1]
        );
    }
    println!("\n{:.1} s", t0.elapsed().as_secs_f64());
}
