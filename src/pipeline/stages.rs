//! The stages. Each one reads the committed outputs of the stages before it (from their
//! folders, so a skipped stage costs nothing), writes its own into a staging folder and
//! returns the result recorded in the manifest. Adding a stage means one more [`Stage`]
//! implementation and its name in [`super::config::STAGES`].

use super::config::Config;
use super::mcap_export;
use super::report;
use anyhow::{bail, Context, Result};
use flexarm_identify::campaign::{FitData, FitRun};
use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_identify::paramfile::ParamFile;
use flexarm_identify::problem::{Method, OeProblem};
use flexarm_ingest::{read_parquet, read_run, write_table, ReadOptions, RunTable};
use flexarm_simulate::{stability, ArmModel, Configuration, Effects, ParamSet, Rig, Trace};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Everything a stage may read.
pub struct Ctx<'a> {
    /// The config.
    pub config: &'a Config,
    /// The rig.
    pub rig: &'a Rig,
    /// The rig's model (no effects).
    pub base_model: &'a ArmModel,
    /// `table` or `solve`.
    pub modes: &'a str,
    /// Campaign name.
    pub campaign: &'a str,
    /// The campaign's run files.
    pub files: &'a [PathBuf],
    /// The campaign's output folder.
    pub dir: &'a Path,
    /// Results of the stages before, by name.
    pub results: &'a BTreeMap<String, Value>,
}

impl Ctx<'_> {
    /// The committed folder of a stage.
    pub fn stage_dir(&self, stage: &str) -> PathBuf {
        self.dir.join(stage)
    }

    /// The ingested tables with the files they came from, in file order.
    pub fn tables(&self) -> Result<Vec<(PathBuf, RunTable)>> {
        let r = self
            .results
            .get("ingest")
            .context("no ingested tables (the `ingest` stage did not run)")?;
        let dir = self.stage_dir("ingest");
        let mut out = Vec::new();
        for run in r["runs"].as_array().into_iter().flatten() {
            let table = dir.join(run["table"].as_str().unwrap_or_default());
            let t = read_parquet(&table).with_context(|| format!("reading {}", table.display()))?;
            out.push((PathBuf::from(run["file"].as_str().unwrap_or_default()), t));
        }
        Ok(out)
    }

    /// The fitted parameter file of the `identify` or `diagnose` stage, if one ran.
    pub fn fitted_params(&self) -> Result<Option<(PathBuf, ParamFile)>> {
        for s in ["diagnose", "identify"] {
            if self.results.contains_key(s) {
                let p = self.stage_dir(s).join("params.json");
                return Ok(Some((p.clone(), ParamFile::read(&p)?)));
            }
        }
        Ok(None)
    }

    /// The fitted model, or the rig's when nothing was fitted.
    pub fn model(&self) -> Result<ArmModel> {
        match self.fitted_params()? {
            Some((p, f)) => Ok(f.model(&p)?),
            None => Ok(self.base_model.clone()),
        }
    }
}

/// One step of the pipeline.
pub trait Stage: Send + Sync {
    /// Name (folder, manifest key, `run` entry).
    fn name(&self) -> &'static str;
    /// The settings its outputs depend on (hashed into its key).
    fn settings(&self, config: &Config) -> Value;
    /// Runs it, writing every output into `out` (an empty staging folder).
    fn run(&self, ctx: &Ctx, out: &Path) -> Result<Value>;
}

/// The stages a config asks for, in order: the `run` list, then the exports.
pub fn stages_for(config: &Config) -> Vec<Box<dyn Stage>> {
    let mut v: Vec<Box<dyn Stage>> = Vec::new();
    for s in &config.run {
        match s.as_str() {
            "ingest" => v.push(Box::new(Ingest)),
            "identify" => v.push(Box::new(Identify)),
            "diagnose" => v.push(Box::new(Diagnose)),
            "stability" => v.push(Box::new(Stability)),
            _ => {}
        }
    }
    if config.outputs.mcap {
        v.push(Box::new(Replay));
    }
    if config.outputs.report {
        v.push(Box::new(Report));
    }
    v
}

/// `ingest`: every run file → a Parquet run table (metadata in the schema).
pub struct Ingest;

