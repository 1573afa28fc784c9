//! `flexarm identify CAMPAIGN --rig paper [--effects ..] [--free ..] [--method ..] --json
//! [--params-out FIT.json] [--report DIR]` (cli.md): output-error fit of the model with exactly
//! the named effects to every run of a campaign.
//!
//! `--report DIR` writes, whole or not at all, SVG figures (measured against fitted signals per
//! run with the residual under each, residual autocorrelation and input–residual
//! cross-correlation with 99 % bounds, the free-motion spectrum with the fitted modes marked)
//! and an index (`index.md`, `index.html`) with the parameter table, the quality criteria and
//! the residual tests. The figures are views of the fit result (see [`crate::figures`]).

use super::{load_model, print_json, Modes};
use anyhow::{bail, Context, Result};
use flexarm_identify::campaign::FitData;
use flexarm_identify::fit::{
    check_start_bounds, fit_campaign, is_bound_warning, FitSettings, FrictionGrid,
};
use flexarm_identify::horizon::{horizon_fits, DEFAULT_HORIZONS_S};
use flexarm_identify::paramfile::ParamFile;
use flexarm_identify::problem::Method;
use flexarm_identify::shooting::ShootingSettings;
use flexarm_simulate::{Effects, Rig};
use serde_json::json;
use std::path::PathBuf;

use crate::figures::ReportDir;

/// `--method`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    /// Plant driven by the logged `tau_cmd`.
    Direct,
    /// The run's controller replayed with the plant, from the reference.
    ClosedLoop,
}

/// `--friction-grid`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FrictionGridArg {
    /// Coulomb × viscous friction on one grid on the staged start's first pass.
    Joint,
    /// Coulomb, then viscous friction, one at a time (the start before 2026-12-24).
    Coordinate,
}

/// Arguments of `flexarm identify`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A folder of runs, or run files.
    #[arg(required = true)]
    pub campaign: Vec<PathBuf>,
    /// Built-in rig (`paper`, `rigid`) or a TOML rig file.
    #[arg(long, default_value = "paper")]
    pub rig: String,
    /// Modal data: the rig's table or solved from Eq. 2.
    #[arg(long, value_enum)]
    pub modes: Option<Modes>,
    /// The effects of the fitted model, `E1[:k=v],..` (none: the locked-contact baseline).
    #[arg(long)]
    pub effects: Option<String>,
    /// Parameters to move, comma-separated (default: modes, damping, friction, sensor
    /// stiffness, delay, filter cut-off of the effects that are on). Names written `+NAME`
    /// are moved beside the default ones (`--free +hub_inertia_kg_m2`: the hub inertia too,
    /// and with it the mode shapes; docs/foreign-sweeps.md).
    #[arg(long, value_delimiter = ',')]
    pub free: Option<Vec<String>>,
    /// How closed-loop runs are driven.
    #[arg(long, value_enum, default_value = "closed-loop")]
    pub method: MethodArg,
    /// Nelder–Mead iterations before Levenberg–Marquardt (0: none).
    #[arg(long, default_value_t = 40)]
    pub nelder_mead_iters: u64,
    /// Levenberg–Marquardt iterations.
    #[arg(long, default_value_t = 40)]
    pub lm_iters: u64,
    /// Run the whole fit from N starts (the rig's model, then N − 1 with every free
    /// parameter scaled by a factor in [0.5, 1.5]; on the rigid rig the data-driven start is
    /// scaled instead) and keep the optimum of lowest cost on common noise weights. About N
    /// times slower; recovers fits that land in a wrong basin.
    #[arg(long, default_value_t = 1)]
    pub starts: u64,
    /// With the closed-loop replay: also fit with the direct replay (the plant driven by the
    /// logged torque), refine that optimum closed-loop, and keep it when its cost on the
    /// data's noise levels is lower. It runs a second whole fit and a closed-loop LM, so it
    /// takes twice as long or more; it recovers fits whose replayed loops limit-cycle or go
    /// unstable while the start is still far off.
    #[arg(long)]
    pub direct_start: bool,
    /// With one start: when LM ends stalled within two iterations of the staged start (no
    /// step it tried lowered the cost), fit again from N further starts drawn as `--starts`
    /// draws them and keep the lowest cost on common noise weights (0: never).
    #[arg(long, default_value_t = 3)]
    pub stall_restarts: u64,
    /// With the closed-loop replay: report each parameter's 95 % interval as the closed-loop
    /// fit gives it alone. By default the optimum is refined with the direct replay too and
    /// each interval widened to hold that refinement's (`docs/intervals.md`): the
    /// closed-loop replay of stick-slip force loops carries an error the residuals cannot
    /// show.
    #[arg(long)]
    pub no_direct_intervals: bool,
    /// Keep the static friction level where LM leaves it, and its 95 % interval as the
    /// Jacobian gives it. By default the level is stepped by whole counts of the rig's
    /// torque quantiser (Coulomb and viscous friction refitted at each) while that lowers
    /// the cost, and its interval widened to the levels the open-loop runs cannot tell
    /// apart: a breakaway happens only when a whole count exceeds the level.
    #[arg(long)]
    pub no_breakaway_search: bool,
    /// Keep Coulomb and viscous friction where LM leaves them. By default the cost is probed
    /// with the Coulomb level moved by up to ±0.5 % along the Coulomb–viscous ridge and
    /// along its profile, and LM goes on from a probe of lower cost: along that ridge the
    /// cost of stick-slip runs has ledges LM stops on.
    #[arg(long)]
    pub no_ridge_search: bool,
    /// Keep the fit where LM leaves the static friction level. By default LM runs once more
    /// with it held where the searches left it, and its end point is kept when it costs
    /// less: the cost is a staircase in the level, and LM can stop on a step's edge with the
    /// other parameters short of their optimum (not with per-direction levels).
    #[arg(long)]
    pub no_static_hold: bool,
    /// How the staged start grids Coulomb and viscous friction on the free-motion runs
    /// (they trade against each other on a torque ramp's slide).
    #[arg(long, value_enum, default_value_t = FrictionGridArg::Joint)]
    pub friction_grid: FrictionGridArg,
    /// When the runs replayed open loop (torque ramps, steps) cost more than RATIO times
    /// half their sample count on the data's noise levels, fit again with the other
    /// `--friction-grid` and keep the lower cost (0: never). Up to twice as slow; a correct
    /// fit's ratio can exceed 2 (`identify/README.md`).
    #[arg(long, value_name = "RATIO", default_value_t = 0.0)]
    pub regrid: f64,
    /// Before the final free-run LM, fit the multiple-shooting cost over windows that grow
    /// (docs/shooting.md): for starts far from the data (modes tens of per cent off).
    #[arg(long)]
    pub shooting: bool,
    /// With `--shooting`: the first window in s (default: three periods of the highest
    /// resonance measured in the runs, at least 40 samples).
    #[arg(long, value_name = "S", requires = "shooting")]
    pub shooting_window_s: Option<f64>,
    /// Write the fitted parameter file (JSON) here.
    #[arg(long)]
    pub params_out: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Also score the fitted model k-step-ahead (20 ms and 100 ms) on the fitted runs
    /// (`--json` key `horizons`; docs/horizon-scores.md). Off by default: with friction or
    /// separation in the model it costs several times the fit.
    #[arg(long)]
    pub horizons: bool,
    /// Write a report folder (SVG figures, index.md, index.html) here, whole or not at all.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Runs held out of the fit (files or folders): the fitted model, and the fit's start,
    /// replayed on them (the same method), their fit % reported per run (`--json` key
    /// `validation`) and, with `--report`, drawn measured against start and fitted.
    #[arg(long, value_name = "RUN", num_args = 1..)]
    pub validate: Vec<PathBuf>,
}

