//! Recovery sweep over seeds on campaigns made by the datasets crate (what
//! `flexarm datasets generate` writes, read back from CSV), truth drawn per seed by the
//! generator; the fitter never sees the truth.
//!
//! `cargo run -p flexarm-identify --example sweep -- --seeds 20 [--first 1] [--method direct]
//! [--effects E1,E2] [--starts 25] [--multi-start K] [--restart N] [--direct-start]`
//!
//! Prints per seed the relative errors (the delay: in samples) and whether the truth is
//! inside the 95 % interval; then per parameter the median and maximum error, the share
//! within the issue-5 tolerance, the coverage of the 95 % interval and its median relative
//! width. With `--starts N`: for the first seed, N fits from nominal models perturbed by a
//! factor in [0.5, 1.5] per free parameter (full procedure), the share that diverged or
//! stopped elsewhere (cost above the best by more than 1 %) and the spread of the estimates.
//! With `--multi-start K`: every fit is `FitSettings::starts = K` (the best of K starts).
//! With `--restart N`: each fit is run again from its own optimum, up to N times, while that
//! lowers the cost on the data's third-difference weights (`fit::common_cost`); the
//! restarts' costs are printed before the seed's line. With `--direct-start`:
//! `FitSettings::direct_start` (the direct-replay fit refined closed-loop, kept when cheaper).
//! `--stall-restarts N`, `--no-direct-intervals`, `--no-breakaway-search` and
//! `--no-ridge-search`, `--no-static-hold`, `--no-data-start`, `--no-staged-start`,
//! `--no-initial-estimates`, `--no-static-scan` and `--reweight N` set those defaults of
//! `FitSettings` (the ablation of docs/foreign-sweeps.md), `--free P1,P2` its free
//! parameters, `--free-hub` the default ones and the hub inertia,
//! `--friction-grid joint|coordinate`
//! and `--regrid X` its `friction_grid` and `regrid_above`. With `--z`: per seed, where the
//! truth sits in each interval (its distance from the estimate over the interval's half on
//! that side; beyond ±1 is out), the fit's cost on the data's noise levels over n/2, and the
//! open-loop runs' at the fit and at the truth.
//!
//! Physics other than the fitted model's (issue 31, item 4): `--spread` draws the paper rig
//! per seed (`CampaignSpec::rig_spread`: frequencies ×0.71–1.41, sensor stiffness ×0.5–2,
//! hub inertia ×0.8–1.25, undamped on half the seeds) instead of `rig_of_seed`'s ±8 %;
//! `--generator fe[:N]` writes the runs with the finite-element link (N elements, default
//! 12). With either, each seed is fitted with its true effects (the truth's `effects_on`,
//! so `hub_root_coupling` on the FE, and no `modal_damping` on an undamped seed) from the
//! paper's rig file; `--effects ""` makes every campaign clean. `--drawn-shapes` (with
//! `--spread`): the fitted model takes the drawn hub inertia and the mode shapes solved for
//! it, its frequencies and sensor stiffness still started from the rig file's.

#[path = "cli_args/mod.rs"]
mod cli_args;
#[path = "../tests/oe_common/mod.rs"]
mod common;
#[path = "tolerance/mod.rs"]
mod tolerance;

