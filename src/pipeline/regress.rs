//! `flexarm datasets regress`: identification (and, where the set asks for it, diagnosis) over
//! a fixed, versioned set of synthetic campaigns (`datasets/regress/v2.toml`, the default:
//! seeds, hidden effects, the fitted model, what is checked, the campaign generators),
//! compared with the recorded baseline beside it (`v2-baseline.json`). Fails when a
//! parameter's recovery error grows or the fit % drops past the set's tolerances, or when
//! diagnosis names fewer of the hidden effects (recall) or more effects that were not hidden;
//! `--update-baseline` records the current figures instead.
//!
//! Recovery is measured against the generator's truth (an independent source: the parameters
//! the campaign was simulated with), never against an earlier fit.
//!
//! A set may run its cases on more than one campaign generator (`generators = ["modal",
//! "fe"]`, a case may narrow it): each (case, generator) pair is its own entry of the
//! baseline, keyed `name@generator` (sets that name no generators keep the plain case names
//! of v1). The finite-element generator writes campaigns the fitter's model does not
//! contain (every mode, the hub on the root slope), so its entries record how far the
//! fitter is from FE physics, not a target; the report gives each generator's summary.

use super::stages::{method_of, model_with_effects};
use anyhow::{bail, Context, Result};
use flexarm_datasets::{write_campaign_dir, CampaignSpec, Format, Generator};
use flexarm_identify::campaign::FitData;
use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_simulate::{ArmModel, ModeSource, Rig};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `[fit]` of the set: how every case is fitted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetFit {
    /// Experiments of every campaign (`datasets generate --runs`).
    pub runs: String,
    /// Nelder–Mead iterations.
    pub nelder_mead_iters: u64,
    /// Levenberg–Marquardt iterations.
    pub lm_iters: u64,
    /// `closed_loop` or `direct`.
    #[serde(default = "closed_loop")]
    pub method: String,
}

fn closed_loop() -> String {
    "closed_loop".into()
}

/// `[tolerance]`: how far a figure may move from the baseline before the run fails.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tolerance {
    /// A recovery error may grow by this factor …
    pub rel_err_factor: f64,
    /// … plus this absolute amount (relative error, 1 = 100 %).
    pub rel_err_abs: f64,
    /// The fit % may drop by this many points.
    pub fit_percent_drop: f64,
    /// A real-data case's fitted value may move by this relative amount from the recorded
    /// one (default 0.05): real logs have no truth, so the recorded fit is the reference.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub real_rel_change: Option<f64>,
}

/// A real-data case (`[[real]]`): measured logs, read through a source profile, fitted with
/// a rig file, scored on held-out runs. Paths are relative to the set file's folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealCase {
    /// Name (unique across the set, the baseline's key).
    pub name: String,
    /// Folder of the logs.
    pub logs: PathBuf,
    /// Source profile that maps them (`flexarm ingest --profile`).
    pub profile: PathBuf,
    /// Rig file.
    pub rig: PathBuf,
    /// Effects of the fitted model (empty: the baseline).
    #[serde(default)]
    pub effects: String,
    /// The runs fitted: file names starting with one of these.
    pub fit: Vec<String>,
    /// The runs held out and scored: file names starting with one of these.
    #[serde(default)]
    pub validate: Vec<String>,
    /// Fitted parameters whose value is compared with the recorded one.
    pub check: Vec<String>,
    /// Slices the case belongs to (`real` runs in CI; every case is in `full`).
    #[serde(default)]
    pub slices: Vec<String>,
}

/// One case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Name (unique, the baseline's key).
    pub name: String,
    /// Campaign seed.
    pub seed: u64,
    /// Hidden effects of the campaign (`datasets generate --effects`; empty: none).
    #[serde(default)]
    pub effects: String,
    /// Effects of the fitted model (empty: the locked-contact baseline).
    #[serde(default)]
    pub fit_effects: String,
    /// Parameters to move (default: identify's).
    #[serde(default)]
    pub free: Option<Vec<String>>,
    /// Parameters whose relative error against the truth is checked.
    pub check: Vec<String>,
    /// Slices the case belongs to (`fast` runs in CI; every case is in `full`); `S@g` puts
    /// only its run on generator `g` in slice `S`.
    #[serde(default)]
    pub slices: Vec<String>,
    /// Experiments of this campaign, overriding the set's `fit.runs`.
    #[serde(default)]
    pub runs: Option<String>,
    /// Also diagnose the campaign (flexarm diagnose, default settings) and check which
    /// effects it names against the hidden ones.
    #[serde(default)]
    pub diagnose: bool,
    /// Generators this case runs on (default: the set's `generators`).
    #[serde(default)]
    pub generators: Option<Vec<String>>,
}