impl Stage for Ingest {
    fn name(&self) -> &'static str {
        "ingest"
    }
    fn settings(&self, _: &Config) -> Value {
        json!({"reader": "default"})
    }
    fn run(&self, ctx: &Ctx, out: &Path) -> Result<Value> {
        let mut runs = Vec::new();
        let mut samples = 0usize;
        let mut used = std::collections::BTreeSet::new();
        for f in ctx.files {
            let t = read_run(f, &ReadOptions::default())
                .with_context(|| format!("reading {}", f.display()))?;
            let stem = f.file_stem().unwrap_or_default().to_string_lossy();
            let mut name = format!("{stem}.parquet");
            if !used.insert(name.clone()) {
                let ext = f.extension().unwrap_or_default().to_string_lossy();
                name = format!("{stem}.{ext}.parquet");
                used.insert(name.clone());
            }
            write_table(&t, &out.join(&name))
                .with_context(|| format!("writing the table of {}", f.display()))?;
            samples += t.len();
            runs.push(json!({
                "run_id": t.run_id().map(str::to_string).unwrap_or_else(|| stem.to_string()),
                "file": f.display().to_string(),
                "table": name,
                "samples": t.len(),
                "experiment": t.metadata().get("experiment"),
                "duration_s": t.duration_s(),
            }));
        }
        if runs.is_empty() {
            bail!("no run files");
        }
        Ok(json!({"runs": runs, "samples": samples}))
    }
}

/// The effects of a spec on a model (empty: the model as it is).
pub fn model_with_effects(rig: &Rig, model: &ArmModel, spec: &str) -> Result<ArmModel> {
    if spec.trim().is_empty() {
        return Ok(model.clone());
    }
    let e = Effects::parse(
        spec,
        model.n_modes(),
        model.rig_filter_hz,
        model.rig_torque_limit_nm,
    )
    .with_context(|| format!("effects `{spec}`"))?;
    model
        .with_effects(rig, e)
        .with_context(|| format!("applying effects `{spec}`"))
}

/// Parses `closed_loop` / `direct`.
pub fn method_of(s: &str) -> Method {
    if s == "direct" {
        Method::Direct
    } else {
        Method::ClosedLoop
    }
}

/// Mean fit % over the fitted blocks (cli.md `fit_percent`, simulated outputs) of `model` at
/// `params` on `runs`: the same blocks and weights as the fit.
pub fn fit_percent_of(
    model: &ArmModel,
    params: &ParamSet,
    runs: &[FitRun],
    method: Method,
) -> Result<f64> {
    let problem = OeProblem::new(model, params, &any_free(params), runs, method)?;
    let sims = problem.simulate_blocks(params);
    let mut sum = 0.0;
    let mut n = 0usize;
    for (b, s) in problem.blocks().iter().zip(&sims) {
        let y = problem.measured(b);
        let f = s
            .as_ref()
            .and_then(|s| flexarm_identify::stats::fit_percent(y, s).ok())
            .unwrap_or(f64::NEG_INFINITY);
        sum += f;
        n += 1;
    }
    Ok(if n == 0 { f64::NAN } else { sum / n as f64 })
}

/// One parameter name (the problem needs a free one; only simulations are asked of it).
fn any_free(p: &ParamSet) -> Vec<String> {
    p.params.iter().take(1).map(|q| q.name.clone()).collect()
}

/// Simulates every run on `model` the way the fit does (noise-free), `None` where it fails.
pub fn simulate_runs(
    model: &ArmModel,
    runs: &[FitRun],
    method: Method,
) -> Result<Vec<Option<Trace>>> {
    let p = model.params();
    let problem = OeProblem::new(model, &p, &any_free(&p), runs, method)?;
    Ok((0..runs.len())
        .map(|k| problem.simulate(&p, k).ok())
        .collect())
}

