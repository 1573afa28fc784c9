//! Recovery sweep over seeds with truth drawn per seed (the fitter never sees the truth).
//!
//! `cargo run --release -p flexarm-identify --example sweep -- --seeds 20 [--method direct]`
//!
//! Prints per seed the relative errors and whether the truth is inside the 95 % interval,
//! then per parameter the share of errors within tolerance, the interval coverage and the
//! median relative interval width; and simulations per second.

#[path = "../tests/oe_common/mod.rs"]
mod common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_identify::problem::Method;

fn tolerance(name: &str) -> f64 {
    if name.ends_with("_hz") {
        0.01
    } else if name.ends_with("_zeta") {
        0.2
    } else if name == "friction_static_nm" || name == "friction_coulomb_nm" {
        0.1
    } else if name == "sensor_stiffness_n_per_m" {
        0.03
    } else {
        f64::INFINITY
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let seeds: u64 = get("--seeds").and_then(|s| s.parse().ok()).unwrap_or(20);
    let first: u64 = get("--first").and_then(|s| s.parse().ok()).unwrap_or(1);
    let method = match get("--method").as_deref() {
        Some("direct") => Method::Direct,
        _ => Method::ClosedLoop,
    };
    let effects = get("--effects").unwrap_or_else(|| common::EFFECTS.to_string());
    let mut per: std::collections::BTreeMap<String, (usize, usize, usize, Vec<f64>)> =
        Default::default();
    let (mut sims, mut sim_s, mut total_s) = (0u64, 0.0, 0.0);
    for seed in first..first + seeds {
        let (truth, tp) = common::draw_truth(seed, &effects);
        let data = common::campaign(&truth, seed);
        let nominal = common::nominal(&effects);
        let settings = FitSettings {
            method,
            ..FitSettings::default()
        };
        let fit = match fit_campaign(&nominal, &data, &settings) {
            Ok(f) => f,
            Err(e) => {
                println!("seed {seed}: error {e}");
                continue;
            }
        };
        sims += fit.simulations;
        sim_s += fit.simulate_s;
        total_s += fit.elapsed_s;
        print!(
            "seed {seed}: {:?} fit {:.1}% {:.2}s |",
            fit.status, fit.fit_percent, fit.elapsed_s
        );
        for e in &fit.estimates {
            let t = tp.get(&e.name).unwrap();
            let rel = e.value / t - 1.0;
            let inside = e.interval_95.map(|(a, b)| a <= t && t <= b);
            print!(
                " {}={:+.2}%{}",
                e.name,
                100.0 * rel,
                match inside {
                    Some(true) => "",
                    Some(false) => "(out)",
                    None => "(n/i)",
                }
            );
            let s = per.entry(e.name.clone()).or_default();
            s.0 += 1;
            s.1 += (rel.abs() <= tolerance(&e.name)) as usize;
            s.2 += inside.unwrap_or(false) as usize;
            if let Some((a, b)) = e.interval_95 {
                s.3.push((b - a) / t);
            }
        }
        println!();
    }
    println!("\nparameter                  within_tol  coverage95  median_rel_width");
    for (name, (n, ok, cov, mut w)) in per {
        w.sort_by(f64::total_cmp);
        let med = if w.is_empty() {
            f64::NAN
        } else {
            w[w.len() / 2]
        };
        println!(
            "{name:<26} {ok:>3}/{n:<3}     {cov:>3}/{n:<3}     {:.3}%",
            100.0 * med
        );
    }
    println!(
        "\n{sims} campaign simulations in {sim_s:.1} s ({:.1}/s), {:.0} % of {total_s:.1} s fitting",
        sims as f64 / sim_s.max(1e-9),
        100.0 * sim_s / total_s.max(1e-9)
    );
}