/// A regression set file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegressSet {
    /// Version tag (the baseline records it).
    pub version: String,
    /// Rig of every case.
    pub rig: String,
    /// See [`SetFit`].
    pub fit: SetFit,
    /// See [`Tolerance`].
    pub tolerance: Tolerance,
    /// Campaign generators every case runs on, `modal` and/or `fe` (default: `["modal"]`,
    /// and then the baseline keys are the plain case names).
    #[serde(default)]
    pub generators: Option<Vec<String>>,
    /// Elements of the finite-element generator (default 12, as `datasets generate`).
    #[serde(default)]
    pub fe_elements: Option<usize>,
    /// The cases.
    #[serde(rename = "case")]
    pub cases: Vec<Case>,
    /// The real-data cases.
    #[serde(default, rename = "real")]
    pub real: Vec<RealCase>,
}

impl RegressSet {
    /// The generators of a case (its own list, else the set's, else `modal`).
    pub fn generators_of<'a>(&'a self, case: &'a Case) -> Vec<&'a str> {
        match case.generators.as_ref().or(self.generators.as_ref()) {
            Some(g) => g.iter().map(String::as_str).collect(),
            None => vec!["modal"],
        }
    }

    /// The baseline key of a case on a generator: `name@generator` in sets that name their
    /// generators, the plain name otherwise (v1).
    pub fn key(&self, case: &Case, generator: &str) -> String {
        if self.generators.is_some() || case.generators.is_some() {
            format!("{}@{generator}", case.name)
        } else {
            case.name.clone()
        }
    }

    /// The campaign generator of a name (checked by [`load_set`]).
    pub fn generator(&self, name: &str) -> Result<Generator> {
        match name {
            "modal" => Ok(Generator::Modal),
            "fe" => Ok(Generator::Fe {
                elements: self
                    .fe_elements
                    .unwrap_or(flexarm_datasets::DEFAULT_FE_ELEMENTS),
                modes: None,
            }),
            other => bail!("unknown generator `{other}` (modal, fe)"),
        }
    }
}

/// Reads and checks a set file.
pub fn load_set(path: &Path) -> Result<RegressSet> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let s: RegressSet =
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e))?;
    let mut names = std::collections::BTreeSet::new();
    for (i, c) in s.cases.iter().enumerate() {
        if !names.insert(c.name.clone()) {
            bail!(
                "{}: key `case[{i}].name`: `{}` appears twice",
                path.display(),
                c.name
            );
        }
        if c.check.is_empty() {
            bail!(
                "{}: key `case[{i}].check`: names no parameter",
                path.display()
            );
        }
        let gens = s.generators_of(c);
        if gens.is_empty() {
            bail!(
                "{}: key `case[{i}].generators`: names no generator",
                path.display()
            );
        }
        for g in &gens {
            s.generator(g).map_err(|e| {
                anyhow::anyhow!("{}: key `case[{i}].generators`: {e}", path.display())
            })?;
        }
        for slice in &c.slices {
            if let Some((_, g)) = slice.split_once('@') {
                if !gens.contains(&g) {
                    bail!(
                        "{}: key `case[{i}].slices`: `{slice}`: the case does not run on \
                         generator `{g}` (it runs on {})",
                        path.display(),
                        gens.join(", ")
                    );
                }
            }
        }
    }
    for (i, c) in s.real.iter().enumerate() {
        if !names.insert(c.name.clone()) {
            bail!(
                "{}: key `real[{i}].name`: `{}` appears twice",
                path.display(),
                c.name
            );
        }
        if c.check.is_empty() || c.fit.is_empty() {
            bail!(
                "{}: key `real[{i}].{}`: names nothing",
                path.display(),
                if c.check.is_empty() { "check" } else { "fit" }
            );
        }
    }
    if s.fe_elements.is_some_and(|n| n < 2) {
        bail!("{}: key `fe_elements`: must be >= 2", path.display());
    }
    if s.fit.lm_iters == 0 {
        bail!("{}: key `fit.lm_iters`: must be > 0", path.display());
    }
    Ok(s)
}

