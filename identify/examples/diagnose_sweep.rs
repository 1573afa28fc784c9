//! Hidden-truth sweep of the diagnosis (issue 6): per seed a random subset (0–3) of the
//! effects with random magnitudes above their floors (`tests/diagnose_common`), a default
//! campaign with noise and quantisation, and `diagnose` told nothing. Prints per seed the
//! true and named effects, then the confusion table (true vs named), the detection rate per
//! effect and the false-accept rate on clean campaigns.
//!
//! `cargo run -p flexarm-identify --example diagnose_sweep -- --seeds 50 [--first 1]
//! [--verbose] [--as-measured | --effects SPEC] [--leave-out-unsettled]`
//!
//! `--first N` starts at seed N (run the sweep in parts); `--verbose` prints every signature,
//! screening note, rejection and stage time; `--as-measured` replaces the random draw by the
//! paper's "as measured" effects (`ArmModel::as_measured`: contact separation, joint
//! friction, modal damping, the 1600 Hz filter, torque saturation, at their defaults) — the
//! campaign of `flexarm demo --seed N`; `--effects SPEC` hides the effects of SPEC
//! (`datasets generate --effects` syntax, e.g. `sensor_filter:hz=300`) on every seed, for the
//! detectability floors (detection against magnitude, one effect at a time).
//!
//! Physics other than the fitted model's (issue 31, item 4): `--spread` draws the rig
//! itself per seed (`CampaignSpec::rig_spread`: frequencies ×0.71–1.41, sensor stiffness
//! ×0.5–2, hub inertia ×0.8–1.25, undamped on half the seeds, so a drawn `modal_damping` is
//! then absent); `--generator fe[:N]` writes the runs with the finite-element link of N
//! elements (default 12, every mode), whose hidden set adds `hub_root_coupling` and, where
//! its third mode shows, `unmodeled_mode`. With either, the true set is the truth's
//! `effects_on`.

#[path = "cli_args/mod.rs"]
mod cli_args;
#[path = "../tests/diagnose_common/mod.rs"]
mod common;
#[path = "tolerance/mod.rs"]
mod tolerance;

