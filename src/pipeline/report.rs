//! The campaign report: `index.html` with the stage results as tables and one SVG figure per
//! run (measured against simulated force or angle). A view of the stage results recorded in
//! the manifest — the numbers are the ones the summary and `--json` carry.

use super::stages::{method_of, simulate_runs, Ctx};
use crate::figures::{file_stem, html_page, signals_figure, SignalPair};
use crate::svg::{escape, fmt_num};
use anyhow::Result;
use flexarm_identify::campaign::FitData;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::Path;

/// `fit 93.1 %` of a run's signal in the fit's block table, if it was fitted.
fn fit_note(fit: Option<&Value>, run_id: &str, signal: &str) -> Option<String> {
    fit?["blocks"]
        .as_array()?
        .iter()
        .find(|b| b["run_id"] == run_id && b["signal"] == signal)
        .and_then(|b| b["fit_percent"].as_f64())
        .map(|f| format!("fit {f:.1} %"))
        .or_else(|| Some("not in the fit".into()))
}

fn num(v: &Value) -> String {
    v.as_f64().map(fmt_num).unwrap_or_else(|| "–".into())
}

/// Writes `index.html` and the figures into `out`; returns the list of figures.
pub fn write_report(ctx: &Ctx, out: &Path) -> Result<Value> {
    let mut html = String::new();
    let _ = write!(
        html,
        "<h1>Campaign {c}</h1>\n<p>rig <code>{rig}</code>, {n} run files; stages: {stages}</p>\n",
        c = escape(ctx.campaign),
        rig = escape(&ctx.config.rig),
        n = ctx.files.len(),
        stages = escape(
            &["ingest", "identify", "diagnose", "stability", "replay"]
                .iter()
                .filter(|s| ctx.results.contains_key(**s))
                .copied()
                .collect::<Vec<_>>()
                .join(", ")
        ),
    );
    if let Some(ing) = ctx.results.get("ingest") {
        html.push_str("<h2>Runs</h2>\n<table><tr><th>run</th><th>experiment</th><th>samples</th><th>duration, s</th><th>file</th></tr>\n");
        for r in ing["runs"].as_array().into_iter().flatten() {
            let _ = writeln!(
                html,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                escape(r["run_id"].as_str().unwrap_or("")),
                escape(r["experiment"].as_str().unwrap_or("")),
                r["samples"],
                num(&r["duration_s"]),
                escape(r["file"].as_str().unwrap_or(""))
            );
        }
        html.push_str("</table>\n");
    }
    let fit = ctx
        .results
        .get("diagnose")
        .or_else(|| ctx.results.get("identify"));
    if let Some(d) = ctx.results.get("diagnose") {
        html.push_str("<h2>Diagnosis</h2>\n<table><tr><th>effect</th><th>fit % before</th><th>fit % after</th><th>ΔBIC</th><th>evidence</th></tr>\n");
        if let Some(f) = d["finding"].as_str() {
            let _ = writeln!(html, "<p>{}</p>", escape(f));
        }
        for e in d["accepted"].as_array().into_iter().flatten() {
            let _ = writeln!(
                html,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td style=\"text-align:left\">{}</td></tr>",
                escape(e["name"].as_str().unwrap_or("")),
                num(&e["gain"]["fit_percent_before"]),
                num(&e["gain"]["fit_percent_after"]),
                num(&e["gain"]["bic_delta"]),
                escape(e["evidence"].as_str().unwrap_or(""))
            );
        }
        html.push_str("</table>\n<p>diagnose's own report, with the baseline against the extended model: \
                       <a href=\"../diagnose/report/report.html\">diagnose/report/report.html</a></p>\n");
        for r in d["rejected"].as_array().into_iter().flatten() {
            let _ = writeln!(
                html,
                "<p>rejected <b>{}</b>: {}</p>",
                escape(r["name"].as_str().unwrap_or("")),
                escape(r["why"].as_str().unwrap_or(""))
            );
        }
    }
    if let Some(f) = fit {
        let _ = writeln!(
            html,
            "<h2>Fitted model</h2>\n<p>effects: {}; fit {} % (before: {} %), status {}</p>",
            escape(
                &f["effects"]
                    .as_array()
                    .map(|a| a
                        .iter()
                        .filter_map(|v| v.as_str())
                        .collect::<Vec<_>>()
                        .join(", "))
                    .filter(|s| !s.is_empty())
                    .unwrap_or_else(|| "none (locked-contact baseline)".into())
            ),
            num(&f["fit_percent"]),
            num(&f["fit_percent_before"]),
            escape(f["status"].as_str().unwrap_or("?"))
        );
        html.push_str(
            "<table><tr><th>parameter</th><th>value</th><th>95 % interval</th><th>unit</th></tr>\n",
        );
        let iv = &f["intervals_95"];
        for (k, v) in f["params"].as_object().into_iter().flatten() {
            let interval = iv
                .get(k)
                .and_then(|a| a.as_array())
                .map(|a| format!("[{}, {}]", num(&a[0]), num(&a[1])))
                .unwrap_or_default();
            let _ = writeln!(
                html,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                escape(k),
                num(v),
                interval,
                escape(f["units"][k].as_str().unwrap_or(""))
            );
        }
        html.push_str("</table>\n");
    }
    if let Some(s) = ctx.results.get("stability") {
        let _ = writeln!(
            html,
            "<h2>Stability of the force loop (Eq. 9)</h2>\n<p>K_v = {}, f_d = {} N: critical K_f \
             locked-linear {} (rig: {}); replayed with every fitted effect: {}</p>",
            num(&s["kv"]),
            num(&s["f_d"]),
            num(&s["critical_kf"]["locked_linear"]),
            num(&s["critical_kf"]["rig_locked_linear"]),
            num(&s["critical_kf"]["fitted"]),
        );
    }
    // Figures: measured against the model's simulation, run by run.
    let mut figures = Vec::new();
    if let Ok(tables) = ctx.tables() {
        let data = FitData::from_tables(&tables)?;
        let model = ctx.model()?;
        let sims = simulate_runs(&model, &data.runs, method_of(&ctx.config.identify.method))?;
        html.push_str("<h2>Measured and simulated</h2>\n");
        for (k, run) in data.runs.iter().enumerate() {
            let sim = sims[k].as_ref().filter(|s| s.len() == run.len());
            let mut pairs = Vec::new();
            if let (Some(y), Some(s)) = (&run.theta, sim) {
                pairs.push(SignalPair {
                    name: "theta".into(),
                    unit: "rad".into(),
                    measured: y,
                    model: &s.theta,
                    note: fit_note(fit, &run.run_id, "theta"),
                });
            }
            if let (Some(y), Some(s)) = (&run.force, sim) {
                if run.contact && s.force.len() == y.len() {
                    pairs.push(SignalPair {
                        name: "force".into(),
                        unit: "N".into(),
                        measured: y,
                        model: &s.force,
                        note: fit_note(fit, &run.run_id, "force"),
                    });
                }
            }
            if pairs.is_empty() {
                let _ = writeln!(
                    html,
                    "<p>{}: no simulation of the model to compare with</p>",
                    escape(&run.run_id)
                );
                continue;
            }
            let fig = signals_figure(
                &format!("{} — {}", run.run_id, run.experiment),
                Some("measured vs the model's simulation (same input), residual under each".into()),
                run.sample_period_s,
                &pairs,
            );
            let file = format!("fig-{}.svg", file_stem(&run.run_id));
            super::manifest::write_file(&out.join(&file), fig.to_svg().as_bytes())?;
            let _ = writeln!(
                html,
                "<p><img src=\"{}\" alt=\"{}\"></p>",
                escape(&file),
                escape(&run.run_id)
            );
            figures.push(file);
        }
    }
    let page = html_page(&format!("flexarm: {}", ctx.campaign), &html);
    super::manifest::write_file(&out.join("index.html"), page.as_bytes())?;
    Ok(json!({"html": "index.html", "figures": figures}))
}