/// The figures of one case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    /// Relative error `|estimate / truth − 1|` per checked parameter.
    pub rel_err: BTreeMap<String, f64>,
    /// Fit % of the fitted model (`None` when the fit errored).
    pub fit_percent: Option<f64>,
    /// Fit status.
    pub status: String,
    /// Wall time, s (informative, never compared).
    pub elapsed_s: f64,
    /// The error when the fit could not be made (a known failure once in the baseline: it
    /// fails the run only where the baseline has figures).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Diagnosis: what was named and how it compares with the hidden effects.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detection: Option<Detection>,
    /// The campaign generator (`modal` when absent: v1's baselines; `real` for measured
    /// logs).
    #[serde(default = "modal", skip_serializing_if = "is_modal")]
    pub generator: String,
    /// A real-data case's fitted values of its `check` parameters.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub values: BTreeMap<String, f64>,
    /// A real-data case's fit % on its held-out runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_out_fit_percent: Option<f64>,
}

impl CaseResult {
    /// A fit's figures, nothing checked yet.
    fn of_fit(
        fit: &flexarm_identify::fit::FitResult,
        generator: &str,
        t0: std::time::Instant,
    ) -> Result<CaseResult> {
        Ok(CaseResult {
            rel_err: BTreeMap::new(),
            fit_percent: Some(fit.fit_percent).filter(|f| f.is_finite()),
            status: serde_json::to_value(fit.status)?
                .as_str()
                .unwrap_or("?")
                .to_string(),
            elapsed_s: t0.elapsed().as_secs_f64(),
            error: None,
            detection: None,
            generator: generator.to_string(),
            values: BTreeMap::new(),
            held_out_fit_percent: None,
        })
    }

    /// A case whose fit could not be made.
    fn failed(generator: &str, t0: std::time::Instant, error: String) -> CaseResult {
        CaseResult {
            rel_err: BTreeMap::new(),
            fit_percent: None,
            status: "error".into(),
            elapsed_s: t0.elapsed().as_secs_f64(),
            error: Some(error),
            detection: None,
            generator: generator.to_string(),
            values: BTreeMap::new(),
            held_out_fit_percent: None,
        }
    }
}

fn modal() -> String {
    "modal".into()
}

fn is_modal(g: &String) -> bool {
    g == "modal"
}

/// What `diagnose` named on a case, against the campaign's hidden effects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Effects named (accepted), in order.
    pub named: Vec<String>,
    /// The hidden effects (the generator's truth).
    pub hidden: Vec<String>,
    /// Share of the hidden effects named (1 when none is hidden).
    pub recall: f64,
    /// Effects named that were not hidden.
    pub false_positives: usize,
}

/// The baseline file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Baseline {
    /// The set's version.
    pub version: String,
    /// flexarm version that recorded it.
    pub flexarm_version: String,
    /// Per case.
    pub cases: BTreeMap<String, CaseResult>,
}

/// The rig's model as a case fits it: its table's modes where it has one, else solved.
fn base_model(rig: &Rig) -> Result<ArmModel> {
    let source = if rig.modal_table.is_some() {
        ModeSource::Table
    } else {
        ModeSource::Solve
    };
    Ok(ArmModel::from_rig(rig, source, None)?)
}

/// A checked parameter's fitted value, or an error naming the case.
fn fitted_value(est: &BTreeMap<String, f64>, p: &str, case: &str) -> Result<f64> {
    est.get(p)
        .copied()
        .with_context(|| format!("case {case}: the fitted model has no `{p}`"))
}

