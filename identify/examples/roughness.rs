//! How rough the output-error cost is at the truth: along each free parameter, the cost
//! `½‖r‖²` (noise-weighted: one unit is half a unit-variance residual) at ±⅔, ±4⁄3 and ±2
//! conditional standard deviations `σ/‖J_j‖` (where a smooth cost rises by ½ t²), with a
//! parabola fitted through those points and the truth by least squares. Prints per
//! parameter the parabola's residual standard deviation ε (what no smooth cost explains)
//! and the largest single deviation; the Jacobian is the fitter's (forward step 1e-5).
//!
//! `cargo run --release -p flexarm-identify --example roughness -- --seeds 6 [--first 1]
//! [--method direct]` (campaigns of the identify sweep: `examples/sweep.rs`).

#[path = "cli_args/mod.rs"]
mod cli_args;
#[path = "../tests/oe_common/mod.rs"]
mod common;

use flexarm_identify::lm::LeastSquaresProblem;
use flexarm_identify::problem::{Method, OeProblem};
use flexarm_simulate::Rig;

const PROBES: [f64; 6] = [-2.0, -4.0 / 3.0, -2.0 / 3.0, 2.0 / 3.0, 4.0 / 3.0, 2.0];

fn half_sq(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

/// Least-squares parabola through `pts`: residual standard deviation and largest residual.
fn parabola_misfit(pts: &[(f64, f64)]) -> (f64, f64) {
    // Normal equations of a + b t + c t², by Cramer's rule on the 3 × 3 system.
    let mut m = [[0.0f64; 3]; 3];
    let mut v = [0.0f64; 3];
    for &(t, c) in pts {
        let phi = [1.0, t, t * t];
        for a in 0..3 {
            v[a] += phi[a] * c;
            for b in 0..3 {
                m[a][b] += phi[a] * phi[b];
            }
        }
    }
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    let coef: Vec<f64> = (0..3)
        .map(|k| {
            let mut mk = m;
            for r in 0..3 {
                mk[r][k] = v[r];
            }
            det(&mk) / d
        })
        .collect();
    let res: Vec<f64> = pts
        .iter()
        .map(|&(t, c)| c - coef[0] - coef[1] * t - coef[2] * t * t)
        .collect();
    let rss: f64 = res.iter().map(|r| r * r).sum();
    let max = res.iter().fold(0.0f64, |a, r| a.max(r.abs()));
    ((rss / (pts.len() - 3) as f64).sqrt(), max)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| cli_args::flag(&args, k);
    let seeds: u64 = get("--seeds").and_then(|s| s.parse().ok()).unwrap_or(6);
    let first: u64 = get("--first").and_then(|s| s.parse().ok()).unwrap_or(1);
    let method = match get("--method").as_deref() {
        Some("direct") => Method::Direct,
        _ => Method::ClosedLoop,
    };
    let rig = Rig::paper();
    let nominal = common::nominal(&rig, common::EFFECTS);
    let mut all: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
    for seed in first..first + seeds {
        let (data, truth) = common::campaign(&common::rig_of_seed(seed), common::EFFECTS, seed);
        let p = common::truth_params(&nominal, &truth);
        let free = flexarm_identify::fit::default_free(&p);
        let prob = match OeProblem::new(&nominal, &p, &free, &data.runs, method) {
            Ok(q) => q,
            Err(e) => {
                println!("seed {seed}: {e}");
                continue;
            }
        };
        let x0 = match prob.to_x(&p) {
            Ok(x) => x,
            Err(e) => {
                println!("seed {seed}: {e}");
                continue;
            }
        };
        let r0 = prob.residuals(&x0);
        let c0 = half_sq(&r0);
        let jac = prob.jacobian(&x0, &r0);
        let s2 = 2.0 * c0 / r0.len() as f64;
        print!("seed {seed} (cost {c0:.0} over {} residuals):", r0.len());
        for (j, name) in prob.free_names().iter().enumerate() {
            let h: f64 = jac.iter().map(|row| row[j] * row[j]).sum();
            let sd = (s2 / h).sqrt();
            let mut pts = vec![(0.0, c0)];
            for t in PROBES {
                let mut x = x0.clone();
                x[j] += t * sd;
                let c = half_sq(&prob.residuals(&x));
                if c.is_finite() {
                    pts.push((t, c));
                }
            }
            let (eps, max) = parabola_misfit(&pts);
            print!(" {name}={eps:.2}/{max:.1}");
            all.entry(name.clone()).or_default().push(eps);
        }
        println!();
    }
    println!("\nparameter                  eps: median   max   (cost units; {seeds} seeds)");
    for (name, mut v) in all {
        v.sort_by(f64::total_cmp);
        println!(
            "{name:<26} {:>12.2} {:>8.2}",
            v[v.len() / 2],
            v[v.len() - 1]
        );
    }
}
