//! The summary across campaigns: one row per campaign (status and error, effects, fit %
//! before and after, key parameters with their 95 % intervals, critical gains, what ran),
//! built as a polars `DataFrame` and written as Parquet (through Arrow IPC and the arrow-rs
//! Parquet writer the run tables use, so polars needs only its `ipc` feature) and CSV.

use super::manifest::{write_file, Action};
use super::{Outcome, Shard};
use anyhow::{Context, Result};
use polars::prelude::{Column, CompatLevel, DataFrame, IpcWriter, NamedFrom, SerWriter, Series};
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Parameters reported in the summary (cli.md names), each with `_lo` / `_hi` of its 95 %
/// interval.
pub const KEY_PARAMS: [&str; 8] = [
    "mode1_hz",
    "mode2_hz",
    "mode1_zeta",
    "mode2_zeta",
    "friction_coulomb_nm",
    "friction_static_nm",
    "sensor_stiffness_n_per_m",
    "actuation_delay_s",
];

/// One row per outcome, as JSON (the same values the DataFrame holds).
pub fn rows(outcomes: &[Outcome]) -> Vec<Value> {
    outcomes
        .iter()
        .map(|o| {
            let fit = o.results.get("diagnose").or_else(|| o.results.get("identify"));
            let ing = o.results.get("ingest");
            let stab = o.results.get("stability");
            let mut r = json!({
                "campaign": o.name,
                "status": o.status,
                "failed_stage": o.failed_stage,
                "error": o.error,
                "files": o.files,
                "runs": ing.and_then(|i| i["runs"].as_array()).map(|a| a.len()),
                "samples": ing.and_then(|i| i["samples"].as_u64()),
                "effects": fit.and_then(|f| f["effects"].as_array()).map(|a| {
                    a.iter().filter_map(|v| v.as_str()).collect::<Vec<_>>().join(",")
                }),
                "fit_percent_before": fit.and_then(|f| {
                    f["fit_percent_before"].as_f64().or_else(|| f["baseline"]["fit_percent"].as_f64())
                }),
                "fit_percent_after": fit.and_then(|f| {
                    f["fit_percent"].as_f64().or_else(|| f["final"]["fit_percent"].as_f64())
                }),
                "critical_kf_locked": stab.and_then(|s| s["critical_kf"]["locked_linear"].as_f64()),
                "critical_kf_fitted": stab.and_then(|s| s["critical_kf"]["fitted"].as_f64()),
                "stages_ran": o.stages.iter().filter(|s| s.1 == Action::Ran).count(),
                "stages_skipped": o.stages.iter().filter(|s| s.1 == Action::Skipped).count(),
                "elapsed_s": o.elapsed_s,
            });
            for p in KEY_PARAMS {
                let v = fit.and_then(|f| f["params"][p].as_f64());
                let iv = fit.and_then(|f| f["intervals_95"][p].as_array().cloned());
                r[p] = json!(v);
                r[format!("{p}_lo")] = json!(iv.as_ref().and_then(|a| a[0].as_f64()));
                r[format!("{p}_hi")] = json!(iv.as_ref().and_then(|a| a[1].as_f64()));
            }
            r
        })
        .collect()
}

/// Column names in order, and whether each is text.
pub fn columns() -> Vec<(String, bool)> {
    let mut c: Vec<(String, bool)> = [
        ("campaign", true),
        ("status", true),
        ("failed_stage", true),
        ("error", true),
        ("files", false),
        ("runs", false),
        ("samples", false),
        ("effects", true),
        ("fit_percent_before", false),
        ("fit_percent_after", false),
    ]
    .iter()
    .map(|(n, t)| (n.to_string(), *t))
    .collect();
    for p in KEY_PARAMS {
        for s in ["", "_lo", "_hi"] {
            c.push((format!("{p}{s}"), false));
        }
    }
    for n in [
        "critical_kf_locked",
        "critical_kf_fitted",
        "stages_ran",
        "stages_skipped",
        "elapsed_s",
    ] {
        c.push((n.to_string(), false));
    }
    c
}

/// The summary rows as a polars DataFrame (text columns `str`, numbers `f64`, nulls where a
/// value does not apply).
pub fn dataframe(rows: &[Value]) -> Result<DataFrame> {
    let cols: Vec<Column> = columns()
        .into_iter()
        .map(|(name, text)| {
            let s = if text {
                let v: Vec<Option<String>> = rows
                    .iter()
                    .map(|r| r[&name].as_str().map(str::to_string))
                    .collect();
                Series::new(name.as_str().into(), v)
            } else {
                let v: Vec<Option<f64>> = rows.iter().map(|r| r[&name].as_f64()).collect();
                Series::new(name.as_str().into(), v)
            };
            s.into()
        })
        .collect();
    DataFrame::new(rows.len(), cols).context("building the summary DataFrame")
}