/// Runs one case on one generator in a scratch folder under `work`.
pub fn run_case(set: &RegressSet, case: &Case, generator: &str, work: &Path) -> Result<CaseResult> {
    let t0 = std::time::Instant::now();
    let rig = Rig::load(&set.rig).with_context(|| format!("loading rig `{}`", set.rig))?;
    let effects = (!case.effects.trim().is_empty()).then(|| case.effects.clone());
    let mut spec = CampaignSpec::new(rig.clone(), effects, case.seed);
    spec.runs = CampaignSpec::parse_runs(case.runs.as_deref().unwrap_or(&set.fit.runs))?;
    spec.generator = set.generator(generator)?;
    let dir = work.join(set.key(case, generator));
    if dir.exists() {
        std::fs::remove_dir_all(&dir)?;
    }
    let camp = write_campaign_dir(&spec, &dir, Format::Csv)
        .with_context(|| format!("case {}: generating the campaign", case.name))?;
    let result = (|| -> Result<CaseResult> {
        let base = base_model(&rig)?;
        let model = model_with_effects(&rig, &base, &case.fit_effects)?;
        let data = FitData::load(std::slice::from_ref(&dir))?;
        let settings = FitSettings {
            free: case.free.clone(),
            method: method_of(&set.fit.method),
            nelder_mead_iters: set.fit.nelder_mead_iters,
            lm_iters: set.fit.lm_iters,
            initial_estimates: true,
            ..FitSettings::default()
        };
        let fit = fit_campaign(&model, &data, &settings)?;
        let est = fit.params_map();
        let mut rel_err = BTreeMap::new();
        for p in &case.check {
            let e = fitted_value(&est, p, &case.name)?;
            let t = camp
                .truth
                .params
                .get(p)
                .with_context(|| format!("case {}: the truth has no `{p}`", case.name))?;
            rel_err.insert(p.clone(), (e / t - 1.0).abs());
        }
        let detection = if case.diagnose {
            let settings = flexarm_identify::diagnose::DiagnoseSettings {
                method: settings.method,
                stability: None,
                ..Default::default()
            };
            let d = flexarm_identify::diagnose::diagnose(&base, &rig, &data, &settings)
                .with_context(|| format!("case {}: diagnosing", case.name))?;
            let named: Vec<String> = d.effects.iter().map(|e| e.name.clone()).collect();
            let hidden = camp.truth.effects_on.clone();
            let hit = hidden.iter().filter(|h| named.contains(h)).count();
            Some(Detection {
                recall: if hidden.is_empty() {
                    1.0
                } else {
                    hit as f64 / hidden.len() as f64
                },
                false_positives: named.iter().filter(|n| !hidden.contains(n)).count(),
                named,
                hidden,
            })
        } else {
            None
        };
        Ok(CaseResult {
            detection,
            rel_err,
            ..CaseResult::of_fit(&fit, generator, t0)?
        })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    // A fit that cannot be made is a figure of the set too (recorded, compared).
    Ok(result.unwrap_or_else(|e| CaseResult::failed(generator, t0, format!("{e:#}"))))
}

/// The log files of `dir` whose names start with one of `prefixes`, sorted.
fn logs_matching(dir: &Path, prefixes: &[String]) -> Result<Vec<PathBuf>> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| !n.starts_with('.') && prefixes.iter().any(|x| n.starts_with(x)))
        })
        .collect();
    out.sort();
    if out.is_empty() {
        bail!(
            "{}: no file name starts with {}",
            dir.display(),
            prefixes.join(" or ")
        );
    }
    Ok(out)
}

/// Reads log files through a source profile into a campaign (runs that name no controller
/// take the rig's `[controller]`).
fn read_logs(
    files: &[PathBuf],
    profile: &flexarm_ingest::SourceProfile,
    rig: &Rig,
) -> Result<FitData> {
    let rig_loop = rig.controller.as_ref().map(|c| c.metadata());
    let opts = flexarm_ingest::ReadOptions {
        profile: Some(profile.clone()),
        ..Default::default()
    };
    let mut tables = Vec::new();
    for f in files {
        for t in flexarm_ingest::read_run_segments(f, &opts)? {
            let t = match &rig_loop {
                Some(c) => flexarm_identify::campaign::with_controller(f, t, c)?,
                None => t,
            };
            tables.push((f.clone(), t));
        }
    }
    Ok(FitData::from_tables(&tables)?)
}