use flexarm_identify::fit::{common_cost, fit_campaign, FitSettings};
use flexarm_identify::problem::Method;
use flexarm_simulate::rng::Rng;
use flexarm_simulate::Rig;
use tolerance::{error, tolerance};

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[derive(Default)]
struct Stats {
    n: usize,
    ok: usize,
    covered: usize,
    errors: Vec<f64>,
    widths: Vec<f64>,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| cli_args::flag(&args, k);
    let seeds: u64 = get("--seeds").and_then(|s| s.parse().ok()).unwrap_or(20);
    let first: u64 = get("--first").and_then(|s| s.parse().ok()).unwrap_or(1);
    let starts: usize = get("--starts").and_then(|s| s.parse().ok()).unwrap_or(0);
    let restarts: usize = get("--restart").and_then(|s| s.parse().ok()).unwrap_or(0);
    let method = match get("--method").as_deref() {
        Some("direct") => Method::Direct,
        _ => Method::ClosedLoop,
    };
    let effects = get("--effects").unwrap_or_else(|| common::EFFECTS.to_string());
    let spread = args.iter().any(|a| a == "--spread");
    let (generator, foreign) = cli_args::generator(&args);
    // Seeds with every estimate within its tolerance, and each fit's time.
    let (mut all_ok, mut times) = (0usize, Vec::new());
    let rig = Rig::paper();
    let nominal = common::nominal(&rig, &effects);
    let ts = nominal.sample_period_s;
    let settings = FitSettings {
        method,
        starts: get("--multi-start")
            .and_then(|s| s.parse().ok())
            .unwrap_or(1),
        direct_start: args.iter().any(|a| a == "--direct-start"),
        stall_restarts: get("--stall-restarts")
            .and_then(|s| s.parse().ok())
            .unwrap_or(FitSettings::default().stall_restarts),
        direct_intervals: !args.iter().any(|a| a == "--no-direct-intervals"),
        breakaway_search: !args.iter().any(|a| a == "--no-breakaway-search"),
        ridge_search: !args.iter().any(|a| a == "--no-ridge-search"),
        static_hold: !args.iter().any(|a| a == "--no-static-hold"),
        friction_grid: match get("--friction-grid").as_deref() {
            None | Some("joint") => flexarm_identify::fit::FrictionGrid::Joint,
            Some("coordinate") => flexarm_identify::fit::FrictionGrid::Coordinate,
            Some(other) => {
                eprintln!("--friction-grid: {other:?} is neither joint nor coordinate");
                std::process::exit(2);
            }
        },
        regrid_above: get("--regrid")
            .and_then(|s| s.parse().ok())
            .unwrap_or(FitSettings::default().regrid_above),
        // The ablation switches (docs/ablation.md): each turns one step of the procedure off.
        data_start: !args.iter().any(|a| a == "--no-data-start"),
        staged_start: !args.iter().any(|a| a == "--no-staged-start"),
        initial_estimates: !args.iter().any(|a| a == "--no-initial-estimates"),
        static_scan: !args.iter().any(|a| a == "--no-static-scan"),
        reweight_passes: get("--reweight")
            .and_then(|s| s.parse().ok())
            .unwrap_or(FitSettings::default().reweight_passes),
        // `--free P1,P2,..`: these parameters move (default: `fit::default_free`).
        free: get("--free").map(|s| s.split(',').map(String::from).collect()),
        ..FitSettings::default()
    };
    if starts > 0 {
        robustness(&rig, &effects, first, starts, &settings);
        return;
    }
    let mut per: std::collections::BTreeMap<String, Stats> = Default::default();
    // Strongly correlated pairs (|r| ≥ 0.95) and on how many seeds.
    let mut pairs: std::collections::BTreeMap<String, usize> = Default::default();
    let (mut sims, mut sim_s, mut total_s, mut fails) = (0u64, 0.0, 0.0, 0usize);
    for seed in first..first + seeds {
        let (data, truth) = if foreign {
            common::foreign_campaign(&effects, seed, common::recovery_runs(), spread, generator)
        } else {
            common::campaign(&common::rig_of_seed(seed), &effects, seed)
        };
        let nominal = if spread && args.iter().any(|a| a == "--drawn-shapes") {
            // The drawn rig's hub inertia and so its mode shapes (solved from the beam), its
            // EI and sensor stiffness at the rig file's values: the model class of the
            // generator, the start still the rig file's frequencies.
            let (mut r, _) = flexarm_datasets::draw_rig(&rig, seed).unwrap();
            r.beam = rig.beam.clone();
            r.sensor = rig.sensor.clone();
            common::nominal(&r, &truth.effects_on.join(","))
        } else if foreign {
            common::nominal(&rig, &truth.effects_on.join(","))
        } else {
            nominal.clone()
        };
        // `--free-hub`: the hub inertia moves too (and with it the mode shapes, Eq. 2).
        let settings = if args.iter().any(|a| a == "--free-hub") {
            let mut f = flexarm_identify::fit::default_free(&nominal.params());
            if !f.iter().any(|n| n == "hub_inertia_kg_m2") {
                f.push("hub_inertia_kg_m2".into());
            }
            FitSettings {
                free: Some(f),
                ..settings.clone()
            }
        } else {
            settings.clone()
        };
        let mut fit = match fit_campaign(&nominal, &data, &settings) {
            Ok(f) => f,
            Err(e) => {
                println!("seed {seed}: error {e}");
                fails += 1;
                continue;
            }
        };
        // `--restart N`: the whole fit again from its own optimum, up to N times, kept
        // while it lowers the cost on the common (third-difference) weights.
        let free = settings
            .free
            .clone()
            .unwrap_or_else(|| flexarm_identify::fit::default_free(&nominal.params()));
        for _ in 0..restarts {
            let c0 = common_cost(&nominal, &data, &free, settings.method, &fit.params);
            let Ok(m) = nominal.with_params(&fit.params) else {
                break;
            };
            let Ok(again) = fit_campaign(&m, &data, &settings) else {
                break;
            };
            let c1 = common_cost(&nominal, &data, &free, settings.method, &again.params);
            print!("[restart {c0:.1} -> {c1:.1}] ");
            if c1 < c0 {
                let (sims, sim_s, el) = (fit.simulations, fit.simulate_s, fit.elapsed_s);
                fit = again;
                fit.simulations += sims;
                fit.simulate_s += sim_s;
                fit.elapsed_s += el;
            } else {
                break;
            }
        }
        sims += fit.simulations;
        sim_s += fit.simulate_s;
        total_s += fit.elapsed_s;
        times.push(fit.elapsed_s);
        all_ok += fit.estimates.iter().all(|e| {
            truth
                .params
                .get(&e.name)
                .is_none_or(|&t| error(&e.name, e.value, t, ts).abs() <= tolerance(&e.name))
        }) as usize;
        print!(
            "seed {seed}: {:?} fit {:.1}% {:.1}s {} sims {} LM it |",
            fit.status, fit.fit_percent, fit.elapsed_s, fit.simulations, fit.lm_iterations
        );
        if args.iter().any(|a| a == "--z") {
            // The cost on the data's third-difference weights, over half the residual count.
            let r = flexarm_identify::problem::OeProblem::new(
                &nominal,
                &fit.params,
                &free,
                &data.runs,
                settings.method,
            )
            .map_or_else(|_| Vec::new(), |p| p.residuals_at(&fit.params));
            let (c, n) = (0.5 * r.iter().map(|v| v * v).sum::<f64>(), r.len());
            let open = flexarm_identify::fit::open_loop_noise_ratio(
                &nominal,
                &data,
                &free,
                settings.method,
                &fit.params,
            )
            .unwrap_or(f64::NAN);
            let open_t = flexarm_identify::fit::open_loop_noise_ratio(
                &nominal,
                &data,
                &free,
                settings.method,
                &common::truth_params(&nominal, &truth),
            )
            .unwrap_or(f64::NAN);
            print!(
                " common {c:.0} ({:.2} of n/2, open loop {open:.2}, at the truth {open_t:.2}) |",
                2.0 * c / n.max(1) as f64
            );
        }
        for e in &fit.estimates {
            let Some(&t) = truth.params.get(&e.name) else {
                continue;
            };
            let err = error(&e.name, e.value, t, ts);
            let inside = e.interval_95.map(|(a, b)| a <= t && t <= b);
            print!(
                " {}={:+.2}{}{}",
                e.name,
                if e.name == "actuation_delay_s" {
                    err
                } else {
                    100.0 * err
                },
                if e.name == "actuation_delay_s" {
                    "smp"
                } else {
                    "%"
                },
                match inside {
                    Some(true) => "",
                    Some(false) => "(out)",
                    None => "(n/i)",
                }
            );
            let s = per.entry(e.name.clone()).or_default();
            s.n += 1;
            s.ok += (err.abs() <= tolerance(&e.name)) as usize;
            s.covered += inside.unwrap_or(false) as usize;
            s.errors.push(err.abs());
            if let Some((a, b)) = e.interval_95 {
                s.widths.push(if e.name == "actuation_delay_s" {
                    (b - a) / ts
                } else {
                    (b - a) / t
                });
            }
        }
        println!();
        for n in fit.notes.iter().filter(|n| n.starts_with("regrid")) {
            println!("    {n}");
        }
        if args.iter().any(|a| a == "--z") {
            // Where the truth sits in the interval: its distance from the estimate over the
            // interval's half on that side (log coordinates for positive parameters); beyond
            // ±1 is outside.
            print!("    z:");
            for e in &fit.estimates {
                let Some(&t) = truth.params.get(&e.name) else {
                    continue;
                };
                if let Some((a, b)) = e.interval_95 {
                    let log = e.value > 0.0 && a > 0.0 && t > 0.0;
                    let f = |u: f64| if log { u.ln() } else { u };
                    let (v, t, a, b) = (f(e.value), f(t), f(a), f(b));
                    let z = if t >= v {
                        (t - v) / (b - v)
                    } else {
                        (t - v) / (v - a)
                    };
                    print!(" {}={z:+.2}", e.name);
                }
            }
            println!();
        }
        for c in &fit.correlated {
            println!("    correlated: {} ~ {} r = {:+.3}", c.a, c.b, c.r);
            *pairs.entry(format!("{} ~ {}", c.a, c.b)).or_default() += 1;
        }
        if args.iter().any(|a| a == "--notes") {
            for n in &fit.notes {
                println!("    {n}");
            }
            let tp: Vec<String> = fit
                .estimates
                .iter()
                .map(|e| {
                    let t = truth.params.get(&e.name).copied().unwrap_or(f64::NAN);
                    format!("{}={t:.5e}", e.name)
                })
                .collect();
            println!("    truth: {}", tp.join(" "));
        }
    }
    println!(
        "\n{seeds} seeds ({fails} failed), method {}, effects {effects}",
        method.as_str()
    );
    println!(
        "{:<26} {:>10} {:>10} {:>10} {:>10} {:>11} {:>12}",
        "parameter", "tolerance", "median", "max", "within", "coverage95", "median_width"
    );
    for (name, mut s) in per {
        let delay = name == "actuation_delay_s";
        let (unit, scale) = if delay { ("smp", 1.0) } else { ("%", 100.0) };
        let tol = tolerance(&name);
        let max = s.errors.iter().cloned().fold(0.0, f64::max);
        println!(
            "{name:<26} {:>9.2}{unit} {:>9.3}{unit} {:>9.3}{unit} {:>5}/{:<4} {:>6}/{:<4} {:>10.3}{unit}",
            scale * tol,
            scale * median(&mut s.errors),
            scale * max,
            s.ok,
            s.n,
            s.covered,
            s.n,
            scale * median(&mut s.widths)
        );
    }
    if !pairs.is_empty() {
        println!("\nstrongly correlated estimates (|r| >= 0.95), seeds:");
        for (p, n) in &pairs {
            println!("  {p}: {n}");
        }
    }
    let n_fit = times.len();
    let med_t = median(&mut times);
    println!(
        "\nevery estimate within its tolerance: {all_ok}/{n_fit} seeds; fit time median \
         {med_t:.2} s, max {:.2} s",
        times.last().copied().unwrap_or(f64::NAN)
    );
    println!(
        "\n{sims} run simulations in {sim_s:.1} s ({:.1}/s), {:.0} % of {total_s:.1} s fitting",
        sims as f64 / sim_s.max(1e-9),
        100.0 * sim_s / total_s.max(1e-9)
    );
}