use flexarm_identify::diagnose::{diagnose, DiagnoseSettings};
use flexarm_identify::problem::Method;
use flexarm_simulate::{ArmModel, ModeSource, Rig};
use std::collections::BTreeMap;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| cli_args::flag(&args, k).and_then(|s| s.parse::<u64>().ok());
    let seeds = get("--seeds").unwrap_or(50);
    let first = get("--first").unwrap_or(1);
    // `--effects SPEC`: the same hidden effects (`E1[:k=v,..],..`, magnitudes given) on every
    // seed instead of the random draw; for measuring detection against magnitude.
    let fixed = cli_args::flag(&args, "--effects");
    let spread = args.iter().any(|a| a == "--spread");
    let (generator, foreign) = cli_args::generator(&args);
    let mut exact = 0usize;
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let settings = DiagnoseSettings {
        stability: None,
        leave_out_unsettled: args.iter().any(|a| a == "--leave-out-unsettled"),
        staged_baseline: args.iter().any(|a| a == "--staged-baseline"),
        screen_pairs: !args.iter().any(|a| a == "--no-pairs"),
        rescreen_passed: !args.iter().any(|a| a == "--no-rescreen"),
        prune: !args.iter().any(|a| a == "--no-prune"),
        floor_diverged: !args.iter().any(|a| a == "--no-floor-diverged"),
        swap_runner_up: !args.iter().any(|a| a == "--no-swap"),
        repeat_identify: !args.iter().any(|a| a == "--no-repeat"),
        direct_start: !args.iter().any(|a| a == "--no-direct-start"),
        complete_poor_fit: !args.iter().any(|a| a == "--no-completion"),
        polish_contact: !args.iter().any(|a| a == "--no-polish"),
        always_screen: match cli_args::flag(&args, "--always-screen") {
            Some(s) if s == "none" => Vec::new(),
            Some(s) => s.split(',').map(String::from).collect(),
            None => DiagnoseSettings::default().always_screen,
        },
        // `--candidates E1,E2,..`: screen only these effects (to see what the greedy search
        // reaches when the choice is narrowed, e.g. to the hidden set).
        candidates: match cli_args::flag(&args, "--candidates") {
            Some(s) => s.split(',').map(String::from).collect(),
            None => DiagnoseSettings::default().candidates,
        },
        // `--method direct`: every fit of the diagnosis drives the plant with the logged
        // torque command instead of replaying the run's controller.
        method: match cli_args::flag(&args, "--method").as_deref() {
            Some("direct") => Method::Direct,
            Some("closed-loop") | None => Method::ClosedLoop,
            Some(other) => panic!("--method {other}: expected direct or closed-loop"),
        },
        ..DiagnoseSettings::default()
    };
    // confusion[true][named]; "none" row for clean campaigns, "none" column for nothing named.
    let mut confusion: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    let mut truth_count: BTreeMap<String, usize> = BTreeMap::new();
    let (mut clean, mut clean_false) = (0usize, 0usize);
    let mut wrong_names = 0usize;
    let mut total_s = 0.0;
    // Per parameter of a correctly named effect: (within the identify tolerance, scored),
    // and the errors, for the summary.
    let mut param_score: BTreeMap<String, (usize, usize, Vec<f64>)> = BTreeMap::new();
    for seed in first..first + seeds {
        let (names, spec) = if args.iter().any(|a| a == "--as-measured") {
            (
                common::AS_MEASURED.to_vec(),
                Some(common::AS_MEASURED.join(",")),
            )
        } else if let Some(e) = &fixed {
            (effect_names(e), Some(e.clone()))
        } else {
            common::draw(seed)
        };
        let (data, truth) = common::foreign_campaign(seed, spec.clone(), spread, generator);
        let names: Vec<String> = if foreign {
            let mut v = truth.effects_on.clone();
            v.sort();
            v
        } else {
            names.iter().map(|s| s.to_string()).collect()
        };
        let t0 = Instant::now();
        let d = match diagnose(&base, &rig, &data, &settings) {
            Ok(d) => d,
            Err(e) => {
                println!("seed {seed}: error {e}");
                continue;
            }
        };
        let dt = t0.elapsed().as_secs_f64();
        total_s += dt;
        if args.iter().any(|a| a == "--verbose") {
            // The generator's truth, for reading the notes against (printed after the
            // diagnosis, which never sees it).
            println!("    truth: {:?}", truth.params);
            for s in &d.signatures {
                println!(
                    "    {} {} {:.4} / {:.4}: {}",
                    if s.fired { "FIRED" } else { "     " },
                    s.name,
                    s.value,
                    s.threshold,
                    s.detail
                );
            }
            for n in &d.notes {
                println!("    {n}");
            }
            for r in &d.rejected {
                println!("    rejected {}: {}", r.name, r.why);
            }
            for st in &d.stages {
                println!("    stage {}: {:.2} s", st.stage, st.seconds);
            }
            for (label, st) in [("baseline", &d.baseline), ("final", &d.final_fit)] {
                println!(
                    "    {label} per experiment: {}",
                    st.per_experiment
                        .iter()
                        .map(|x| format!(
                            "{} {:.1} %{}",
                            x.experiment,
                            x.fit_percent,
                            if x.held_out { "" } else { " (estimation runs)" }
                        ))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            println!("    finding: {}", d.finding);
            for e in &d.effects {
                println!(
                    "    accepted {}: {}",
                    e.name,
                    e.params
                        .iter()
                        .map(|(k, v)| format!("{k} {v:.4e}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
        }
        let named: Vec<String> = d.effects.iter().map(|e| e.name.clone()).collect();
        let mut sorted_named = named.clone();
        sorted_named.sort();
        let mut sorted_true = names.clone();
        sorted_true.sort();
        exact += (sorted_named == sorted_true) as usize;
        println!(
            "seed {seed:3}: true [{}] named [{}]  held-out {:.1} → {:.1} %  {dt:.1} s  ({})",
            names.join(", "),
            named.join(", "),
            d.baseline.fit_percent,
            d.final_fit.fit_percent,
            spec.as_deref().unwrap_or("clean")
        );
        // The accepted parameters of the effects that are really there, against the truth,
        // with the identify issue's tolerances (`tolerance`); the final model's modal
        // frequencies and sensor stiffness as well.
        let mut scored = Vec::new();
        let mut check = |name: &str, v: f64| {
            let Some(&t) = truth.params.get(name) else {
                return;
            };
            let ts = data.runs[0].sample_period_s;
            let tol = tolerance::tolerance(name);
            let unit = if name == "actuation_delay_s" {
                "ms"
            } else if t == 0.0 {
                // A true value of zero (a closed contact gap): the value itself, SI units.
                "si"
            } else {
                "%"
            };
            // Relative, the delay in samples (shown in ms), a zero truth as the value itself.
            let err = if unit == "si" {
                v
            } else {
                tolerance::error(name, v, t, ts)
            };
            let tol = tol.is_finite().then_some(tol);
            let ok = tol.map(|tl| err.abs() <= tl);
            let shown = match unit {
                "%" => 100.0 * err,
                "ms" => 1e3 * err * ts,
                _ => err,
            };
            scored.push(format!(
                "{name} {shown:+.3e}{} {}",
                match unit {
                    "%" => " %",
                    "ms" => " ms",
                    _ => " (truth 0)",
                },
                match ok {
                    Some(true) => "ok",
                    Some(false) => "MISS",
                    None => "(no tolerance)",
                }
            ));
            let e = param_score.entry(name.to_string()).or_default();
            if let Some(ok) = ok {
                e.0 += ok as usize;
                e.1 += 1;
            }
            if unit != "si" {
                e.2.push(shown);
            }
        };
        for e in &d.effects {
            if names.contains(&e.name) {
                for (n, v) in &e.params {
                    check(n, *v);
                }
            }
        }
        let fin = flexarm_identify::diagnose::final_param_set(&d);
        for n in ["mode1_hz", "mode2_hz", "sensor_stiffness_n_per_m"] {
            if let Some(v) = fin.get(n) {
                check(n, v);
            }
        }
        if !scored.is_empty() {
            println!("    parameters: {}", scored.join(", "));
        }
        let rows: Vec<String> = if names.is_empty() {
            vec!["none".into()]
        } else {
            names.clone()
        };
        if names.is_empty() {
            clean += 1;
            if !named.is_empty() {
                clean_false += 1;
            }
        }
        wrong_names += named.iter().filter(|n| !names.contains(n)).count();
        for r in &rows {
            *truth_count.entry(r.clone()).or_default() += 1;
            let row = confusion.entry(r.clone()).or_default();
            if named.is_empty() {
                *row.entry("none".into()).or_default() += 1;
            }
            for n in &named {
                *row.entry(n.clone()).or_default() += 1;
            }
        }
    }
    let mut cols: Vec<String> = common::EFFECTS.iter().map(|s| s.to_string()).collect();
    cols.push("hub_root_coupling".into());
    cols.push("none".into());
    println!("\nconfusion (rows: true effect, or none; columns: named; a seed with several");
    println!("true effects counts in each of its rows)\n");
    let short = |s: &str| {
        s.split('_')
            .map(|w| &w[..w.len().min(4)])
            .collect::<Vec<_>>()
            .join("_")
    };
    println!(
        "| true \\ named | runs | {} |",
        cols.iter()
            .map(|c| short(c))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|---|{}", "---|".repeat(cols.len()));
    for (r, row) in &confusion {
        println!(
            "| {r} | {} | {} |",
            truth_count[r],
            cols.iter()
                .map(|c| row.get(c).copied().unwrap_or(0).to_string())
                .collect::<Vec<_>>()
                .join(" | ")
        );
    }
    println!("\ndetection rate (true effect named):");
    for e in common::EFFECTS.iter().chain(&["hub_root_coupling"]) {
        if let Some(n) = truth_count.get(*e) {
            let hit = confusion[*e].get(*e).copied().unwrap_or(0);
            println!(
                "  {e:<20} {hit}/{n} = {:.0} %",
                100.0 * hit as f64 / *n as f64
            );
        }
    }
    println!(
        "\naccepted parameters of correctly named effects (and the final model's modes and \
         sensor stiffness) within the identify issue's tolerances:"
    );
    for (n, (ok, of, errs)) in &param_score {
        let mut a: Vec<f64> = errs.iter().map(|e| e.abs()).collect();
        a.sort_by(|x, y| x.total_cmp(y));
        let med = a.get(a.len() / 2).copied().unwrap_or(f64::NAN);
        let unit = if n == "actuation_delay_s" {
            " ms"
        } else {
            " %"
        };
        if *of > 0 {
            println!(
                "  {n:<28} {ok}/{of}   median |error| {med:.3}{unit}, max {:.3}{unit}",
                a.last().copied().unwrap_or(f64::NAN)
            );
        } else {
            println!(
                "  {n:<28} no tolerance in the issue ({} scored; median |error| {med:.3}{unit})",
                a.len()
            );
        }
    }
    println!("exact hidden set named: {exact}/{seeds}");
    println!(
        "clean campaigns with something accepted: {clean_false}/{clean}; names not in the truth \
         (all seeds): {wrong_names}; mean {:.1} s per diagnosis",
        total_s / seeds.max(1) as f64
    );
}

/// The effect names of a `--effects` spec (`E1:k=v,k=v,E2,..`: items before a `:` or
/// standing alone that are effect names).
fn effect_names(spec: &str) -> Vec<&'static str> {
    let mut v: Vec<&'static str> = spec
        .split(',')
        .map(|item| item.split(':').next().unwrap_or("").trim())
        .filter_map(|n| common::EFFECTS.iter().find(|e| **e == n).copied())
        .collect();
    v.sort_by_key(|n| common::EFFECTS.iter().position(|e| e == n));
    v.dedup();
    v
}