/// Runs one real-data case: the fit on its `fit` runs, the fitted model scored on its
/// `validate` runs. `root` is the set file's folder.
pub fn run_real_case(case: &RealCase, root: &Path) -> CaseResult {
    let t0 = std::time::Instant::now();
    let result = (|| -> Result<CaseResult> {
        let at = |p: &Path| root.join(p);
        let rig_path = at(&case.rig);
        let rig_arg = rig_path.to_string_lossy().to_string();
        let rig = Rig::load(&rig_arg).with_context(|| format!("loading rig {rig_arg}"))?;
        let profile = flexarm_ingest::SourceProfile::load(&at(&case.profile))?;
        let logs = at(&case.logs);
        let data = read_logs(&logs_matching(&logs, &case.fit)?, &profile, &rig)?;
        let base = base_model(&rig)?;
        let model = model_with_effects(&rig, &base, &case.effects)?.with_stated_starts()?;
        let settings = FitSettings::default();
        let fit = fit_campaign(&model, &data, &settings)?;
        let est = fit.params_map();
        let mut values = BTreeMap::new();
        for p in &case.check {
            values.insert(p.clone(), fitted_value(&est, p, &case.name)?);
        }
        let held_out_fit_percent = if case.validate.is_empty() {
            None
        } else {
            let held = read_logs(&logs_matching(&logs, &case.validate)?, &profile, &rig)?;
            let fitted = model.with_params(&fit.params)?;
            let blocks =
                flexarm_identify::diagnose::evaluate(&fitted, &held.runs, settings.method)?;
            let n = blocks.len().max(1) as f64;
            Some(blocks.iter().map(|b| b.fit_percent).sum::<f64>() / n).filter(|f| f.is_finite())
        };
        Ok(CaseResult {
            values,
            held_out_fit_percent,
            ..CaseResult::of_fit(&fit, "real", t0)?
        })
    })();
    result.unwrap_or_else(|e| CaseResult::failed("real", t0, format!("case {}: {e:#}", case.name)))
}

/// One comparison with the baseline.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// Case.
    pub case: String,
    /// What (`rel_err.mode1_hz`, `fit_percent`).
    pub what: String,
    /// Now.
    pub value: f64,
    /// Recorded.
    pub baseline: Option<f64>,
    /// Worst value allowed.
    pub limit: Option<f64>,
    /// Within the limit.
    pub pass: bool,
}

