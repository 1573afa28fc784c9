//! The per-direction stiction sweep (issue 5: "static friction above Coulomb is recovered as
//! such, in each direction when they differ"): breakaway and Coulomb levels drawn per seed and
//! per direction as `tests/asymmetric_friction.rs` draws them (its fast slice is seeds 3 and
//! 6), the fitter started from one symmetric guess with the per-direction parameters free.
//!
//! `cargo run --release -p flexarm-identify --example stiction_sweep -- --seeds 20 [--first 1]
//!  [--no-breakaway-search] [--no-ridge-search] [--no-static-hold] [--notes]` prints per seed and level the
//! estimate against the truth, its error, whether the 95 % interval holds the truth and the
//! interval (with `--notes`, the fit's notes), then per level how many seeds are within
//! 10 %, how many intervals hold the truth, and their median width.

#[path = "cli_args/mod.rs"]
mod cli_args;
#[path = "../tests/oe_common/mod.rs"]
mod common;

use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_simulate::Rig;

const LEVELS: [&str; 4] = [
    "friction_static_nm",
    "friction_coulomb_nm",
    "friction_static_neg_nm",
    "friction_coulomb_neg_nm",
];

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| cli_args::flag(&args, k);
    let seeds: u64 = get("--seeds").and_then(|s| s.parse().ok()).unwrap_or(20);
    let first: u64 = get("--first").and_then(|s| s.parse().ok()).unwrap_or(1);
    let settings = FitSettings {
        breakaway_search: !args.iter().any(|a| a == "--no-breakaway-search"),
        ridge_search: !args.iter().any(|a| a == "--no-ridge-search"),
        static_hold: !args.iter().any(|a| a == "--no-static-hold"),
        ..FitSettings::default()
    };
    let rig = Rig::paper();
    let nominal = common::nominal(&rig, common::ASYMMETRIC_FRICTION_GUESS);
    // Per level: (within 10 %, interval holds the truth, relative interval widths).
    let mut tally: Vec<(usize, usize, Vec<f64>)> = vec![(0, 0, Vec::new()); LEVELS.len()];
    let mut regime = 0usize;
    let mut done = 0usize;
    for seed in first..first + seeds {
        let spec = common::asymmetric_friction_spec(seed);
        let (data, truth) = common::campaign(&rig, &spec, seed);
        let fit = match fit_campaign(&nominal, &data, &settings) {
            Ok(f) => f,
            Err(e) => {
                println!("seed {seed}: fit failed: {e}");
                continue;
            }
        };
        done += 1;
        let est = |n: &str| fit.estimates.iter().find(|e| e.name == n);
        for (k, name) in LEVELS.iter().enumerate() {
            let (Some(e), Some(&t)) = (est(name), truth.params.get(*name)) else {
                continue;
            };
            let err = 100.0 * (e.value / t - 1.0);
            let holds = e.interval_95.is_some_and(|(a, b)| a <= t && t <= b);
            if err.abs() <= 10.0 {
                tally[k].0 += 1;
            }
            if holds {
                tally[k].1 += 1;
            }
            if let Some((a, b)) = e.interval_95 {
                tally[k].2.push(100.0 * (b - a) / t);
            }
            let span = e.interval_95.map_or(String::new(), |(a, b)| {
                format!(
                    " [{:+.2}, {:+.2}] %",
                    100.0 * (a / t - 1.0),
                    100.0 * (b / t - 1.0)
                )
            });
            println!(
                "seed {seed:3} {name:24} {:.5} vs {t:.5} ({err:+6.2} %) {}{span}",
                e.value,
                if holds { "held" } else { "MISSED" }
            );
        }
        if args.iter().any(|a| a == "--notes") {
            for n in &fit.notes {
                println!("    {n}");
            }
        }
        let v = |n: &str| est(n).map_or(f64::NAN, |e| e.value);
        if v("friction_static_nm") > v("friction_coulomb_nm")
            && v("friction_static_neg_nm") > v("friction_coulomb_neg_nm")
        {
            regime += 1;
        }
    }
    println!("\n{done} seeds fitted; static above Coulomb in each direction on {regime}");
    for (name, (within, held, widths)) in LEVELS.iter().zip(tally.iter_mut()) {
        widths.sort_by(f64::total_cmp);
        let median = widths.get(widths.len() / 2).copied().unwrap_or(f64::NAN);
        println!(
            "{name:24} within 10 %: {within}/{done}  interval holds the truth: {held}/{done}  \
             median width {median:.2} % of the truth"
        );
    }
}
