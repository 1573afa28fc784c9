//! What a diagnosis could reach at best on a sweep campaign: the held-out fit of the
//! generator's true model under both replays (closed-loop and direct), with the worst block.
//! With `--fit`, also the identify-grade fits of the true effects (magnitudes not given) on
//! the estimation runs, from the rig's values and from the truth, with each replay, their
//! estimates against the truth and their held-out fit; `--direct-start` adds the fit with
//! `FitSettings::direct_start`; `--notes` prints the fits' notes; `--only TEXT` runs only
//! the fits whose label (`direct fit from stock`, say) contains TEXT. `--subsets` also
//! scores the truth's values with only a proper subset of the true effects on; `--blocks`
//! prints every block's fit %, held-out or not.
//!
//! `cargo run --release -p flexarm-identify --example diagnose_truth -- --seed 38 [--seeds N]
//! [--fit] [--direct-start] [--notes] [--only TEXT] [--subsets] [--blocks]`

#[path = "cli_args/mod.rs"]
mod cli_args;
#[path = "../tests/diagnose_common/mod.rs"]
mod common;

use flexarm_identify::campaign::FitData;
use flexarm_identify::diagnose::{candidates, evaluate, split_runs};
use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_identify::problem::Method;
use flexarm_simulate::{ArmModel, Effects, ModeSource, Rig};
use std::collections::BTreeMap;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| cli_args::flag(&args, k).and_then(|s| s.parse::<u64>().ok());
    let has = |k: &str| args.iter().any(|a| a == k);
    let first = get("--seed").unwrap_or(1);
    let seeds = get("--seeds").unwrap_or(1);
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    for seed in first..first + seeds {
        let (names, spec) = common::draw(seed);
        let (data, truth) = common::campaign_with_truth(seed, spec);
        let effects = names.iter().fold(Effects::default(), |e, n| {
            candidates::with_effect(&base, &e, n)
        });
        let true_model = candidates::build(&base, &rig, &effects, &truth.params).unwrap();
        let stock = candidates::build(&base, &rig, &effects, &BTreeMap::new()).unwrap();
        let (est_i, val) = split_runs(&data);
        let est = FitData {
            runs: est_i.iter().map(|&i| data.runs[i].clone()).collect(),
            notes: Vec::new(),
        };
        let mut models = vec![("truth".to_string(), true_model.clone())];
        if has("--subsets") {
            // Every proper subset of the true effects, at the truth's values: which effect
            // the others need (a mode the filter attenuates, say).
            for mask in 0..(1usize << names.len()) - 1 {
                let on: Vec<&str> = names
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| mask & (1 << i) != 0)
                    .map(|(_, n)| *n)
                    .collect();
                let e = on.iter().fold(Effects::default(), |e, n| {
                    candidates::with_effect(&base, &e, n)
                });
                let m = candidates::build(&base, &rig, &e, &truth.params).unwrap();
                models.push((format!("truth, only {on:?}"), m));
            }
        }
        if has("--fit") {
            let mut fits: Vec<(String, &ArmModel, FitSettings)> = Vec::new();
            for (from, m0) in [("stock", &stock), ("truth", &true_model)] {
                for method in [Method::ClosedLoop, Method::Direct] {
                    // As diagnose's identify-grade fits are run.
                    let fs = FitSettings {
                        method,
                        stall_restarts: 0,
                        direct_intervals: false,
                        ..FitSettings::default().without_final_searches()
                    };
                    fits.push((format!("{} fit from {from}", method.as_str()), m0, fs));
                }
            }
            if has("--direct-start") {
                let fs = FitSettings {
                    direct_start: true,
                    stall_restarts: 0,
                    direct_intervals: false,
                    ..FitSettings::default().without_final_searches()
                };
                fits.push(("direct-start fit from stock".into(), &stock, fs));
            }
            let only = cli_args::flag(&args, "--only");
            for (label, m0, fs) in fits {
                if only.as_deref().is_some_and(|o| !label.contains(o)) {
                    continue;
                }
                match fit_campaign(m0, &est, &fs) {
                    Ok(f) => {
                        let free: Vec<String> =
                            f.estimates.iter().map(|q| q.name.clone()).collect();
                        let cost = |m: Method, q: &flexarm_simulate::ParamSet| {
                            flexarm_identify::fit::common_cost(m0, &est, &free, m, q)
                        };
                        println!(
                            "  {label}: {:?}; estimation cost (noise weights) closed-loop {:.1} \
                             (truth {:.1}), direct {:.1} (truth {:.1})",
                            f.status,
                            cost(Method::ClosedLoop, &f.params),
                            cost(Method::ClosedLoop, &true_model.params()),
                            cost(Method::Direct, &f.params),
                            cost(Method::Direct, &true_model.params()),
                        );
                        for q in &f.estimates {
                            let t = truth.params.get(&q.name).copied().unwrap_or(f64::NAN);
                            let s0 = m0.params().get(&q.name).unwrap_or(f64::NAN);
                            println!(
                                "    {} {:.4e} (start {s0:.4e}, truth {t:.4e}, {:+.2} %)",
                                q.name,
                                q.value,
                                100.0 * (q.value / t - 1.0)
                            );
                        }
                        if has("--notes") {
                            for n in &f.notes {
                                println!("      note: {n}");
                            }
                        }
                        models.push((label, m0.with_params(&f.params).unwrap()));
                    }
                    Err(e) => println!("  {label}: {e}"),
                }
            }
        }
        for (what, model) in &models {
            let mut line = format!("seed {seed:3} {what:30} {names:?}");
            for method in [Method::ClosedLoop, Method::Direct] {
                let blocks = evaluate(model, &data.runs, method).unwrap();
                let held: Vec<f64> = blocks
                    .iter()
                    .filter(|b| val.iter().any(|&i| data.runs[i].run_id == b.run_id))
                    .map(|b| b.fit_percent.max(-1000.0))
                    .collect();
                let mean = held.iter().sum::<f64>() / held.len().max(1) as f64;
                let worst = blocks
                    .iter()
                    .min_by(|a, b| a.fit_percent.total_cmp(&b.fit_percent))
                    .map(|b| format!("{:.1} % {}/{}", b.fit_percent, b.run_id, b.signal))
                    .unwrap_or_default();
                line += &format!(
                    "  {}: held-out {mean:.1} % (worst block {worst})",
                    method.as_str()
                );
                if has("--blocks") {
                    for b in &blocks {
                        let held = val.iter().any(|&i| data.runs[i].run_id == b.run_id);
                        line += &format!(
                            "\n      {} {}{}/{} {:.1} %",
                            method.as_str(),
                            if held { "held-out " } else { "" },
                            b.run_id,
                            b.signal,
                            b.fit_percent
                        );
                    }
                }
            }
            println!("{line}");
        }
    }
}