/// Compares results with a baseline (a case or figure missing from it fails: record it).
pub fn compare(
    set: &RegressSet,
    results: &BTreeMap<String, CaseResult>,
    base: &Baseline,
) -> Vec<Check> {
    let tol = &set.tolerance;
    let mut out = Vec::new();
    for (name, r) in results {
        let b = base.cases.get(name);
        // Known failures: a case that errors now passes only if it errored when recorded.
        if r.error.is_some() || b.is_some_and(|b| b.error.is_some()) {
            let was_error = b.is_some_and(|b| b.error.is_some());
            out.push(Check {
                case: name.clone(),
                what: match (&r.error, was_error) {
                    (Some(_), true) => "error (known, as recorded)".into(),
                    (Some(_), false) => "error (new)".into(),
                    (None, _) => "error fixed (record a new baseline)".into(),
                },
                value: f64::NAN,
                baseline: None,
                limit: None,
                pass: r.error.is_none() || was_error,
            });
            if r.error.is_some() || was_error {
                continue;
            }
        }
        for (p, v) in &r.rel_err {
            let bv = b.and_then(|b| b.rel_err.get(p)).copied();
            let limit = bv.map(|bv| bv * tol.rel_err_factor + tol.rel_err_abs);
            out.push(Check {
                case: name.clone(),
                what: format!("rel_err.{p}"),
                value: *v,
                baseline: bv,
                limit,
                pass: limit.is_some_and(|l| v.is_finite() && *v <= l),
            });
        }
        if let Some(d) = &r.detection {
            let bd = b.and_then(|b| b.detection.as_ref());
            out.push(Check {
                case: name.clone(),
                what: format!("detection.recall (named: {})", d.named.join(",")),
                value: d.recall,
                baseline: bd.map(|b| b.recall),
                limit: bd.map(|b| b.recall),
                pass: bd.is_some_and(|b| d.recall >= b.recall - 1e-12),
            });
            out.push(Check {
                case: name.clone(),
                what: "detection.false_positives".into(),
                value: d.false_positives as f64,
                baseline: bd.map(|b| b.false_positives as f64),
                limit: bd.map(|b| b.false_positives as f64),
                pass: bd.is_some_and(|b| d.false_positives <= b.false_positives),
            });
        }
        let bv = b.and_then(|b| b.fit_percent);
        let limit = bv.map(|bv| bv - tol.fit_percent_drop);
        let v = r.fit_percent.unwrap_or(f64::NAN);
        out.push(Check {
            case: name.clone(),
            what: "fit_percent".into(),
            value: v,
            baseline: bv,
            limit,
            pass: limit.is_some_and(|l| v.is_finite() && v >= l),
        });
        // Real data: each value against the recorded one, and the held-out fit %.
        let change = tol.real_rel_change.unwrap_or(0.05);
        for (p, v) in &r.values {
            let bv = b.and_then(|b| b.values.get(p)).copied();
            let rel = bv.map_or(f64::NAN, |bv| (v / bv - 1.0).abs());
            out.push(Check {
                case: name.clone(),
                what: format!("change.{p}"),
                value: rel,
                baseline: bv,
                limit: bv.map(|_| change),
                pass: rel.is_finite() && rel <= change,
            });
        }
        if r.held_out_fit_percent.is_some() || b.is_some_and(|b| b.held_out_fit_percent.is_some()) {
            let bv = b.and_then(|b| b.held_out_fit_percent);
            let limit = bv.map(|bv| bv - tol.fit_percent_drop);
            let v = r.held_out_fit_percent.unwrap_or(f64::NAN);
            out.push(Check {
                case: name.clone(),
                what: "held_out_fit_percent".into(),
                value: v,
                baseline: bv,
                limit,
                pass: limit.is_some_and(|l| v.is_finite() && v >= l),
            });
        }
    }
    out
}

/// Options of a regression run.
#[derive(Debug, Clone)]
pub struct RegressOptions {
    /// The set file.
    pub set: PathBuf,
    /// The baseline (default: `<set stem>-baseline.json` beside it).
    pub baseline: Option<PathBuf>,
    /// Only the cases of this slice (`full`: all).
    pub slice: String,
    /// At most this many cases (in file order, after the slice).
    pub max: Option<usize>,
    /// Record the results as the new baseline instead of comparing.
    pub update_baseline: bool,
    /// Scratch folder for the generated campaigns.
    pub work: PathBuf,
}