fn parquet_bytes(df: &mut DataFrame, label: &Path) -> Result<Vec<u8>> {
    let mut ipc = Vec::new();
    IpcWriter::new(&mut ipc)
        .with_compat_level(CompatLevel::oldest())
        .finish(df)
        .context("encoding the summary as Arrow IPC")?;
    let reader = arrow_ipc::reader::FileReader::try_new(std::io::Cursor::new(ipc), None)
        .context("reading the summary back as Arrow")?;
    let schema = reader.schema();
    let mut out = Vec::new();
    {
        let mut w = parquet::arrow::ArrowWriter::try_new(&mut out, schema, None)
            .with_context(|| format!("writing {}", label.display()))?;
        for b in reader {
            w.write(&b?)?;
        }
        w.close()?;
    }
    Ok(out)
}

fn csv_field(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) => {
            if s.contains([',', '"', '\n', '\r']) {
                format!("\"{}\"", s.replace('"', "\"\""))
            } else {
                s.clone()
            }
        }
        other => other.to_string(),
    }
}

fn csv_text(rows: &[Value]) -> String {
    let cols = columns();
    let mut s = cols
        .iter()
        .map(|c| c.0.as_str())
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    for r in rows {
        let line: Vec<String> = cols.iter().map(|c| csv_field(&r[&c.0])).collect();
        s.push_str(&line.join(","));
        s.push('\n');
    }
    s
}

fn f(v: &Value, digits: usize) -> String {
    v.as_f64()
        .map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

/// The summary as a text table (what the command prints).
pub fn text_table(rows: &[Value]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<24} {:<7} {:<34} {:>15} {:>26} {:>8} {:>8} {:>5}",
        "campaign",
        "status",
        "effects",
        "fit % bef→aft",
        "mode1_hz [95 %]",
        "kf_lock",
        "kf_fit",
        "ran"
    );
    for r in rows {
        let mode1 = match (
            r["mode1_hz"].as_f64(),
            r["mode1_hz_lo"].as_f64(),
            r["mode1_hz_hi"].as_f64(),
        ) {
            (Some(v), Some(a), Some(b)) => format!("{v:.3} [{a:.3}, {b:.3}]"),
            (Some(v), _, _) => format!("{v:.3}"),
            _ => "–".into(),
        };
        let fit = format!(
            "{}→{}",
            f(&r["fit_percent_before"], 1),
            f(&r["fit_percent_after"], 1)
        );
        let eff = r["effects"]
            .as_str()
            .map(|e| if e.is_empty() { "none" } else { e })
            .unwrap_or("–");
        let _ = writeln!(
            s,
            "{:<24} {:<7} {:<34} {:>15} {:>26} {:>8} {:>8} {:>2}/{:<2}",
            r["campaign"].as_str().unwrap_or(""),
            r["status"].as_str().unwrap_or(""),
            eff,
            fit,
            mode1,
            f(&r["critical_kf_locked"], 4),
            f(&r["critical_kf_fitted"], 3),
            r["stages_ran"],
            r["stages_skipped"],
        );
        if let Some(e) = r["error"].as_str() {
            let _ = writeln!(
                s,
                "    error ({}): {e}",
                r["failed_stage"].as_str().unwrap_or("?")
            );
        }
    }
    s
}

/// Writes `summary.{parquet,csv,json}` (or `summary-shard-I-of-N.*`) into `out`.
pub fn write_summary(
    out: &Path,
    outcomes: &[Outcome],
    shard: Option<Shard>,
) -> Result<(Vec<Value>, String, Vec<PathBuf>)> {
    let rows = rows(outcomes);
    let mut df = dataframe(&rows)?;
    let stem = match shard {
        Some(s) => format!("summary-shard-{}-of-{}", s.index, s.count),
        None => "summary".to_string(),
    };
    let pq = out.join(format!("{stem}.parquet"));
    let csv = out.join(format!("{stem}.csv"));
    let js = out.join(format!("{stem}.json"));
    write_file(&pq, &parquet_bytes(&mut df, &pq)?)?;
    write_file(&csv, csv_text(&rows).as_bytes())?;
    write_file(&js, serde_json::to_string_pretty(&rows)?.as_bytes())?;
    Ok((rows.clone(), text_table(&rows), vec![pq, csv, js]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_quotes_what_needs_it_and_frame_has_every_column() {
        assert_eq!(csv_field(&json!("a,b")), "\"a,b\"");
        assert_eq!(csv_field(&json!("say \"x\"")), "\"say \"\"x\"\"\"");
        assert_eq!(csv_field(&Value::Null), "");
        assert_eq!(csv_field(&json!(1.5)), "1.5");
        let rows = vec![
            json!({"campaign": "a", "status": "ok", "mode1_hz": 23.7, "mode1_hz_lo": 23.6}),
            json!({"campaign": "b", "status": "failed", "error": "x.csv: line 3"}),
        ];
        let df = dataframe(&rows).unwrap();
        assert_eq!(df.height(), 2);
        assert_eq!(df.width(), columns().len());
        let text = csv_text(&rows);
        assert_eq!(text.lines().count(), 3);
        assert!(text
            .lines()
            .nth(2)
            .unwrap()
            .starts_with("b,failed,,x.csv: line 3,"));
    }
}
