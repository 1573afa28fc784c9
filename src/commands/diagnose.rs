//! `flexarm diagnose CAMPAIGN_DIR --rig paper --json [--params-out FIT.json] [--report DIR]`
//! (cli.md, issue 6): baseline, residual signatures, greedy effect search, gains; the report
//! is a view of the same [`Diagnosis`] the JSON prints.

use super::{load_model, print_json, Modes};
use crate::svg;
use anyhow::{bail, Context, Result};
use flexarm_identify::campaign::FitData;
use flexarm_identify::diagnose::{
    diagnose, load_campaign_with, simulate_runs, CampaignFiles, DiagnoseSettings, Diagnosis,
};
use flexarm_identify::fit::FitSettings;
use flexarm_identify::paramfile::ParamFile;
use flexarm_identify::problem::Method;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `flexarm diagnose`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A folder of runs (only files with run-file extensions are opened), or run files.
    #[arg(required = true)]
    pub campaign: Vec<PathBuf>,
    /// Built-in rig (`paper`, `rigid`) or a TOML rig file.
    #[arg(long, default_value = "paper")]
    pub rig: String,
    /// Modal data: the rig's table or solved from Eq. 2.
    #[arg(long, value_enum)]
    pub modes: Option<Modes>,
    /// Effects that may be named, comma-separated (default: all eight of cli.md).
    #[arg(long, value_delimiter = ',')]
    pub candidates: Option<Vec<String>>,
    /// Screen every remaining effect each round, not only those a signature points to.
    #[arg(long)]
    pub screen_all: bool,
    /// Leave out of fitting and scoring the force-controlled runs whose measured loop does
    /// not settle (limit cycle, divergence), with a note each (by default they are fitted up
    /// to a divergence's onset).
    #[arg(long)]
    pub leave_out_unsettled: bool,
    /// Score the blocks of runs whose measured force loop diverged as they are, below 0 %
    /// too (by default they count as no lower than 0 % in the held-out fit: a model that
    /// predicts the divergence with another phase is no worse there than one that predicts
    /// none).
    #[arg(long)]
    pub raw_diverged_scores: bool,
    /// Minimum held-out fit % gain to accept an effect (percentage points).
    #[arg(long, default_value_t = 0.5)]
    pub min_gain_percent: f64,
    /// K_v of the critical-gain comparison.
    #[arg(long, default_value_t = 0.05)]
    pub kv: f64,
    /// f_d of the critical-gain replay, N.
    #[arg(long, default_value_t = 1.0)]
    pub fd: f64,
    /// Skip the critical-gain comparison.
    #[arg(long)]
    pub no_stability: bool,
    /// Write the final model's parameter file (read by `simulate --params`, `stability --params`).
    #[arg(long)]
    pub params_out: Option<PathBuf>,
    /// Write a Markdown + HTML report with SVG figures into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let t0 = Instant::now();
    let (rig, model) = load_model(&args.rig, args.modes, None)?;
    let modes = match (args.modes, rig.modal_table.is_some()) {
        (Some(Modes::Table), _) | (None, true) => "table",
        _ => "solve",
    };
    let rig_loop = rig.controller.as_ref().map(|c| c.metadata());
    let (data, files) =
        load_campaign_with(&args.campaign, rig_loop.as_deref()).with_context(|| {
            format!(
                "loading the campaign {}",
                args.campaign
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
    let load_s = t0.elapsed().as_secs_f64();
    let mut settings = DiagnoseSettings {
        screen_all: args.screen_all,
        leave_out_unsettled: args.leave_out_unsettled,
        floor_diverged: !args.raw_diverged_scores,
        min_gain_percent: args.min_gain_percent,
        stability: (!args.no_stability).then_some((args.kv, args.fd)),
        ..DiagnoseSettings::default()
    };
    if let Some(c) = &args.candidates {
        settings.candidates = c.clone();
    }
    if !(args.kv.is_finite() && args.fd.is_finite() && args.fd > 0.0) {
        bail!("--kv and --fd must be finite, --fd > 0");
    }
    let d = diagnose(&model, &rig, &data, &settings).context("diagnosing the campaign")?;
    if let Some(out) = &args.params_out {
        let fs = FitSettings {
            free: Some(d.fit.estimates.iter().map(|e| e.name.clone()).collect()),
            method: settings.method,
            nelder_mead_iters: 0,
            lm_iters: settings.refit_lm_iters,
            initial_estimates: false,
            reweight_passes: 0,
            staged_start: false,
            // The diagnosis' own intervals: diagnose does not widen them.
            direct_intervals: false,
            ..FitSettings::default().without_final_searches()
        };
        let inputs: Vec<&Path> = files.read.iter().map(PathBuf::as_path).collect();
        let pf = ParamFile::from_fit(&args.rig, modes, &d.final_model, &d.fit, &fs, &inputs)?;
        pf.write(out)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    if let Some(dir) = &args.report {
        write_report(dir, &d, &data, &files, settings.method)
            .with_context(|| format!("writing the report in {}", dir.display()))?;
    }
    let mut v = to_json(&d, &files);
    v["elapsed_s"] = json!(t0.elapsed().as_secs_f64());
    v["load_s"] = json!(load_s);
    if args.json {
        return print_json(&v);
    }
    println!("{}", d.finding);
    for e in &d.effects {
        println!(
            "  + {:<20} {:6.1} → {:6.1} %  BIC {:+.0}",
            e.name, e.gain.fit_percent_before, e.gain.fit_percent_after, e.gain.bic_delta
        );
    }
    for r in &d.rejected {
        println!("  - {:<20} {}", r.name, r.why);
    }
    Ok(())
}

/// The cli.md JSON (plus detail keys that scripts may ignore).
pub fn to_json(d: &Diagnosis, files: &CampaignFiles) -> Value {
    json!({
        "baseline": {
            "fit_percent": d.baseline.fit_percent,
            "nrmse": d.baseline.nrmse,
            "bic": d.baseline.bic,
            "per_experiment": d.baseline.per_experiment,
            "params": d.baseline_fit.params_map(),
            // Extensions of cli.md (docs/horizon-scores.md): k-step-ahead held-out fit %.
            "held_out_horizons": d.baseline.horizons,
        },
        "effects": d.effects.iter().map(|e| {
            let mut v = json!({
                "name": e.name,
                "evidence": e.evidence,
                "gain": {
                    "fit_percent_before": e.gain.fit_percent_before,
                    "fit_percent_after": e.gain.fit_percent_after,
                    "bic_delta": e.gain.bic_delta,
                },
                "params": e.params,
            });
            // An extension of cli.md: the partner of an effect accepted as a pair.
            if let Some(w) = &e.accepted_with {
                v["accepted_with"] = json!(w);
            }
            v
        }).collect::<Vec<_>>(),
        "final": {
            "fit_percent": d.final_fit.fit_percent,
            "nrmse": d.final_fit.nrmse,
            "bic": d.final_fit.bic,
            "params": d.final_params(),
            "intervals_95": d.fit.intervals_map(),
            "per_experiment": d.final_fit.per_experiment,
            "held_out_horizons": d.final_fit.horizons,
        },
        // Which held-out score the candidates were compared on: `free_run`, or
        // `horizon_0.100_s` when the baseline's free-run fit could not rank models (the
        // gains are then in that score; docs/horizon-scores.md).
        "score": d.score,
        "rejected": d.rejected.iter().map(|r| json!({
            "name": r.name, "why": r.why, "screened": r.screened,
        })).collect::<Vec<_>>(),
        "signatures": d.signatures,
        "residual_tests": d.residual_tests,
        "critical_kf": d.critical_kf,
        "split": d.split,
        "stages": d.stages,
        "finding": d.finding,
        "inputs": files.read.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "skipped": files.skipped.iter().map(|(p, w)| json!({"path": p.display().to_string(), "why": w})).collect::<Vec<_>>(),
        "notes": d.notes,
    })
}

/// One output file, whole or not at all, with the mode the umask asks for.
fn write_atomic(path: &Path, text: &str) -> Result<()> {
    Ok(flexarm_ingest::write_bytes_atomic(path, text.as_bytes())?)
}

fn pts(t: &[f64], y: &[f64], n: usize) -> Vec<(f64, f64)> {
    t.iter().zip(y).take(n).map(|(a, b)| (*a, *b)).collect()
}

fn range_of(ys: &[&[f64]]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for y in ys {
        for v in y.iter().filter(|v| v.is_finite()) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    if lo.is_nan() || hi.is_nan() || lo >= hi {
        (lo - 1.0, hi + 1.0)
    } else {
        let m = 0.05 * (hi - lo);
        (lo - m, hi + m)
    }
}

/// Measured vs baseline vs extended for one run (the first 0.3 s of a step, else 2 s).
fn run_figure(
    run: &flexarm_identify::campaign::FitRun,
    base: Option<&flexarm_simulate::Trace>,
    fin: Option<&flexarm_simulate::Trace>,
    baseline_label: &str,
) -> Option<svg::Figure> {
    let ts = run.sample_period_s;
    let span_s = if run.experiment == "step" { 0.3 } else { 2.0 };
    let n = ((span_s / ts) as usize).min(run.len());
    let t: Vec<f64> = (0..n).map(|k| k as f64 * ts).collect();
    let mut panels = Vec::new();
    let mut add = |label: &str,
                   meas: Option<&Vec<f64>>,
                   pick: fn(&flexarm_simulate::Trace) -> &Vec<f64>| {
        let Some(m) = meas else { return };
        let b = base.map(pick).filter(|v| v.len() >= n);
        let f = fin.map(pick).filter(|v| v.len() >= n);
        let mut ys: Vec<&[f64]> = vec![&m[..n]];
        if let Some(b) = b {
            ys.push(&b[..n]);
        }
        if let Some(f) = f {
            ys.push(&f[..n]);
        }
        let mut series = vec![svg::Series::line(pts(&t, m, n), "#222", 1.0).labelled("measured")];
        if let Some(b) = b {
            series.push(
                svg::Series::line(pts(&t, b, n), "#c0392b", 1.2)
                    .dashed("5 3")
                    .labelled(baseline_label),
            );
        }
        if let Some(f) = f {
            series
                .push(svg::Series::line(pts(&t, f, n), "#1f4e9c", 1.4).labelled("extended model"));
        }
        panels.push(svg::Panel::new(
            svg::Axis::linear(label, range_of(&ys)),
            series,
        ));
    };
    // A run whose metadata states its own units (device counts) is drawn in them.
    let own_units = run.meta("units").is_some();
    let label = |name: &str, si: &str| {
        if own_units {
            format!("{name} (as logged)")
        } else {
            format!("{name} ({si})")
        }
    };
    if run.contact {
        add(&label("force", "N"), run.force.as_ref(), |t| &t.force);
    }
    add(&label("theta", "rad"), run.theta.as_ref(), |t| &t.theta);
    if !run.contact {
        add(&label("theta_dot", "rad/s"), run.theta_dot.as_ref(), |t| {
            &t.theta_dot
        });
    }
    if panels.is_empty() {
        return None;
    }
    Some(svg::Figure {
        title: format!("{} ({})", run.run_id, run.experiment),
        subtitle: Some("measured vs baseline vs extended model (simulated, not predicted)".into()),
        x: svg::Axis::linear("time (s)", (0.0, n as f64 * ts)),
        panels,
        markers: Vec::new(),
        width: 820.0,
        height: 420.0,
    })
}

fn md_table(head: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = format!("| {} |\n|{}\n", head.join(" | "), "---|".repeat(head.len()));
    for r in rows {
        let _ = writeln!(s, "| {} |", r.join(" | "));
    }
    s
}

fn html_table(head: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = String::from("<table>\n<tr>");
    for h in head {
        let _ = write!(s, "<th>{}</th>", svg::escape(h));
    }
    s.push_str("</tr>\n");
    for r in rows {
        s.push_str("<tr>");
        for c in r {
            let _ = write!(s, "<td>{}</td>", svg::escape(c));
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</table>\n");
    s
}

fn f1(x: f64) -> String {
    format!("{x:.1}")
}

/// Writes `report.md`, `report.html` and the SVG figures into `dir`.
pub fn write_report(
    dir: &Path,
    d: &Diagnosis,
    data: &FitData,
    files: &CampaignFiles,
    method: Method,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let base_sims = simulate_runs(&d.baseline_model, data, method)?;
    let fin_sims = simulate_runs(&d.final_model, data, method)?;
    // One figure per experiment: its first held-out run, else its first run. Runs of no
    // experiment of the run format (`other`) have no kind in common: each held-out one gets
    // its figure (at most eight).
    let mut figures: Vec<(String, String)> = Vec::new();
    let mut exps: Vec<&str> = data.runs.iter().map(|r| r.experiment.as_str()).collect();
    exps.dedup();
    exps.sort();
    exps.dedup();
    let mut picks: Vec<usize> = Vec::new();
    for x in exps {
        let held_out = |r: &flexarm_identify::campaign::FitRun| {
            r.experiment == x && d.split.held_out.contains(&r.run_id)
        };
        if x == "other" {
            let all: Vec<usize> = (0..data.runs.len())
                .filter(|&k| held_out(&data.runs[k]))
                .take(8)
                .collect();
            if !all.is_empty() {
                picks.extend(all);
                continue;
            }
        }
        let pick = data
            .runs
            .iter()
            .position(held_out)
            .or_else(|| data.runs.iter().position(|r| r.experiment == x));
        picks.extend(pick);
    }
    let label = format!(
        "baseline ({})",
        match flexarm_identify::diagnose::baseline_name(&d.baseline_model) {
            "locked-contact" => "locked contact",
            other => other,
        }
    );
    for k in picks {
        let x = data.runs[k].experiment.as_str();
        if let Some(fig) = run_figure(
            &data.runs[k],
            base_sims[k].as_ref(),
            fin_sims[k].as_ref(),
            &label,
        ) {
            let name = format!("fit_{}.svg", data.runs[k].run_id);
            write_atomic(&dir.join(&name), &fig.to_svg())?;
            figures.push((name, format!("{} ({})", data.runs[k].run_id, x)));
        }
    }
    let effects_rows: Vec<Vec<String>> = d
        .effects
        .iter()
        .map(|e| {
            vec![
                format!("accepted: {}", e.name),
                f1(e.gain.fit_percent_before),
                f1(e.gain.fit_percent_after),
                format!("{:+.0}", e.gain.bic_delta),
                e.evidence.clone(),
            ]
        })
        .chain(d.rejected.iter().map(|r| {
            let (b, a, bic) = match r.screened {
                Some(g) => (
                    f1(g.fit_percent_before),
                    f1(g.fit_percent_after),
                    format!("{:+.0}", g.bic_delta),
                ),
                None => ("–".into(), "–".into(), "–".into()),
            };
            vec![format!("rejected: {}", r.name), b, a, bic, r.why.clone()]
        }))
        .collect();
    let eff_head = [
        "effect",
        "held-out fit % before",
        "after",
        "ΔBIC",
        "evidence / why",
    ];
    let sig_rows: Vec<Vec<String>> = d
        .signatures
        .iter()
        .map(|s| {
            vec![
                s.name.clone(),
                format!("{:.4}", s.value),
                format!("{:.4}", s.threshold),
                s.unit.clone(),
                if s.fired { "yes".into() } else { "no".into() },
                s.points_to.join(", "),
                s.detail.clone(),
            ]
        })
        .collect();
    let sig_head = [
        "signature",
        "value",
        "threshold",
        "unit",
        "fired",
        "points to",
        "measured",
    ];
    let par_rows: Vec<Vec<String>> = d
        .fit
        .estimates
        .iter()
        .map(|e| {
            vec![
                e.name.clone(),
                format!("{:.6}", e.value),
                e.unit.clone(),
                e.interval_95
                    .map(|(a, b)| format!("[{a:.6}, {b:.6}]"))
                    .unwrap_or_else(|| "not identifiable".into()),
            ]
        })
        .collect();
    let par_head = ["parameter", "value", "unit", "95 % interval"];
    let exp_rows: Vec<Vec<String>> = d
        .baseline
        .per_experiment
        .iter()
        .map(|b| {
            let f = d
                .final_fit
                .per_experiment
                .iter()
                .find(|x| x.experiment == b.experiment)
                .map(|x| x.fit_percent)
                .unwrap_or(f64::NAN);
            vec![
                b.experiment.clone(),
                if b.held_out {
                    "held out".into()
                } else {
                    "estimation".into()
                },
                f1(b.fit_percent),
                f1(f),
                b.runs.join(", "),
            ]
        })
        .collect();
    let exp_head = [
        "experiment",
        "data",
        "baseline fit %",
        "final fit %",
        "runs",
    ];
    let res_rows: Vec<Vec<String>> = d
        .residual_tests
        .iter()
        .map(|r| {
            vec![
                r.run_id.clone(),
                r.signal.clone(),
                if r.white {
                    "pass".into()
                } else {
                    "fail".into()
                },
                if r.independent_of_input {
                    "pass".into()
                } else {
                    "fail".into()
                },
                format!("{:.0} %", 100.0 * r.model_error_significant_fraction),
                r.model_error_peak_hz.map(f1).unwrap_or_else(|| "–".into()),
            ]
        })
        .collect();
    let res_head = [
        "run",
        "signal",
        "whiteness (99 %)",
        "input cross-corr., lags ≥ 0",
        "model-error model outside 99 %",
        "its peak (Hz)",
    ];
    let stage_rows: Vec<Vec<String>> = d
        .stages
        .iter()
        .map(|s| vec![s.stage.clone(), format!("{:.2}", s.seconds)])
        .collect();
    let kf = d
        .critical_kf
        .map(|k| {
            format!(
                "Critical K_f at K_v = {}: locked baseline {}, extended model (replay, f_d = {} N) {}.",
                k.kv,
                k.baseline.map(|v| format!("{v:.4}")).unwrap_or_else(|| "–".into()),
                k.fd,
                k.final_model.map(|v| format!("{v:.3}")).unwrap_or_else(|| "none below 0.5".into())
            )
        })
        .unwrap_or_default();
    // Markdown.
    let mut md = String::new();
    let _ = writeln!(md, "# Diagnosis\n\n{}\n", d.finding);
    let _ = writeln!(
        md,
        "Runs read: {} ({} held out: {}). Skipped unopened: {}.\n",
        files.read.len(),
        d.split.held_out.len(),
        d.split.held_out.join(", "),
        if files.skipped.is_empty() {
            "none".to_string()
        } else {
            files
                .skipped
                .iter()
                .map(|(p, _)| {
                    p.file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .into_owned()
                })
                .collect::<Vec<_>>()
                .join(", ")
        }
    );
    let _ = writeln!(md, "## Effects\n\n{}", md_table(&eff_head, &effects_rows));
    let _ = writeln!(
        md,
        "## Fit per experiment\n\n{}\n{kf}\n",
        md_table(&exp_head, &exp_rows)
    );
    for (f, cap) in &figures {
        let _ = writeln!(md, "![{cap}]({f})\n");
    }
    let _ = writeln!(
        md,
        "## Residual signatures (baseline)\n\n{}",
        md_table(&sig_head, &sig_rows)
    );
    let _ = writeln!(
        md,
        "## Residual tests (baseline, estimation runs)\n\n{}",
        md_table(&res_head, &res_rows)
    );
    let _ = writeln!(
        md,
        "## Fitted parameters (final model)\n\n{}",
        md_table(&par_head, &par_rows)
    );
    let _ = writeln!(
        md,
        "## Time per stage (s)\n\n{}",
        md_table(&["stage", "s"], &stage_rows)
    );
    write_atomic(&dir.join("report.md"), &md)?;
    // HTML.
    let mut h = String::from(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>flexarm diagnosis</title>\n\
         <style>body{font-family:Helvetica,Arial,sans-serif;max-width:1000px;margin:2em auto}\
         table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 6px;\
         font-size:13px;vertical-align:top}</style></head><body>\n",
    );
    let _ = writeln!(h, "<h1>Diagnosis</h1>\n<p>{}</p>", svg::escape(&d.finding));
    let _ = writeln!(
        h,
        "<h2>Effects</h2>\n{}",
        html_table(&eff_head, &effects_rows)
    );
    let _ = writeln!(
        h,
        "<h2>Fit per experiment</h2>\n{}<p>{}</p>",
        html_table(&exp_head, &exp_rows),
        svg::escape(&kf)
    );
    for (f, cap) in &figures {
        let _ = writeln!(
            h,
            "<figure><img src=\"{f}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
            svg::escape(cap),
            svg::escape(cap)
        );
    }
    let _ = writeln!(
        h,
        "<h2>Residual signatures (baseline)</h2>\n{}",
        html_table(&sig_head, &sig_rows)
    );
    let _ = writeln!(
        h,
        "<h2>Residual tests (baseline, estimation runs)</h2>\n{}",
        html_table(&res_head, &res_rows)
    );
    let _ = writeln!(
        h,
        "<h2>Fitted parameters (final model)</h2>\n{}",
        html_table(&par_head, &par_rows)
    );
    let _ = writeln!(
        h,
        "<h2>Time per stage (s)</h2>\n{}",
        html_table(&["stage", "s"], &stage_rows)
    );
    h.push_str("</body></html>\n");
    write_atomic(&dir.join("report.html"), &h)?;
    Ok(())
}