fn args_notes() -> bool {
    std::env::args().any(|a| a == "--notes")
}

/// 25-start robustness on one campaign: every free parameter of the nominal model scaled by
/// a factor drawn uniformly in [0.5, 1.5] (within its bounds), then the full procedure.
fn robustness(rig: &Rig, effects: &str, seed: u64, starts: usize, settings: &FitSettings) {
    let (data, truth) = common::campaign(&common::rig_of_seed(seed), effects, seed);
    let nominal = common::nominal(rig, effects);
    let free = flexarm_identify::fit::default_free(&nominal.params());
    let mut rng = Rng::new(0x5747 ^ seed);
    let mut results = Vec::new();
    for i in 0..starts {
        // Every free parameter ×0.5–1.5, static kept above Coulomb.
        let start =
            flexarm_identify::fit::perturbed_start(&nominal, &free, &mut || rng.range(0.5, 1.5))
                .unwrap();
        // The whole procedure (data-driven estimates, staged grids, LM) from a perturbed
        // nominal model: what a user with a wrong rig description would get.
        let st = settings.clone();
        let sp = start.params();
        let start_of = |n: &str| sp.get(n).map_or(f64::NAN, |v| v / truth.params[n]);
        match fit_campaign(&start, &data, &st) {
            Ok(f) => {
                println!(
                    "start {i:>2}: {:?} cost {:.1} {:.1}s (start ×truth: mode1 {:.2}, mode2 {:.2}, \
                     stiffness {:.2})",
                    f.status,
                    f.cost[2],
                    f.elapsed_s,
                    start_of("mode1_hz"),
                    start_of("mode2_hz"),
                    start_of("sensor_stiffness_n_per_m")
                );
                if args_notes() {
                    for n in &f.notes {
                        println!("    {n}");
                    }
                }
                results.push(Some(f));
            }
            Err(e) => {
                println!("start {i:>2}: error {e}");
                results.push(None);
            }
        }
    }
    // The optima compared on one weighting (`fit::common_cost`).
    let common_cost = |f: &flexarm_identify::fit::FitResult| -> f64 {
        flexarm_identify::fit::common_cost(&nominal, &data, &free, settings.method, &f.params)
    };
    let costs: Vec<Option<f64>> = results
        .iter()
        .map(|r| r.as_ref().map(common_cost))
        .collect();
    let best = costs
        .iter()
        .flatten()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let ts = data.runs.first().map(|r| r.sample_period_s).unwrap_or(1e-3);
    let mut all_within = 0;
    for (i, (r, c)) in results.iter().zip(&costs).enumerate() {
        if let (Some(f), Some(c)) = (r, c) {
            let off: Vec<String> = free
                .iter()
                .filter_map(|n| {
                    let e = error(n, f.params.get(n)?, truth.params[n], ts);
                    (e.abs() > tolerance(n)).then(|| format!("{n} {e:+.3}"))
                })
                .collect();
            all_within += off.is_empty() as usize;
            println!(
                "start {i:>2}: common-weight cost {c:.1} ({:+.2} % of the best){}",
                100.0 * (c / best - 1.0),
                if off.is_empty() {
                    String::new()
                } else {
                    format!("; outside tolerance: {}", off.join(", "))
                }
            );
        }
    }
    let same: Vec<_> = results
        .iter()
        .zip(&costs)
        .filter_map(|(r, c)| match (r, c) {
            (Some(f), Some(c)) if *c <= best * 1.01 => Some(f),
            _ => None,
        })
        .collect();
    let failed = results.iter().filter(|r| r.is_none()).count();
    let elsewhere = results.iter().flatten().count() - same.len();
    println!(
        "\nseed {seed}, {starts} starts: {} at the best optimum (common-weight cost {best:.1}, within 1 %), \
         {elsewhere} stopped elsewhere, {failed} diverged/failed; {all_within} with every estimate \
         within the issue-5 tolerance",
        same.len()
    );
    println!(
        "{:<26} {:>14} {:>14} {:>14}",
        "parameter", "truth", "mean", "rel_spread"
    );
    for name in &free {
        let v: Vec<f64> = same.iter().filter_map(|f| f.params.get(name)).collect();
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        let sd =
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64).sqrt();
        println!(
            "{name:<26} {:>14.6e} {:>14.6e} {:>13.4}%",
            truth.params[name],
            m,
            100.0 * sd / m.abs()
        );
    }
}