/// The fit's start: the fitted parameter set with every free parameter back at the value the
/// fit started from.
fn start_params(fit: &flexarm_identify::fit::FitResult) -> flexarm_simulate::ParamSet {
    let mut p = fit.params.clone();
    for e in &fit.estimates {
        if e.initial.is_finite() {
            // A start outside the final bounds (they follow the data start) is left out.
            let _ = p.set(&e.name, e.initial);
        }
    }
    p
}

/// One held-out run's fit, at the fit's start and at its end.
#[derive(Debug, serde::Serialize)]
struct Validation {
    run_id: String,
    experiment: String,
    signal: String,
    fit_percent_start: f64,
    fit_percent: f64,
}

/// The fitted and the start model replayed on the held-out runs, per (run, signal) block.
fn validate(
    start: &flexarm_simulate::ArmModel,
    fitted: &flexarm_simulate::ArmModel,
    data: &FitData,
    method: Method,
) -> Result<Vec<Validation>> {
    use flexarm_identify::diagnose::evaluate;
    let after = evaluate(fitted, &data.runs, method).context("replaying the fitted model")?;
    let before = evaluate(start, &data.runs, method).context("replaying the start")?;
    Ok(after
        .iter()
        .map(|b| Validation {
            run_id: b.run_id.clone(),
            experiment: data
                .runs
                .iter()
                .find(|r| r.run_id == b.run_id)
                .map_or(String::new(), |r| r.experiment.clone()),
            signal: b.signal.clone(),
            fit_percent_start: before
                .iter()
                .find(|a| a.run_id == b.run_id && a.signal == b.signal)
                .map_or(f64::NAN, |a| a.fit_percent),
            fit_percent: b.fit_percent,
        })
        .collect())
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let (rig, model) = load_model(&args.rig, args.modes, None)?;
    let modes = match (args.modes, rig.modal_table.is_some()) {
        (Some(Modes::Table), _) | (None, true) => "table",
        _ => "solve",
    };
    let model = match &args.effects {
        Some(spec) => {
            let e = Effects::parse(
                spec,
                model.n_modes(),
                model.rig_filter_hz,
                model.rig_torque_limit_nm,
            )
            .context("parsing --effects")?;
            model.with_effects(&rig, e).context("applying --effects")?
        }
        None => model,
    };
    // The rig file's `[params.NAME] start`s (effects are on by now), then every start within
    // its bounds: a start beyond a stated bound is refused here, naming both.
    let model = model
        .with_stated_starts()
        .with_context(|| format!("applying the [params] starts of rig `{}`", args.rig))?;
    check_start_bounds(&model.params(), &|name| {
        start_origin(&rig, &args.rig, args.effects.as_deref(), name)
    })
    .with_context(|| format!("rig `{}`", args.rig))?;
    if let Some(dir) = &args.report {
        // Fail before the fit, not after it.
        ReportDir::check_target(dir).context("--report")?;
    }
    // Runs that name no controller are replayed with the rig file's `[controller]`.
    let rig_loop = rig.controller.as_ref().map(|c| c.metadata());
    // The held-out runs are read (and refused) before the fit.
    let held_out = if args.validate.is_empty() {
        None
    } else {
        Some(FitData::load_with(&args.validate, rig_loop.as_deref()).context("--validate")?)
    };
    // Force loops that diverged are fitted up to the onset (`FitData::cut_divergent`).
    let (mut data, cut) = FitData::load_with(&args.campaign, rig_loop.as_deref())?.cut_divergent();
    data.notes.extend(cut);
    if data.runs.is_empty() {
        bail!("every run's force loop diverged at once: nothing to fit");
    }
    let settings = FitSettings {
        free: super::free_list::free_list(args.free.as_deref(), &model.params())?,
        method: match args.method {
            MethodArg::Direct => Method::Direct,
            MethodArg::ClosedLoop => Method::ClosedLoop,
        },
        nelder_mead_iters: args.nelder_mead_iters,
        lm_iters: args.lm_iters,
        initial_estimates: true,
        starts: args.starts,
        direct_start: args.direct_start,
        stall_restarts: args.stall_restarts,
        direct_intervals: !args.no_direct_intervals,
        breakaway_search: !args.no_breakaway_search,
        ridge_search: !args.no_ridge_search,
        static_hold: !args.no_static_hold,
        friction_grid: match args.friction_grid {
            FrictionGridArg::Joint => FrictionGrid::Joint,
            FrictionGridArg::Coordinate => FrictionGrid::Coordinate,
        },
        regrid_above: args.regrid,
        shooting: args.shooting.then(|| ShootingSettings {
            window_s: args.shooting_window_s,
            ..ShootingSettings::default()
        }),
        ..FitSettings::default()
    };
    if let Some(sh) = &settings.shooting {
        sh.validate().context("--shooting-window-s")?;
    }
    if !(settings.regrid_above.is_finite() && settings.regrid_above >= 0.0) {
        bail!("--regrid must be a finite ratio ≥ 0 (0: never)");
    }
    if settings.lm_iters == 0 {
        bail!("--lm-iters must be > 0");
    }
    if settings.starts == 0 {
        bail!("--starts must be > 0");
    }
    let fit = fit_campaign(&model, &data, &settings)?;
    let status = serde_json::to_value(fit.status)?;
    let validation = match &held_out {
        Some(h) => {
            let fitted = model.with_params(&fit.params)?;
            let start = model.with_params(&start_params(&fit))?;
            Some(validate(&start, &fitted, h, settings.method)?)
        }
        None => None,
    };
    let mean = |v: &[Validation], f: fn(&Validation) -> f64| {
        v.iter().map(f).sum::<f64>() / v.len().max(1) as f64
    };
    if let Some(out) = &args.params_out {
        let files = data.files();
        let pf = ParamFile::from_fit(&args.rig, modes, &model, &fit, &settings, &files)?;
        pf.write(out)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    let report_files = match &args.report {
        Some(dir) => {
            let rep = report::build(&args, &model, &data, &settings, &fit, held_out.as_ref())
                .context("building the --report figures")?;
            rep.write(dir).context("--report")?;
            Some(
                rep.names()
                    .iter()
                    .map(|s| s.to_string())
                    .collect::<Vec<_>>(),
            )
        }
        None => None,
    };
    let warnings: Vec<&String> = fit.notes.iter().filter(|n| is_bound_warning(n)).collect();
    // The bounds each free parameter was fitted within, and where they came from.
    let bounds: std::collections::BTreeMap<&str, serde_json::Value> = fit
        .estimates
        .iter()
        .filter_map(|e| {
            let q = fit.params.param(&e.name)?;
            Some((
                e.name.as_str(),
                json!({
                    "lower": q.lower,
                    "upper": q.upper,
                    "lower_from": q.bound_origin(true),
                    "upper_from": q.bound_origin(false),
                }),
            ))
        })
        .collect();
    // With --horizons, the k-step-ahead fit % of the fitted model on the fitted runs
    // (docs/horizon-scores.md): the free-run fit % of a loop that cycles or diverges is about
    // 0 for any model. A model the scores cannot simulate gets none (an empty list).
    let horizons: Vec<serde_json::Value> = (args.json && args.horizons)
        .then(|| model.with_params(&fit.params).ok())
        .flatten()
        .and_then(|m| horizon_fits(&m, &data.runs, settings.method, &DEFAULT_HORIZONS_S, None).ok())
        .unwrap_or_default()
        .iter()
        .map(|h| json!({"horizon_s": h.horizon_s, "fit_percent": h.fit_percent, "runs": h.blocks}))
        .collect();
    if args.json {
        let mut out = json!({
            "status": status,
            "horizons": horizons,
            "fit_percent": fit.fit_percent,
            "nrmse": fit.nrmse,
            "params": fit.params_map(),
            "intervals_95": fit.intervals_map(),
            "non_identifiable": fit.non_identifiable,
            "correlated": fit.correlated,
            "method": settings.method.as_str(),
            "aic": fit.criteria.aic,
            "bic": fit.criteria.bic,
            "fpe": fit.criteria.fpe,
            "n_residuals": fit.criteria.n,
            "n_params": fit.criteria.k,
            "runs": fit.blocks,
            "initial": fit.estimates.iter().map(|e| (e.name.clone(), e.initial)).collect::<std::collections::BTreeMap<_, _>>(),
            "notes": fit.notes.iter().chain(&data.notes).collect::<Vec<_>>(),
            "warnings": warnings,
            "bounds": bounds,
            "start": fit.start,
            "simulations": fit.simulations,
            "elapsed_s": fit.elapsed_s,
            "report": args.report.as_ref().map(|d| json!({
                "dir": d.display().to_string(),
                "files": report_files,
            })),
        });
        // Only with --validate: the output without it keeps its keys.
        if let (Some(v), Some(obj)) = (&validation, out.as_object_mut()) {
            obj.insert(
                "validation".into(),
                json!({
                    "fit_percent": mean(v, |b| b.fit_percent),
                    "fit_percent_start": mean(v, |b| b.fit_percent_start),
                    "runs": v,
                }),
            );
        }
        // Only with --shooting: the output without it keeps its keys.
        if let (Some(sh), Some(obj)) = (&fit.shooting, out.as_object_mut()) {
            obj.insert(
                "shooting".into(),
                json!({
                    "window_s": sh.window.window_s,
                    "window_source": sh.window.source,
                    // NaN (no resonance measured, or a window given) is written `null`.
                    "lowest_hz": sh.window.lowest_hz,
                    "highest_hz": sh.window.highest_hz,
                    "stages": sh.stages,
                    "free_run_cost_before": sh.free_run_cost_before,
                    "free_run_cost_after": sh.free_run_cost_after,
                    "accepted": sh.accepted,
                    "elapsed_s": sh.elapsed_s,
                }),
            );
        }
        return print_json(&out);
    }
    println!(
        "{} runs, status {}, fit {:.1} %, {} simulations in {:.2} s",
        data.runs.len(),
        status.as_str().unwrap_or("?"),
        fit.fit_percent,
        fit.simulations,
        fit.elapsed_s
    );
    if let Some(d) = &args.report {
        println!("  report: {}", d.join("index.html").display());
    }
    if let Some(v) = &validation {
        println!(
            "held out (--validate): {} blocks, fit {:.1} % (at the start {:.1} %)",
            v.len(),
            mean(v, |b| b.fit_percent),
            mean(v, |b| b.fit_percent_start)
        );
        for b in v {
            println!(
                "  {:<26} {:<10} {:>7.1} %  (start {:.1} %)",
                b.run_id, b.signal, b.fit_percent, b.fit_percent_start
            );
        }
    }
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    for e in &fit.estimates {
        match e.interval_95 {
            Some((a, b)) => println!(
                "  {:<26} {:>12.6} {}  [{a:.6}, {b:.6}]",
                e.name, e.value, e.unit
            ),
            None => println!(
                "  {:<26} {:>12.6} {}  (not identifiable)",
                e.name, e.value, e.unit
            ),
        }
    }
    Ok(())
}

/// Where the start of parameter `name` came from, for the error of a start beyond a bound:
/// the rig file's `[params]` table, the rig's own key, or `--effects`.
fn start_origin(rig: &Rig, rig_arg: &str, effects: Option<&str>, name: &str) -> String {
    if let Some(s) = rig.params.get(name).filter(|s| s.start.is_some()) {
        return format!("stated in {}", s.origin);
    }
    match name {
        "joint_inertia_kg_m2" | "hub_inertia_kg_m2" => {
            format!("hub_inertia_kg_m2 of rig `{rig_arg}`")
        }
        "torque_limit_nm" | "sensor_stiffness_n_per_m" | "sensor_mass_kg" => {
            format!("rig `{rig_arg}`")
        }
        n if n.starts_with("mode") && n.ends_with("_hz") => format!("rig `{rig_arg}`"),
        "torque_offset_nm" => "zero, the model's default".into(),
        _ => match effects {
            Some(e) => format!("--effects {e}, or the effect's default value"),
            None => "the model's default".into(),
        },
    }
}

/// The `--report` folder: figures and index built from the fit result.
mod report {
    use super::Args;
    use crate::figures::{
        self, correlation_figure, file_stem, html_page, signals_figure, spectrum_figure,
        CorrelationPanel, ModeMark, ReportDir, SignalPair, SpectrumCurve, Table,
    };
    use crate::svg::{escape, fmt_num};
    use anyhow::{Context, Result};
    use flexarm_identify::campaign::FitData;
    use flexarm_identify::fit::{FitResult, FitSettings};
    use flexarm_identify::problem::{OeProblem, Signal};
    use flexarm_identify::spectral::{frf_h1, WelchConfig};
    use flexarm_identify::stats::{autocorrelation_test, cross_correlation_test};
    use flexarm_simulate::ArmModel;
    use std::fmt::Write as _;

    /// A signal name, its measured samples (if logged) and the model's.
    type Candidate<'a> = (&'static str, Option<&'a Vec<f64>>, &'a Vec<f64>);

    /// Residual tests of one block, as the report shows them.
    struct BlockTests {
        run_id: String,
        signal: &'static str,
        sigma: f64,
        fit_percent: f64,
        nrmse: f64,
        lags: usize,
        white_p: Option<f64>,
        white: bool,
        input_p: Option<f64>,
        independent: bool,
        feedback_p: Option<f64>,
    }

    fn unit_of(signal: &str) -> &'static str {
        match signal {
            "theta" => "rad",
            "theta_dot" => "rad/s",
            "force" => "N",
            _ => "",
        }
    }

    /// Seven significant digits, positional where that stays short.
    fn num(v: f64) -> String {
        let a = v.abs();
        if !v.is_finite() || v == 0.0 {
            return format!("{v}");
        }
        if (1e-3..1e6).contains(&a) {
            let decimals = (6 - a.log10().floor() as i32).clamp(0, 9) as usize;
            format!("{v:.decimals$}")
        } else {
            format!("{v:.6e}")
        }
    }

    fn p_text(p: Option<f64>) -> String {
        p.map_or("-".into(), |p| format!("{p:.3}"))
    }

    /// The free-motion natural frequencies (Hz) of a model, flexible modes only.
    pub(super) fn free_mode_hz(model: &ArmModel) -> Vec<f64> {
        let (m, k) = model.free_matrices();
        ArmModel::natural_hz(&m, &k)
            .unwrap_or_default()
            .into_iter()
            .filter(|h| *h > 1e-6)
            .collect()
    }

    /// Builds every figure and the index (nothing is written here).
    pub(super) fn build(
        args: &Args,
        model: &ArmModel,
        data: &FitData,
        settings: &FitSettings,
        fit: &FitResult,
        held_out: Option<&FitData>,
    ) -> Result<ReportDir> {
        let mut rep = ReportDir::new();
        let free: Vec<String> = fit.estimates.iter().map(|e| e.name.clone()).collect();
        let problem = OeProblem::new(model, &fit.params, &free, &data.runs, settings.method)
            .context("setting up the fitted model for the figures")?;
        let fitted_model = model
            .with_params(&fit.params)
            .context("building the fitted model")?;
        let modes_hz = free_mode_hz(&fitted_model);
        let mut figures_list: Vec<(String, String)> = Vec::new();
        let mut tests: Vec<BlockTests> = Vec::new();
        let mut spectrum_notes: Vec<String> = Vec::new();
        let mut used_stems: Vec<String> = Vec::new();
        for (k, run) in data.runs.iter().enumerate() {
            let mut stem = file_stem(&run.run_id);
            while used_stems.contains(&stem) {
                stem.push('_');
            }
            used_stems.push(stem.clone());
            let trace = problem.simulate(&fit.params, k);
            let blocks: Vec<_> = problem.blocks().iter().filter(|b| b.run == k).collect();
            let block_fit = |sig: &str| {
                fit.blocks
                    .iter()
                    .find(|b| b.run_id == run.run_id && b.signal == sig)
            };
            let driven = if run.replays_own_loop() {
                match settings.method {
                    flexarm_identify::problem::Method::ClosedLoop => {
                        "controller replayed from the reference"
                    }
                    flexarm_identify::problem::Method::Direct => "driven by the logged tau_cmd",
                }
            } else {
                "driven by the logged tau_cmd"
            };
            let subtitle = format!(
                "{} ({}), {} samples at {} Hz, model {driven}",
                run.experiment,
                run.meta("controller").unwrap_or("controller unknown"),
                run.len(),
                fmt_num(1.0 / run.sample_period_s)
            );
            let tr = match trace {
                Ok(t) => t,
                Err(e) => {
                    spectrum_notes.push(format!(
                        "{}: the fitted model could not be simulated ({e}); no figures",
                        run.run_id
                    ));
                    continue;
                }
            };
            // Measured against model, every logged signal the model produces.
            let mut pairs = Vec::new();
            let candidates: [Candidate<'_>; 3] = [
                ("theta", run.theta.as_ref(), &tr.theta),
                ("theta_dot", run.theta_dot.as_ref(), &tr.theta_dot),
                ("force", run.force.as_ref(), &tr.force),
            ];
            for (name, measured, sim) in candidates {
                let Some(y) = measured else { continue };
                if sim.len() != y.len() {
                    continue;
                }
                let in_fit = blocks.iter().any(|b| b.signal.as_str() == name);
                let note = match (in_fit, block_fit(name)) {
                    (true, Some(b)) => format!("fitted, fit {:.1} %", b.fit_percent),
                    (true, None) => "fitted".into(),
                    (false, _) => "not in the fit".into(),
                };
                pairs.push(SignalPair {
                    name: name.into(),
                    unit: unit_of(name).into(),
                    measured: y,
                    model: sim,
                    note: Some(note),
                });
            }
            if !pairs.is_empty() {
                let name = format!("signals-{stem}.svg");
                let fig = signals_figure(
                    &format!("{}: measured and fitted", run.run_id),
                    Some(subtitle.clone()),
                    run.sample_period_s,
                    &pairs,
                );
                rep.add(name.clone(), fig.to_svg());
                figures_list.push((
                    name,
                    format!(
                        "{}: measured against fitted signals, residual under each",
                        run.run_id
                    ),
                ));
            }
            // Residual tests of the fitted blocks.
            let mut panels = Vec::new();
            for b in &blocks {
                let y = problem.measured(b);
                let s = match b.signal {
                    Signal::Theta => &tr.theta,
                    Signal::Force => &tr.force,
                    Signal::ThetaDot => &tr.theta_dot,
                };
                if s.len() != y.len() {
                    continue;
                }
                let e: Vec<f64> = y.iter().zip(s).map(|(y, s)| (y - s) / b.sigma).collect();
                let lag = 25.min(e.len() / 4).max(1);
                let auto = autocorrelation_test(&e, lag).ok();
                let cross = cross_correlation_test(&run.tau_cmd, &e, lag).ok();
                let bf = block_fit(b.signal.as_str());
                tests.push(BlockTests {
                    run_id: run.run_id.clone(),
                    signal: b.signal.as_str(),
                    sigma: b.sigma,
                    fit_percent: bf.map_or(f64::NAN, |b| b.fit_percent),
                    nrmse: bf.map_or(f64::NAN, |b| b.nrmse),
                    lags: lag,
                    white_p: auto.as_ref().map(|t| t.p_value),
                    white: bf.is_some_and(|b| b.white),
                    input_p: cross.as_ref().map(|t| t.positive.p_value),
                    independent: bf.is_some_and(|b| b.independent_of_input),
                    feedback_p: cross.as_ref().map(|t| t.negative.p_value),
                });
                let sig = b.signal.as_str();
                if let Some(t) = &auto {
                    panels.push(CorrelationPanel::autocorrelation(
                        format!("autocorr ε {sig}"),
                        t,
                    ));
                }
                if let Some(t) = &cross {
                    panels.push(CorrelationPanel::cross_correlation(
                        format!("tau_cmd × ε {sig}"),
                        t,
                    ));
                }
            }
            if !panels.is_empty() {
                let name = format!("residuals-{stem}.svg");
                let fig = correlation_figure(
                    &format!("{}: residual tests", run.run_id),
                    Some(format!(
                        "weighted residuals ε = (measured − model)/σ, 99 % bounds dashed; {}, {}",
                        run.experiment,
                        settings.method.as_str()
                    )),
                    &panels,
                );
                rep.add(name.clone(), fig.to_svg());
                figures_list.push((
                    name,
                    format!(
                        "{}: residual autocorrelation and input–residual cross-correlation",
                        run.run_id
                    ),
                ));
            }
            // Spectrum of the free-motion runs: tau_cmd → theta_dot, measured and model.
            if run.experiment == "free_random" {
                let (Some(thd), false) = (&run.theta_dot, tr.theta_dot.len() != run.len()) else {
                    spectrum_notes.push(format!("{}: no theta_dot, no spectrum", run.run_id));
                    continue;
                };
                let fs = 1.0 / run.sample_period_s;
                let cfg = match WelchConfig::for_record(run.len(), 8) {
                    Ok(c) => c,
                    Err(e) => {
                        spectrum_notes.push(format!("{}: no spectrum ({e})", run.run_id));
                        continue;
                    }
                };
                let measured = frf_h1(&run.tau_cmd, thd, fs, &cfg);
                let sim = frf_h1(&run.tau_cmd, &tr.theta_dot, fs, &cfg);
                let (Ok(measured), Ok(sim)) = (measured, sim) else {
                    spectrum_notes.push(format!("{}: spectrum failed", run.run_id));
                    continue;
                };
                let mut curves = vec![SpectrumCurve::from_frf(
                    "measured (H1)",
                    &measured,
                    figures::MEASURED,
                )];
                let mut mc = SpectrumCurve::from_frf("fitted model", &sim, figures::MODEL);
                mc.coherence = None;
                mc.dashed = true;
                curves.push(mc);
                let marks: Vec<ModeMark> = modes_hz
                    .iter()
                    .enumerate()
                    .map(|(i, hz)| {
                        let modal = fit.params.get(&format!("mode{}_hz", i + 1));
                        ModeMark {
                            hz: *hz,
                            label: match modal {
                                Some(m) => format!(
                                    "mode {}: {hz:.2} Hz free (mode{}_hz = {m:.2})",
                                    i + 1,
                                    i + 1
                                ),
                                None => format!("mode {}: {hz:.2} Hz", i + 1),
                            },
                        }
                    })
                    .collect();
                let res = fs / cfg.segment_len() as f64;
                let top = modes_hz.iter().copied().fold(0.0, f64::max);
                let hi = if top > 0.0 {
                    (3.0 * top).min(0.45 * fs)
                } else {
                    0.45 * fs
                };
                let name = format!("spectrum-{stem}.svg");
                let fig = spectrum_figure(
                    &format!("{}: tau_cmd → theta_dot, fitted modes marked", run.run_id),
                    Some(format!(
                        "Welch, {}-sample Hann segments × {}, resolution {} Hz; H1 (the weak \
                         position loop leaves no logged reference: biased only where noise dominates)",
                        cfg.segment_len(),
                        measured.segments,
                        fmt_num(res)
                    )),
                    "|theta_dot / tau_cmd| [dB re 1 rad/s per N·m]",
                    &curves,
                    (2.0 * res, hi),
                    &marks,
                );
                rep.add(name.clone(), fig.to_svg());
                figures_list.push((
                    name,
                    format!(
                        "{}: free-motion frequency response, measured and fitted, modes marked",
                        run.run_id
                    ),
                ));
            }
        }
        if !data.runs.iter().any(|r| r.experiment == "free_random") {
            spectrum_notes.push("no free_random run: no spectrum figure".into());
        }
        if let Some(h) = held_out {
            held_out_figures(
                &mut rep,
                &mut figures_list,
                &mut used_stems,
                model,
                h,
                settings,
                fit,
            )?;
        }
        let (md, html) = index(
            args,
            model,
            data,
            settings,
            fit,
            &modes_hz,
            &tests,
            &figures_list,
            &spectrum_notes,
        );
        rep.add("index.md", md);
        rep.add("index.html", html);
        Ok(rep)
    }

    /// (signal, measured, at the start, fitted) of one held-out run.
    type HeldOutSignal<'a> = (&'a str, Option<&'a Vec<f64>>, &'a Vec<f64>, &'a Vec<f64>);

    /// Per held-out run (`--validate`): the measured signals against the fit's start and
    /// against the fitted model, one panel each.
    fn held_out_figures(
        rep: &mut ReportDir,
        figures_list: &mut Vec<(String, String)>,
        used_stems: &mut Vec<String>,
        model: &ArmModel,
        held_out: &FitData,
        settings: &FitSettings,
        fit: &FitResult,
    ) -> Result<()> {
        let free: Vec<String> = fit.estimates.iter().map(|e| e.name.clone()).collect();
        let start = super::start_params(fit);
        let problem = OeProblem::new(model, &fit.params, &free, &held_out.runs, settings.method)
            .context("setting up the held-out runs for the figures")?;
        let after = fit_percents(model, &fit.params, held_out, settings)?;
        let before = fit_percents(model, &start, held_out, settings)?;
        for (k, run) in held_out.runs.iter().enumerate() {
            let (Ok(t_start), Ok(t_fit)) = (
                problem.simulate(&start, k),
                problem.simulate(&fit.params, k),
            ) else {
                continue;
            };
            let mut stem = format!("held-out-{}", file_stem(&run.run_id));
            while used_stems.contains(&stem) {
                stem.push('_');
            }
            used_stems.push(stem.clone());
            let mut pairs = Vec::new();
            let signals: [HeldOutSignal<'_>; 3] = [
                ("theta", run.theta.as_ref(), &t_start.theta, &t_fit.theta),
                (
                    "theta_dot",
                    run.theta_dot.as_ref(),
                    &t_start.theta_dot,
                    &t_fit.theta_dot,
                ),
                ("force", run.force.as_ref(), &t_start.force, &t_fit.force),
            ];
            for (name, measured, s0, s1) in signals {
                let Some(y) = measured else { continue };
                if s0.len() != y.len() || s1.len() != y.len() {
                    continue;
                }
                let pct = |m: &[(String, String, f64)]| {
                    m.iter()
                        .find(|(r, s, _)| r == &run.run_id && s == name)
                        .map_or(String::new(), |(_, _, f)| format!(", fit {f:.1} %"))
                };
                pairs.push(SignalPair {
                    name: format!("{name} (start)"),
                    unit: unit_of(name).into(),
                    measured: y,
                    model: s0,
                    note: Some(format!("the fit's start{}", pct(&before))),
                });
                pairs.push(SignalPair {
                    name: format!("{name} (fitted)"),
                    unit: unit_of(name).into(),
                    measured: y,
                    model: s1,
                    note: Some(format!("fitted{}", pct(&after))),
                });
            }
            if pairs.is_empty() {
                continue;
            }
            let name = format!("{stem}.svg");
            let fig = signals_figure(
                &format!(
                    "{} (held out): measured, at the start and fitted",
                    run.run_id
                ),
                Some(format!(
                    "{}, {} samples, not in the fit; model {}",
                    run.experiment,
                    run.len(),
                    settings.method.as_str()
                )),
                run.sample_period_s,
                &pairs,
            );
            rep.add(name.clone(), fig.to_svg());
            figures_list.push((
                name,
                format!(
                    "{} (held out): measured against the fit's start and the fitted model",
                    run.run_id
                ),
            ));
        }
        Ok(())
    }

    /// (run, signal, fit %) of the model at `p` on `data`'s runs.
    fn fit_percents(
        model: &ArmModel,
        p: &flexarm_simulate::ParamSet,
        data: &FitData,
        settings: &FitSettings,
    ) -> Result<Vec<(String, String, f64)>> {
        let m = model.with_params(p)?;
        Ok(
            flexarm_identify::diagnose::evaluate(&m, &data.runs, settings.method)?
                .into_iter()
                .map(|b| (b.run_id, b.signal, b.fit_percent))
                .collect(),
        )
    }

    /// `index.md` and `index.html`: the same content.
    #[allow(clippy::too_many_arguments)]
    fn index(
        args: &Args,
        model: &ArmModel,
        data: &FitData,
        settings: &FitSettings,
        fit: &FitResult,
        modes_hz: &[f64],
        tests: &[BlockTests],
        figures_list: &[(String, String)],
        notes: &[String],
    ) -> (String, String) {
        let status = serde_json::to_value(fit.status)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_else(|| format!("{:?}", fit.status));
        let effects = model.effects.names().join(", ");
        let mut summary = Table::new(["quantity", "value"]);
        summary
            .row(["rig".to_string(), args.rig.clone()])
            .row([
                "effects".to_string(),
                if effects.is_empty() {
                    "none (locked-contact baseline)".into()
                } else {
                    effects
                },
            ])
            .row(["method".to_string(), settings.method.as_str().to_string()])
            .row(["runs".to_string(), data.runs.len().to_string()])
            .row(["status".to_string(), status])
            .row([
                "fit % (mean over run signals)".to_string(),
                format!("{:.2}", fit.fit_percent),
            ])
            .row(["NRMSE (mean)".to_string(), format!("{:.4}", fit.nrmse)])
            .row(["AIC".to_string(), format!("{:.1}", fit.criteria.aic)])
            .row(["BIC".to_string(), format!("{:.1}", fit.criteria.bic)])
            .row(["FPE".to_string(), format!("{:.5}", fit.criteria.fpe)])
            .row([
                "residuals n / free parameters k".to_string(),
                format!("{} / {}", fit.criteria.n, fit.criteria.k),
            ])
            .row([
                "cost ½‖r‖²: start, after Nelder–Mead, end".to_string(),
                format!(
                    "{:.4e}, {:.4e}, {:.4e}",
                    fit.cost[0], fit.cost[1], fit.cost[2]
                ),
            ])
            .row(["LM iterations".to_string(), fit.lm_iterations.to_string()])
            .row([
                "simulations (time simulating / total)".to_string(),
                format!(
                    "{} ({:.2} s / {:.2} s)",
                    fit.simulations, fit.simulate_s, fit.elapsed_s
                ),
            ]);
        if !modes_hz.is_empty() {
            summary.row([
                "free-motion natural frequencies of the fitted model".to_string(),
                modes_hz
                    .iter()
                    .map(|h| format!("{h:.2} Hz"))
                    .collect::<Vec<_>>()
                    .join(", "),
            ]);
        }
        let mut params = Table::new([
            "parameter",
            "value",
            "unit",
            "initial",
            "95 % low",
            "95 % high",
            "identifiable",
        ]);
        for e in &fit.estimates {
            let (lo, hi) = e
                .interval_95
                .map_or(("-".into(), "-".into()), |(a, b)| (num(a), num(b)));
            params.row([
                e.name.clone(),
                num(e.value),
                e.unit.clone(),
                num(e.initial),
                lo,
                hi,
                if e.identifiable {
                    "yes".into()
                } else {
                    "no".to_string()
                },
            ]);
        }
        let mut fixed = Table::new(["fixed parameter", "value", "unit"]);
        for p in fit
            .params
            .params
            .iter()
            .filter(|p| !fit.estimates.iter().any(|e| e.name == p.name))
        {
            fixed.row([p.name.clone(), num(p.value), p.unit.clone()]);
        }
        let mut resid = Table::new([
            "run",
            "signal",
            "σ",
            "fit %",
            "NRMSE",
            "lags",
            "whiteness p (Ljung–Box)",
            "white at 99 %",
            "input→residual p (lags ≥ 0)",
            "independent at 99 %",
            "feedback side p (lags < 0)",
        ]);
        for t in tests {
            resid.row([
                t.run_id.clone(),
                t.signal.to_string(),
                format!("{:.3e} {}", t.sigma, unit_of(t.signal)),
                format!("{:.2}", t.fit_percent),
                format!("{:.4}", t.nrmse),
                t.lags.to_string(),
                p_text(t.white_p),
                if t.white {
                    "yes".into()
                } else {
                    "no".to_string()
                },
                p_text(t.input_p),
                if t.independent {
                    "yes".into()
                } else {
                    "no".to_string()
                },
                p_text(t.feedback_p),
            ]);
        }
        let title = "flexarm identify report";
        let inputs: Vec<String> = data
            .runs
            .iter()
            .map(|r| format!("{} ({})", r.path.display(), r.experiment))
            .collect();
        let mut md = String::new();
        let _ = writeln!(md, "# {title}\n");
        let _ = writeln!(
            md,
            "Campaign: {}\n",
            args.campaign
                .iter()
                .map(|p| format!("`{}`", p.display()))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(md, "## Fit\n\n{}", summary.to_markdown());
        let _ = writeln!(
            md,
            "## Free parameters (95 % intervals from the Jacobian at the optimum)\n\n{}",
            params.to_markdown()
        );
        if !fit.non_identifiable.is_empty() {
            let _ = writeln!(
                md,
                "Not identifiable from these data: {}.\n",
                fit.non_identifiable.join(", ")
            );
        }
        let _ = writeln!(md, "## Residual tests\n\nWeighted residuals ε = (measured − model)/σ per run and signal. \
             Cross-correlation at negative lags shows the feedback of a closed loop (the input reacts to \
             earlier residuals), not model error.\n\n{}", resid.to_markdown());
        let _ = writeln!(md, "## Figures\n");
        for (f, what) in figures_list {
            let _ = writeln!(md, "- [{f}]({f}): {what}");
        }
        md.push('\n');
        if !fit.notes.is_empty() || !notes.is_empty() || !data.notes.is_empty() {
            let _ = writeln!(md, "## Notes\n");
            for n in fit.notes.iter().chain(notes).chain(&data.notes) {
                let _ = writeln!(md, "- {n}");
            }
            md.push('\n');
        }
        let _ = writeln!(md, "## Fixed parameters\n\n{}", fixed.to_markdown());
        let _ = writeln!(md, "## Inputs\n");
        for i in &inputs {
            let _ = writeln!(md, "- `{i}`");
        }
        let _ = writeln!(md, "\nflexarm {}", env!("CARGO_PKG_VERSION"));

        let mut body = String::new();
        let _ = writeln!(body, "<h1>{}</h1>", escape(title));
        let _ = writeln!(
            body,
            "<p>Campaign: {}</p>",
            escape(
                &args
                    .campaign
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        );
        let _ = writeln!(body, "<h2>Fit</h2>\n{}", summary.to_html());
        let _ = writeln!(
            body,
            "<h2>Free parameters (95 % intervals)</h2>\n{}",
            params.to_html()
        );
        if !fit.non_identifiable.is_empty() {
            let _ = writeln!(
                body,
                "<p>Not identifiable from these data: {}.</p>",
                escape(&fit.non_identifiable.join(", "))
            );
        }
        let _ = writeln!(body, "<h2>Residual tests</h2>\n<p>Negative lags of the cross-correlation show feedback, not model error.</p>\n{}", resid.to_html());
        let _ = writeln!(body, "<h2>Figures</h2>");
        for (f, what) in figures_list {
            let (f, what) = (escape(f), escape(what));
            let _ = writeln!(
                body,
                "<h3>{what}</h3>\n<a href=\"{f}\"><img src=\"{f}\" alt=\"{what}\"></a>"
            );
        }
        if !fit.notes.is_empty() || !notes.is_empty() || !data.notes.is_empty() {
            let _ = writeln!(body, "<h2>Notes</h2>\n<ul>");
            for n in fit.notes.iter().chain(notes).chain(&data.notes) {
                let _ = writeln!(body, "<li>{}</li>", escape(n));
            }
            body.push_str("</ul>\n");
        }
        let _ = writeln!(body, "<h2>Fixed parameters</h2>\n{}", fixed.to_html());
        let _ = writeln!(body, "<h2>Inputs</h2>\n<ul>");
        for i in &inputs {
            let _ = writeln!(body, "<li><code>{}</code></li>", escape(i));
        }
        let _ = writeln!(body, "</ul>\n<p>flexarm {}</p>", env!("CARGO_PKG_VERSION"));
        (md, html_page(title, &body))
    }
}

#[cfg(test)]
mod shooting_flags {
    use super::Args;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn shooting_flags_parse() {
        let c = Cli::try_parse_from(["identify", "camp", "--shooting"]).unwrap();
        assert!(c.args.shooting);
        assert_eq!(c.args.shooting_window_s, None);
        let c = Cli::try_parse_from([
            "identify",
            "camp",
            "--shooting",
            "--shooting-window-s",
            "0.05",
        ])
        .unwrap();
        assert_eq!(c.args.shooting_window_s, Some(0.05));
        // The window needs the stage.
        assert!(Cli::try_parse_from(["identify", "camp", "--shooting-window-s", "0.05"]).is_err());
        let c = Cli::try_parse_from(["identify", "camp"]).unwrap();
        assert!(!c.args.shooting);
    }
}
