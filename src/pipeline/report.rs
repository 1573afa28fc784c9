//! The campaign report: `index.html` with the stage results as tables and one SVG figure per
//! run (measured against simulated force or angle). A view of the stage results recorded in
//! the manifest — the numbers are the ones the summary and `--json` carry.

use super::stages::{method_of, simulate_runs, Ctx};
use crate::svg::{escape, fmt_num, Axis, Figure, Panel, Series};
use anyhow::Result;
use flexarm_identify::campaign::FitData;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::Path;

/// At most this many points per drawn series (evenly decimated; enough for a 900 px figure).
const MAX_POINTS: usize = 1800;

fn decimate(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    let step = n.div_ceil(MAX_POINTS).max(1);
    (0..n).step_by(step).map(|i| (t[i], y[i])).collect()
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

fn num(v: &Value) -> String {
    v.as_f64().map(fmt_num).unwrap_or_else(|| "–".into())
}

/// Writes `index.html` and the figures into `out`; returns the list of figures.
pub fn write_report(ctx: &Ctx, out: &Path) -> Result<Value> {
    let mut html = String::new();
    let _ = write!(
        html,
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>flexarm: {c}</title>\
         <style>body{{font-family:Helvetica,Arial,sans-serif;max-width:980px;margin:2em auto}}\
         table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 8px;text-align:right}}\
         th{{background:#eee}}td:first-child{{text-align:left}}</style></head><body>\n\
         <h1>Campaign {c}</h1>\n<p>rig <code>{rig}</code>, {n} run files; stages: {stages}</p>\n",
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
        for e in d["effects"].as_array().into_iter().flatten() {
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
        html.push_str("</table>\n");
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
            let (name, unit, y, ys) = match (&run.force, &run.theta) {
                (Some(f), _) if run.contact => (
                    "force",
                    "N",
                    f.clone(),
                    sims[k].as_ref().map(|s| s.force.clone()),
                ),
                (_, Some(th)) => (
                    "theta",
                    "rad",
                    th.clone(),
                    sims[k].as_ref().map(|s| s.theta.clone()),
                ),
                _ => continue,
            };
            let t: Vec<f64> = (0..y.len())
                .map(|i| i as f64 * run.sample_period_s)
                .collect();
            let mut series =
                vec![Series::line(decimate(&t, &y), "#1f77b4", 1.2).labelled("measured")];
            let mut all: Vec<f64> = y.clone();
            if let Some(ys) = ys.filter(|s| s.len() == y.len()) {
                all.extend(ys.iter().copied());
                series.push(
                    Series::line(decimate(&t, &ys), "#d62728", 1.2)
                        .dashed("5 3")
                        .labelled("simulated"),
                );
            }
            let fig = Figure {
                title: format!("{} — {}", run.run_id, run.experiment),
                subtitle: Some(format!("{name}: measured vs model")),
                x: Axis::linear("time, s", (0.0, t.last().copied().unwrap_or(1.0).max(1e-3))),
                panels: vec![Panel::new(
                    Axis::linear(format!("{name}, {unit}"), range(all.into_iter())),
                    series,
                )],
                markers: Vec::new(),
                width: 900.0,
                height: 300.0,
            };
            let file = format!("fig-{}.svg", sanitize(&run.run_id));
            super::manifest::write_file(&out.join(&file), fig.to_svg().as_bytes())?;
            let _ = writeln!(
                html,
                "<p><img src=\"{}\" alt=\"{}\" width=\"900\"></p>",
                escape(&file),
                escape(&run.run_id)
            );
            figures.push(file);
        }
    }
    html.push_str("</body></html>\n");
    super::manifest::write_file(&out.join("index.html"), html.as_bytes())?;
    Ok(json!({"html": "index.html", "figures": figures}))
}

fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}