fn finite(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

/// Writes a parameter file as JSON and TOML (the same struct; `stability --params` and
/// `simulate --params` read either).
pub fn write_param_files(pf: &ParamFile, out: &Path) -> Result<()> {
    pf.write(&out.join("params.json"))?;
    let toml = toml::to_string(pf).context("encoding the parameter file as TOML")?;
    super::manifest::write_file(&out.join("params.toml"), toml.as_bytes())
}

/// `identify`: the output-error fit with the config's effects (none: the baseline).
pub struct Identify;

impl Stage for Identify {
    fn name(&self) -> &'static str {
        "identify"
    }
    fn settings(&self, c: &Config) -> Value {
        json!({"rig": c.rig, "modes": c.modes, "identify": c.identify})
    }
    fn run(&self, ctx: &Ctx, out: &Path) -> Result<Value> {
        let c = &ctx.config.identify;
        let model = model_with_effects(ctx.rig, ctx.base_model, &c.effects)?;
        let data = FitData::from_tables(&ctx.tables()?)?;
        let settings = FitSettings {
            free: c.free.clone(),
            method: method_of(&c.method),
            nelder_mead_iters: c.nelder_mead_iters,
            lm_iters: c.lm_iters,
            initial_estimates: true,
            ..FitSettings::default()
        };
        let before = fit_percent_of(&model, &model.params(), &data.runs, settings.method)?;
        let fit = fit_campaign(&model, &data, &settings)?;
        let files: Vec<&Path> = ctx.files.iter().map(PathBuf::as_path).collect();
        let pf = ParamFile::from_fit(&ctx.config.rig, ctx.modes, &model, &fit, &settings, &files)?;
        write_param_files(&pf, out)?;
        let status = serde_json::to_value(fit.status)?;
        let result = json!({
            "status": status,
            "effects": pf.effects,
            "fit_percent_before": finite(before),
            "fit_percent": finite(fit.fit_percent),
            "nrmse": finite(fit.nrmse),
            "params": fit.params_map(),
            "intervals_95": fit.intervals_map(),
            "units": fit.estimates.iter().map(|e| (e.name.clone(), e.unit.clone())).collect::<BTreeMap<_, _>>(),
            "non_identifiable": fit.non_identifiable,
            "blocks": fit.blocks.iter().map(|b| json!({"run_id": b.run_id, "signal": b.signal,
                "fit_percent": finite(b.fit_percent), "white": b.white,
                "independent_of_input": b.independent_of_input})).collect::<Vec<_>>(),
            "bic": finite(fit.criteria.bic),
            "simulations": fit.simulations,
            "method": settings.method.as_str(),
            "notes": fit.notes,
        });
        super::manifest::write_file(
            &out.join("fit.json"),
            serde_json::to_string_pretty(&result)?.as_bytes(),
        )?;
        Ok(result)
    }
}

/// `diagnose`: the locked-contact baseline, what it gets wrong, the effects that fix it, the
/// gain on held-out runs (flexarm diagnose), and the final model's parameter files.
pub struct Diagnose;

impl Stage for Diagnose {
    fn name(&self) -> &'static str {
        "diagnose"
    }
    fn settings(&self, c: &Config) -> Value {
        json!({"rig": c.rig, "modes": c.modes, "diagnose": c.diagnose, "method": c.identify.method})
    }
    fn run(&self, ctx: &Ctx, out: &Path) -> Result<Value> {
        use flexarm_identify::diagnose::{diagnose, CampaignFiles};
        let settings = ctx.config.diagnose.settings(&ctx.config.identify.method);
        let data = FitData::from_tables(&ctx.tables()?)?;
        let d = diagnose(ctx.base_model, ctx.rig, &data, &settings)
            .context("diagnosing the campaign")?;
        let fs = FitSettings {
            free: Some(d.fit.estimates.iter().map(|e| e.name.clone()).collect()),
            method: settings.method,
            nelder_mead_iters: 0,
            lm_iters: settings.refit_lm_iters,
            initial_estimates: false,
            // The diagnosis' own intervals: diagnose does not widen them.
            direct_intervals: false,
            ..FitSettings::default().without_final_searches()
        };
        let files: Vec<&Path> = ctx.files.iter().map(PathBuf::as_path).collect();
        let pf = ParamFile::from_fit(
            &ctx.config.rig,
            ctx.modes,
            &d.final_model,
            &d.fit,
            &fs,
            &files,
        )?;
        write_param_files(&pf, out)?;
        let cf = CampaignFiles {
            read: ctx.files.to_vec(),
            skipped: Vec::new(),
        };
        let full = crate::commands::diagnose::to_json(&d, &cf);
        super::manifest::write_file(
            &out.join("diagnosis.json"),
            serde_json::to_string_pretty(&full)?.as_bytes(),
        )?;
        // diagnose's own report (Markdown + HTML + figures: baseline vs extended model).
        crate::commands::diagnose::write_report(
            &out.join("report"),
            &d,
            &data,
            &cf,
            settings.method,
        )?;
        Ok(json!({
            "effects": d.effects.iter().map(|e| e.name.clone()).collect::<Vec<_>>(),
            "accepted": full["effects"],
            "rejected": full["rejected"],
            "baseline": full["baseline"],
            "final": full["final"],
            "finding": d.finding,
            "status": serde_json::to_value(d.fit.status)?,
            "fit_percent_before": finite(d.baseline.fit_percent),
            "fit_percent": finite(d.final_fit.fit_percent),
            "params": d.final_params(),
            "intervals_95": d.fit.intervals_map(),
            "units": d.fit.estimates.iter().map(|e| (e.name.clone(), e.unit.clone())).collect::<BTreeMap<_, _>>(),
            "blocks": d.final_fit.blocks.iter().map(|b| json!({"run_id": b.run_id, "signal": b.signal,
                "fit_percent": finite(b.fit_percent)})).collect::<Vec<_>>(),
        }))
    }
}