/// Runs the set; returns the JSON report and whether it passed.
pub fn run(opts: &RegressOptions) -> Result<(Value, bool)> {
    let set = load_set(&opts.set)?;
    let baseline_path = opts.baseline.clone().unwrap_or_else(|| {
        let stem = opts.set.file_stem().unwrap_or_default().to_string_lossy();
        opts.set.with_file_name(format!("{stem}-baseline.json"))
    });
    // Every (case, generator) pair of the slice, in file order, generators in the set's order.
    let mut cases: Vec<(&Case, &str)> = set
        .cases
        .iter()
        .flat_map(|c| set.generators_of(c).into_iter().map(move |g| (c, g)))
        .filter(|(c, g)| {
            opts.slice == "full"
                || c.slices
                    .iter()
                    .any(|s| s == &opts.slice || *s == format!("{}@{g}", opts.slice))
        })
        .collect();
    let mut real: Vec<&RealCase> = set
        .real
        .iter()
        .filter(|c| opts.slice == "full" || c.slices.iter().any(|s| s == &opts.slice))
        .collect();
    if let Some(m) = opts.max {
        cases.truncate(m);
        real.truncate(m.saturating_sub(cases.len()));
    }
    if cases.is_empty() && real.is_empty() {
        bail!("{}: no case in slice `{}`", opts.set.display(), opts.slice);
    }
    std::fs::create_dir_all(&opts.work)
        .with_context(|| format!("creating {}", opts.work.display()))?;
    let mut results: Vec<(String, Result<CaseResult>)> = cases
        .par_iter()
        .map(|(c, g)| (set.key(c, g), run_case(&set, c, g, &opts.work)))
        .collect();
    let root = opts.set.parent().unwrap_or(Path::new("."));
    for c in &real {
        results.push((c.name.clone(), Ok(run_real_case(c, root))));
    }
    let mut generator_of: BTreeMap<String, String> = cases
        .iter()
        .map(|(c, g)| (set.key(c, g), g.to_string()))
        .collect();
    for c in &real {
        generator_of.insert(c.name.clone(), "real".into());
    }
    let mut ok = BTreeMap::new();
    let mut errors = Vec::new();
    for (n, r) in results {
        match r {
            Ok(r) => {
                ok.insert(n, r);
            }
            Err(e) => errors.push(json!({"case": n, "error": format!("{e:#}")})),
        }
    }
    if opts.update_baseline {
        if !errors.is_empty() {
            bail!(
                "not recording a baseline: cases failed: {}",
                serde_json::to_string(&errors)?
            );
        }
        let mut b = match std::fs::read_to_string(&baseline_path) {
            Ok(t) => serde_json::from_str::<Baseline>(&t).unwrap_or(Baseline {
                version: set.version.clone(),
                flexarm_version: String::new(),
                cases: BTreeMap::new(),
            }),
            Err(_) => Baseline {
                version: set.version.clone(),
                flexarm_version: String::new(),
                cases: BTreeMap::new(),
            },
        };
        b.version = set.version.clone();
        b.flexarm_version = env!("CARGO_PKG_VERSION").into();
        b.cases.extend(ok.clone());
        super::manifest::write_file(
            &baseline_path,
            (serde_json::to_string_pretty(&b)? + "\n").as_bytes(),
        )?;
        return Ok((
            json!({"set": opts.set.display().to_string(), "version": set.version,
                   "baseline": baseline_path.display().to_string(), "recorded": ok.len(),
                   "results": ok}),
            true,
        ));
    }
    let text = std::fs::read_to_string(&baseline_path).with_context(|| {
        format!(
            "reading the baseline {} (record one with --update-baseline)",
            baseline_path.display()
        )
    })?;
    let base: Baseline = serde_json::from_str(&text)
        .map_err(|e| anyhow::anyhow!("{}: line {}: {e}", baseline_path.display(), e.line()))?;
    if base.version != set.version {
        bail!(
            "{}: baseline of set version `{}`, the set is `{}`: record a new one",
            baseline_path.display(),
            base.version,
            set.version
        );
    }
    let checks = compare(&set, &ok, &base);
    let pass = errors.is_empty() && checks.iter().all(|c| c.pass);
    // Per generator: how many cases, checks and failures.
    let mut by_generator: BTreeMap<String, Value> = BTreeMap::new();
    for (key, g) in &generator_of {
        let e = by_generator
            .entry(g.clone())
            .or_insert_with(|| json!({"cases": 0, "checks": 0, "failed": 0, "errors": 0}));
        e["cases"] = json!(e["cases"].as_u64().unwrap_or(0) + 1);
        let mine = checks.iter().filter(|c| &c.case == key);
        let (n, failed) = mine.fold((0u64, 0u64), |(n, f), c| (n + 1, f + u64::from(!c.pass)));
        e["checks"] = json!(e["checks"].as_u64().unwrap_or(0) + n);
        e["failed"] = json!(e["failed"].as_u64().unwrap_or(0) + failed);
        let errored = errors.iter().any(|x| x["case"] == json!(key));
        e["errors"] = json!(e["errors"].as_u64().unwrap_or(0) + u64::from(errored));
    }
    for e in by_generator.values_mut() {
        e["pass"] = json!(e["failed"] == json!(0) && e["errors"] == json!(0));
    }
    Ok((
        json!({"set": opts.set.display().to_string(), "version": set.version,
               "baseline": baseline_path.display().to_string(), "slice": opts.slice,
               "cases": ok.len() + errors.len(), "pass": pass, "generators": by_generator,
               "checks": checks, "errors": errors, "results": ok}),
        pass,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(name: &str) -> RegressSet {
        load_set(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("datasets/regress")
                .join(name),
        )
        .unwrap()
    }

    #[test]
    fn v1_keeps_its_plain_keys_and_v2_runs_each_case_on_both_generators() {
        let v1 = set("v1.toml");
        let c = &v1.cases[0];
        assert_eq!(v1.generators_of(c), ["modal"]);
        assert_eq!(v1.key(c, "modal"), c.name);
        let v2 = set("v2.toml");
        let c = v2.cases.iter().find(|c| c.name == "baseline-s11").unwrap();
        assert_eq!(v2.generators_of(c), ["modal", "fe"]);
        assert_eq!(v2.key(c, "fe"), "baseline-s11@fe");
        assert_eq!(
            v2.generator("fe").unwrap(),
            Generator::Fe {
                elements: 12,
                modes: None
            }
        );
        // v2 holds v1's cases unchanged but for their generators and slices.
        for c1 in &v1.cases {
            let c2 = v2.cases.iter().find(|c| c.name == c1.name).unwrap();
            assert_eq!(
                (&c1.effects, &c1.fit_effects, &c1.check, c1.seed, &c1.runs),
                (&c2.effects, &c2.fit_effects, &c2.check, c2.seed, &c2.runs)
            );
        }
        assert_eq!((&v1.fit, &v1.tolerance), (&v2.fit, &v2.tolerance));
    }

    #[test]
    fn a_real_case_fails_when_a_value_moves_or_the_held_out_fit_drops() {
        let v2 = set("v2.toml");
        let real = v2.real.iter().find(|c| c.name == "krauss-slfr").unwrap();
        assert_eq!(real.slices, ["real"]);
        let recorded = CaseResult {
            rel_err: BTreeMap::new(),
            fit_percent: Some(87.0),
            status: "converged".into(),
            elapsed_s: 1.0,
            error: None,
            detection: None,
            generator: "real".into(),
            values: [("mode1_hz".to_string(), 2.5)].into_iter().collect(),
            held_out_fit_percent: Some(91.0),
        };
        let base = Baseline {
            version: v2.version.clone(),
            flexarm_version: String::new(),
            cases: [("krauss-slfr".to_string(), recorded.clone())]
                .into_iter()
                .collect(),
        };
        let check = |r: CaseResult| -> Vec<(String, bool)> {
            let results = [("krauss-slfr".to_string(), r)].into_iter().collect();
            compare(&v2, &results, &base)
                .into_iter()
                .map(|c| (c.what, c.pass))
                .collect()
        };
        assert!(check(recorded.clone()).iter().all(|(_, p)| *p));
        let mut moved = recorded.clone();
        moved.values.insert("mode1_hz".into(), 2.5 * 1.06);
        let c = check(moved);
        assert!(c.contains(&("change.mode1_hz".into(), false)), "{c:?}");
        let mut worse = recorded.clone();
        worse.held_out_fit_percent = Some(89.5);
        let c = check(worse);
        assert!(c.contains(&("held_out_fit_percent".into(), false)), "{c:?}");
        let mut lost = recorded;
        lost.held_out_fit_percent = None;
        let c = check(lost);
        assert!(c.contains(&("held_out_fit_percent".into(), false)), "{c:?}");
    }

    #[test]
    fn a_bad_generator_or_slice_is_refused_with_its_key() {
        let dir = tempfile::tempdir().unwrap();
        let v2 = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/regress/v2.toml"),
        )
        .unwrap();
        for (from, to, key) in [
            (
                "generators = [\"modal\", \"fe\"]",
                "generators = [\"modal\", \"beam\"]",
                "generators",
            ),
            (
                "slices = [\"fast@modal\"]\n",
                "slices = [\"fast@fem\"]\n",
                "slices",
            ),
            ("fe_elements = 12", "fe_elements = 1", "fe_elements"),
        ] {
            assert!(v2.contains(from), "{from}");
            let p = dir.path().join("bad.toml");
            std::fs::write(&p, v2.replacen(from, to, 1)).unwrap();
            let e = format!("{:#}", load_set(&p).unwrap_err());
            assert!(e.contains(key), "{e}");
        }
    }
}
