//! Diagnostics of the output-error problem at the true parameters: per block the residual
//! RMS in units of its noise weight (≈ 1 when the model and weights are right), the cost
//! there against the noise floor `n/2`, and the fitted optimum's cost.
//!
//! `cargo run -p flexarm-identify --example truthcheck -- --seed 3 [--method direct]`

#[path = "cli_args/mod.rs"]
mod cli_args;
#[path = "../tests/oe_common/mod.rs"]
mod common;

use flexarm_identify::fit::default_free;
use flexarm_identify::problem::{Method, OeProblem};
use flexarm_simulate::Rig;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| cli_args::flag(&args, k);
    let seed: u64 = get("--seed").and_then(|s| s.parse().ok()).unwrap_or(1);
    let method = match get("--method").as_deref() {
        Some("direct") => Method::Direct,
        _ => Method::ClosedLoop,
    };
    let effects = get("--effects").unwrap_or_else(|| common::EFFECTS.to_string());
    let rig = Rig::paper();
    let (data, truth) = common::campaign(&common::rig_of_seed(seed), &effects, seed);
    let nominal = common::nominal(&rig, &effects);
    let p = common::truth_params(&nominal, &truth);
    println!("truth: {:?}", truth.params);
    {
        let (mm, kk) = nominal.free_matrices();
        println!(
            "nominal free-motion hz {:?}",
            flexarm_simulate::ArmModel::natural_hz(&mm, &kk)
        );
        let tm = nominal
            .with_params(&{
                let mut q = nominal.params();
                for x in q.params.iter_mut() {
                    if let Some(v) = truth.params.get(&x.name) {
                        x.value = *v;
                    }
                }
                q
            })
            .unwrap();
        let (mm, kk) = tm.free_matrices();
        println!(
            "true free-motion hz {:?}",
            flexarm_simulate::ArmModel::natural_hz(&mm, &kk)
        );
        use flexarm_identify::spectral::*;
        for r in data.runs.iter().filter(|r| r.experiment == "free_random") {
            let thd = r.theta_dot.as_ref().unwrap();
            for seg in [4usize, 8, 16] {
                let cfg = WelchConfig::for_record(r.len(), seg).unwrap();
                let frf = frf_h1(&r.tau_cmd, thd, 1000.0, &cfg).unwrap();
                let pk = find_resonances_frf(
                    &frf,
                    &PeakConfig {
                        min_coherence: 0.3,
                        ..Default::default()
                    },
                );
                println!(
                    "{} seg {seg}: {:?}",
                    r.run_id,
                    pk.iter()
                        .map(|p| (p.hz, p.zeta, p.coherence))
                        .collect::<Vec<_>>()
                );
            }
        }
    }
    println!("measurement: {:?}", truth.measurement);
    let free = default_free(&p);
    let prob = OeProblem::new(&nominal, &p, &free, &data.runs, method).unwrap();
    let sims = prob.simulate_blocks(&p);
    let mut n = 0usize;
    let mut cost = 0.0;
    for (b, s) in prob.blocks().iter().zip(&sims) {
        let y = prob.measured(b);
        let r = &data.runs[b.run];
        let Some(s) = s else {
            println!("{} {}: simulation failed", r.run_id, b.signal.as_str());
            continue;
        };
        let e: Vec<f64> = s.iter().zip(y).map(|(s, y)| s - y).collect();
        let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
        let mean = e.iter().sum::<f64>() / e.len() as f64;
        let ymax = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        n += e.len();
        cost += 0.5 * e.iter().map(|v| (v / b.sigma).powi(2)).sum::<f64>();
        println!(
            "{:<22} {:<9} n={:<6} sigma={:.3e} rms={:.3e} rms/sigma={:7.2} mean={:+.2e} |y|max={:.3e}",
            r.run_id,
            b.signal.as_str(),
            e.len(),
            b.sigma,
            rms,
            rms / b.sigma,
            mean,
            ymax
        );
    }
    println!(
        "cost at truth {cost:.1}, noise floor n/2 = {:.1}",
        n as f64 / 2.0
    );
    if args.iter().any(|a| a == "--fit") {
        let start = nominal.with_params(&p).unwrap();
        let st = flexarm_identify::fit::FitSettings {
            method,
            initial_estimates: false,
            nelder_mead_iters: 0,
            ..Default::default()
        };
        let f = flexarm_identify::fit::fit_campaign(&start, &data, &st).unwrap();
        println!(
            "from truth: {:?} cost {:?} {:.1}s, {} LM iterations",
            f.status, f.cost, f.elapsed_s, f.lm_iterations
        );
        for e in &f.estimates {
            let t = truth.params[&e.name];
            println!(
                "  {:<26} {:+8.3}%  interval {:?} truth {t:.6e}",
                e.name,
                100.0 * (e.value / t - 1.0),
                e.interval_95
            );
        }
        for b in &f.blocks {
            println!(
                "  {:<22} {:<9} sigma {:.3e} fit {:.2}% white {} indep {}",
                b.run_id, b.signal, b.sigma, b.fit_percent, b.white, b.independent_of_input
            );
        }
    }
}

/// Fit started at the truth (no data-driven start, no Nelder–Mead): where LM goes from there.
#[allow(dead_code)]
pub fn fit_from_truth() {}