/// `stability`: critical `K_f` of Eq. 9 for the fitted model, locked-linear and replayed.
pub struct Stability;

impl Stage for Stability {
    fn name(&self) -> &'static str {
        "stability"
    }
    fn settings(&self, c: &Config) -> Value {
        json!({"rig": c.rig, "modes": c.modes, "stability": c.stability})
    }
    fn run(&self, ctx: &Ctx, out: &Path) -> Result<Value> {
        let s = &ctx.config.stability;
        let fitted = ctx.fitted_params()?;
        let model = ctx.model()?;
        if model.sensor.is_none() {
            bail!(
                "rig `{}` has no force sensor: no force loop to analyse",
                ctx.rig.name
            );
        }
        let locked = |m: &ArmModel| -> Result<Option<f64>> {
            let d = m.discretize(Configuration::Locked, m.sample_period_s)?;
            Ok(stability::critical_kf(&d, s.kv, s.kf_max, 1e-7))
        };
        let rig_locked = locked(ctx.base_model)?;
        let fit_locked = locked(&model)?;
        let replay = if s.replay && fitted.is_some() {
            stability::replay_critical_kf(&model, s.kv, s.f_d, s.kf_max.min(1.0), 1e-3)?
        } else {
            None
        };
        let mut critical = json!({"locked_linear": fit_locked, "rig_locked_linear": rig_locked});
        if s.replay && fitted.is_some() {
            critical["fitted"] = json!(replay);
        }
        let result = json!({
            "kv": s.kv,
            "f_d": s.f_d,
            "kf_max": s.kf_max,
            "model": if fitted.is_some() { "fitted" } else { "rig" },
            "critical_kf": critical,
        });
        super::manifest::write_file(
            &out.join("stability.json"),
            serde_json::to_string_pretty(&result)?.as_bytes(),
        )?;
        Ok(result)
    }
}

/// `replay` (the MCAP export): measured and simulated signals of every run, for side-by-side
/// replay in Foxglove.
pub struct Replay;

impl Stage for Replay {
    fn name(&self) -> &'static str {
        "replay"
    }
    fn settings(&self, c: &Config) -> Value {
        json!({"method": c.identify.method, "format": mcap_export::FORMAT})
    }
    fn run(&self, ctx: &Ctx, out: &Path) -> Result<Value> {
        let tables = ctx.tables()?;
        let data = FitData::from_tables(&tables)?;
        let model = ctx.model()?;
        let sims = simulate_runs(&model, &data.runs, method_of(&ctx.config.identify.method))?;
        let path = out.join("replay.mcap");
        let stats = mcap_export::write_replay(&path, ctx.campaign, &data.runs, &sims)?;
        Ok(json!({"file": "replay.mcap", "messages": stats.messages,
                  "topics": stats.topics, "runs": data.runs.len(),
                  "simulation_failed": stats.failed_runs}))
    }
}

/// `report`: HTML with SVG figures, built from the stage results.
pub struct Report;

impl Stage for Report {
    fn name(&self) -> &'static str {
        "report"
    }
    fn settings(&self, c: &Config) -> Value {
        json!({"report": 2, "method": c.identify.method})
    }
    fn run(&self, ctx: &Ctx, out: &Path) -> Result<Value> {
        report::write_report(ctx, out)
    }
}
