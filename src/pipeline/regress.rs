//! `flexarm datasets regress`: identification (and, where the set asks for it, diagnosis) over
//! a fixed, versioned set of synthetic campaigns (`datasets/regress/v1.toml`: seeds, hidden
//! effects, the fitted model, what is checked), compared with the recorded baseline beside it
//! (`v1-baseline.json`). Fails when a parameter's recovery error grows or the fit % drops past
//! the set's tolerances, or when diagnosis names fewer of the hidden effects (recall) or more
//! effects that were not hidden; `--update-baseline` records the current figures instead.
//!
//! Recovery is measured against the generator's truth (an independent source: the parameters
//! the campaign was simulated with), never against an earlier fit.

use super::stages::{method_of, model_with_effects};
use anyhow::{bail, Context, Result};
use flexarm_datasets::{write_campaign_dir, CampaignSpec, Format};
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
    /// Slices the case belongs to (`fast` runs in CI; every case is in `full`).
    #[serde(default)]
    pub slices: Vec<String>,
    /// Experiments of this campaign, overriding the set's `fit.runs`.
    #[serde(default)]
    pub runs: Option<String>,
    /// Also diagnose the campaign (flexarm diagnose, default settings) and check which
    /// effects it names against the hidden ones.
    #[serde(default)]
    pub diagnose: bool,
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
    /// The cases.
    #[serde(rename = "case")]
    pub cases: Vec<Case>,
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

/// Runs one case in a scratch folder under `work`.
pub fn run_case(set: &RegressSet, case: &Case, work: &Path) -> Result<CaseResult> {
    let t0 = std::time::Instant::now();
    let rig = Rig::load(&set.rig).with_context(|| format!("loading rig `{}`", set.rig))?;
    let effects = (!case.effects.trim().is_empty()).then(|| case.effects.clone());
    let mut spec = CampaignSpec::new(rig.clone(), effects, case.seed);
    spec.runs = CampaignSpec::parse_runs(case.runs.as_deref().unwrap_or(&set.fit.runs))?;
    let dir = work.join(&case.name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir)?;
    }
    let camp = write_campaign_dir(&spec, &dir, Format::Csv)
        .with_context(|| format!("case {}: generating the campaign", case.name))?;
    let result = (|| -> Result<CaseResult> {
        let source = if rig.modal_table.is_some() {
            ModeSource::Table
        } else {
            ModeSource::Solve
        };
        let base = ArmModel::from_rig(&rig, source, None)?;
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
            let e = est
                .get(p)
                .with_context(|| format!("case {}: the fitted model has no `{p}`", case.name))?;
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
            fit_percent: Some(fit.fit_percent).filter(|f| f.is_finite()),
            status: serde_json::to_value(fit.status)?
                .as_str()
                .unwrap_or("?")
                .to_string(),
            elapsed_s: t0.elapsed().as_secs_f64(),
            error: None,
        })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    // A fit that cannot be made is a figure of the set too (recorded, compared).
    Ok(result.unwrap_or_else(|e| CaseResult {
        rel_err: BTreeMap::new(),
        fit_percent: None,
        status: "error".into(),
        elapsed_s: t0.elapsed().as_secs_f64(),
        error: Some(format!("{e:#}")),
        detection: None,
    }))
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
    let mut cases: Vec<&Case> = set
        .cases
        .iter()
        .filter(|c| opts.slice == "full" || c.slices.iter().any(|s| s == &opts.slice))
        .collect();
    if let Some(m) = opts.max {
        cases.truncate(m);
    }
    if cases.is_empty() {
        bail!("{}: no case in slice `{}`", opts.set.display(), opts.slice);
    }
    std::fs::create_dir_all(&opts.work)
        .with_context(|| format!("creating {}", opts.work.display()))?;
    let results: Vec<(String, Result<CaseResult>)> = cases
        .par_iter()
        .map(|c| (c.name.clone(), run_case(&set, c, &opts.work)))
        .collect();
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
    Ok((
        json!({"set": opts.set.display().to_string(), "version": set.version,
               "baseline": baseline_path.display().to_string(), "slice": opts.slice,
               "cases": ok.len() + errors.len(), "pass": pass, "checks": checks,
               "errors": errors, "results": ok}),
        pass,
    ))
}
