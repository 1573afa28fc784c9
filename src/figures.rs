//! Figure and table builders for the reports of a fit (`identify --report`, and the
//! `diagnose` / pipeline reports that reuse them), plus a report folder written whole.
//!
//! Every builder is a *view*: it takes numbers the library already computed (measured and
//! simulated signals, [`CorrelationTest`]s, [`Frf`]s, a fit's estimates) and lays them out
//! with the plotter of [`crate::svg`]; nothing here estimates anything.
//!
//! - [`signals_figure`]: measured against model signals of one run, one panel per signal with
//!   its residual (measured − model) underneath.
//! - [`correlation_figure`]: residual autocorrelation and input–residual cross-correlation as
//!   stems with their 99 % bounds; negative lags of a cross-correlation are shaded as the
//!   feedback side (Ljung §16.6: there they show the loop, not model error).
//! - [`spectrum_figure`]: magnitude (dB) and coherence of frequency responses over a
//!   frequency band, with modes marked by vertical lines.
//! - [`Table`]: one table as Markdown and as HTML; [`html_page`] wraps HTML into a page.
//! - [`ReportDir`]: files collected in memory, then written as a folder in one rename.

// The builders form an API for the diagnose and pipeline commands; not every one is called
// by every command.
#![allow(dead_code)]

use crate::svg::{self, Axis, Figure, Marker, Panel, Scale, Series};
use flexarm_identify::spectral::Frf;
use flexarm_identify::stats::{CorrelationTest, CrossCorrelationTest};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Colour of measured data.
pub const MEASURED: &str = "#7a7a7a";
/// Colour of the model.
pub const MODEL: &str = "#1f4e9c";
/// Colour of residuals.
pub const RESIDUAL: &str = "#b5461f";
/// Colour of bounds and marked modes.
pub const BOUND: &str = "#c33";
/// Fill of the feedback side of a cross-correlation.
pub const FEEDBACK_FILL: &str = "#f3e3c3";

/// Most points drawn per series: longer signals are reduced to a min/max envelope per
/// bucket, which keeps every peak (a plain stride would drop impacts and spikes).
pub const MAX_POINTS: usize = 1600;

/// Reduces `y` sampled every `dt` from `t0` to at most about `max_points` points: each bucket
/// of samples contributes its minimum and maximum, in time order.
pub fn envelope(t0: f64, dt: f64, y: &[f64], max_points: usize) -> Vec<(f64, f64)> {
    let n = y.len();
    if n <= max_points.max(4) {
        return y
            .iter()
            .enumerate()
            .map(|(k, v)| (t0 + k as f64 * dt, *v))
            .collect();
    }
    let buckets = (max_points / 2).max(2);
    let per = n.div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets);
    for start in (0..n).step_by(per) {
        let end = (start + per).min(n);
        let (mut kmin, mut kmax) = (start, start);
        for k in start..end {
            // NaN compares false: it never becomes the min or max of a bucket
            if y[k] < y[kmin] || !y[kmin].is_finite() {
                kmin = k;
            }
            if y[k] > y[kmax] || !y[kmax].is_finite() {
                kmax = k;
            }
        }
        let (a, b) = if kmin <= kmax {
            (kmin, kmax)
        } else {
            (kmax, kmin)
        };
        out.push((t0 + a as f64 * dt, y[a]));
        if b != a {
            out.push((t0 + b as f64 * dt, y[b]));
        }
    }
    out
}

/// Finite range of several slices, padded by `frac` of the span (a flat signal gets ±1 or
/// ±10 % of its level).
pub fn padded_range<'a>(values: impl IntoIterator<Item = &'a [f64]>, frac: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values {
        for x in v.iter().filter(|x| x.is_finite()) {
            lo = lo.min(*x);
            hi = hi.max(*x);
        }
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
        let d = if hi.abs() > 0.0 { 0.1 * hi.abs() } else { 1.0 };
        return (lo - d, hi + d);
    }
    (lo - frac * span, hi + frac * span)
}

/// One signal of a run: measured and model, same length and sample period.
#[derive(Debug, Clone)]
pub struct SignalPair<'a> {
    /// Column name (`theta`, `force`, ...).
    pub name: String,
    /// Unit of the column (`rad`, `N`, ...).
    pub unit: String,
    /// Measured samples.
    pub measured: &'a [f64],
    /// Model samples (simulated, not one-step predicted).
    pub model: &'a [f64],
    /// A note for the legend (e.g. `fit 93.1 %` or `not in the fit`).
    pub note: Option<String>,
}

/// Measured against model signals of one run: per signal a panel with both, and under it a
/// thinner panel with the residual `measured − model` in the signal's unit.
pub fn signals_figure(
    title: &str,
    subtitle: Option<String>,
    sample_period_s: f64,
    signals: &[SignalPair<'_>],
) -> Figure {
    let n = signals
        .iter()
        .map(|s| s.measured.len().min(s.model.len()))
        .max()
        .unwrap_or(0);
    let t_end = (n.max(2) - 1) as f64 * sample_period_s;
    let mut panels = Vec::new();
    for s in signals {
        let m = s.measured.len().min(s.model.len());
        let (y, yh) = (&s.measured[..m], &s.model[..m]);
        let resid: Vec<f64> = y.iter().zip(yh).map(|(a, b)| a - b).collect();
        let model_label = match &s.note {
            Some(note) => format!("model ({note})"),
            None => "model".to_string(),
        };
        let mut p = Panel::new(
            Axis::linear(
                format!("{} [{}]", s.name, s.unit),
                padded_range([y, yh], 0.06),
            ),
            vec![
                Series::line(envelope(0.0, sample_period_s, y, MAX_POINTS), MEASURED, 1.0)
                    .labelled("measured"),
                Series::line(envelope(0.0, sample_period_s, yh, MAX_POINTS), MODEL, 1.4)
                    .labelled(model_label),
            ],
        );
        p.weight = 1.0;
        panels.push(p);
        let mut r = Panel::new(
            Axis::linear(
                format!("residual [{}]", s.unit),
                padded_range([resid.as_slice()], 0.08),
            ),
            vec![Series::line(
                envelope(0.0, sample_period_s, &resid, MAX_POINTS),
                RESIDUAL,
                1.0,
            )],
        );
        r.hlines.push((0.0, "#888".into()));
        r.weight = 0.45;
        panels.push(r);
    }
    let height = 90.0 + 230.0 * signals.len().max(1) as f64;
    Figure {
        title: title.to_string(),
        subtitle,
        x: Axis::linear("time [s]", (0.0, t_end)),
        panels,
        markers: Vec::new(),
        width: 900.0,
        height,
    }
}

/// One correlation panel: values per lag with the half-width of the 99 % band.
#[derive(Debug, Clone, PartialEq)]
pub struct CorrelationPanel {
    /// Y-axis label (e.g. `autocorr ε_force`).
    pub label: String,
    /// Lags in samples (any order).
    pub lags: Vec<i64>,
    /// Normalized correlation per lag.
    pub values: Vec<f64>,
    /// Half-width of the 99 % band per lag.
    pub bound_99: Vec<f64>,
    /// Shade the negative lags as the feedback side.
    pub feedback_side: bool,
}

impl CorrelationPanel {
    /// The residual autocorrelation of a whiteness test (lags ≥ 1).
    pub fn autocorrelation(label: impl Into<String>, t: &CorrelationTest) -> Self {
        Self {
            label: label.into(),
            lags: t.lags.clone(),
            values: t.values.clone(),
            bound_99: t.bound_99.clone(),
            feedback_side: false,
        }
    }

    /// An input–residual cross-correlation over negative and positive lags.
    pub fn cross_correlation(label: impl Into<String>, t: &CrossCorrelationTest) -> Self {
        let mut idx: Vec<(i64, f64, f64)> = Vec::new();
        for c in [&t.negative, &t.positive] {
            for ((l, v), b) in c.lags.iter().zip(&c.values).zip(&c.bound_99) {
                idx.push((*l, *v, *b));
            }
        }
        idx.sort_by_key(|e| e.0);
        Self {
            label: label.into(),
            lags: idx.iter().map(|e| e.0).collect(),
            values: idx.iter().map(|e| e.1).collect(),
            bound_99: idx.iter().map(|e| e.2).collect(),
            feedback_side: true,
        }
    }
}

/// Correlations as stems over lag with the 99 % band dashed; all panels share the lag axis
/// (`−max_lag..max_lag` when a panel has negative lags, else `0..max_lag`).
pub fn correlation_figure(
    title: &str,
    subtitle: Option<String>,
    panels: &[CorrelationPanel],
) -> Figure {
    let max_lag = panels
        .iter()
        .flat_map(|p| p.lags.iter().map(|l| l.unsigned_abs()))
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let any_negative = panels.iter().any(|p| p.lags.iter().any(|l| *l < 0));
    let x_lo = if any_negative { -max_lag - 0.5 } else { -0.5 };
    let x_hi = max_lag + 0.5;
    let mut out = Vec::new();
    for p in panels {
        let mut stems = Vec::with_capacity(3 * p.lags.len());
        for (l, v) in p.lags.iter().zip(&p.values) {
            stems.push((*l as f64, 0.0));
            stems.push((*l as f64, *v));
            stems.push((f64::NAN, f64::NAN));
        }
        let mut order: Vec<usize> = (0..p.lags.len()).collect();
        order.sort_by_key(|&i| p.lags[i]);
        let upper: Vec<(f64, f64)> = order
            .iter()
            .map(|&i| (p.lags[i] as f64, p.bound_99[i]))
            .collect();
        let lower: Vec<(f64, f64)> = upper.iter().map(|(x, b)| (*x, -b)).collect();
        let peak = p
            .values
            .iter()
            .chain(&p.bound_99)
            .filter(|v| v.is_finite())
            .fold(0.0f64, |a, v| a.max(v.abs()));
        let lim = (1.15 * peak).max(1e-3);
        let mut panel = Panel::new(
            Axis::linear(p.label.clone(), (-lim, lim)),
            vec![
                Series::line(stems, MODEL, 1.6),
                Series::line(upper, BOUND, 1.0)
                    .dashed("5 3")
                    .labelled("99 % bound"),
                Series::line(lower, BOUND, 1.0).dashed("5 3"),
            ],
        );
        panel.hlines.push((0.0, "#888".into()));
        if p.feedback_side {
            panel.bands.push((
                x_lo,
                -0.5,
                FEEDBACK_FILL.into(),
                Some("lags < 0: feedback side (input after residual)".into()),
            ));
        }
        out.push(panel);
    }
    Figure {
        title: title.to_string(),
        subtitle,
        x: Axis::linear("lag [samples]", (x_lo, x_hi)),
        panels: out,
        markers: Vec::new(),
        width: 900.0,
        height: 80.0 + 190.0 * panels.len().max(1) as f64,
    }
}

/// One frequency response to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct SpectrumCurve {
    /// Legend entry.
    pub label: String,
    /// Bin frequencies in Hz.
    pub freq_hz: Vec<f64>,
    /// `|H|` per bin (linear; drawn in dB).
    pub magnitude: Vec<f64>,
    /// Coherence per bin, if it has one.
    pub coherence: Option<Vec<f64>>,
    /// SVG colour.
    pub color: String,
    /// Dashed line.
    pub dashed: bool,
}

impl SpectrumCurve {
    /// A curve from an estimated frequency response.
    pub fn from_frf(label: impl Into<String>, frf: &Frf, color: &str) -> Self {
        Self {
            label: label.into(),
            freq_hz: frf.freq_hz.clone(),
            magnitude: frf.magnitude(),
            coherence: Some(frf.coherence.clone()),
            color: color.into(),
            dashed: false,
        }
    }
}

/// A vertical mark on a spectrum (a fitted mode).
#[derive(Debug, Clone, PartialEq)]
pub struct ModeMark {
    /// Frequency in Hz.
    pub hz: f64,
    /// Label printed beside the line.
    pub label: String,
}

/// Magnitude (dB) over a log frequency axis in `band_hz`, a coherence panel when any curve
/// has one, and the modes marked.
pub fn spectrum_figure(
    title: &str,
    subtitle: Option<String>,
    magnitude_label: &str,
    curves: &[SpectrumCurve],
    band_hz: (f64, f64),
    marks: &[ModeMark],
) -> Figure {
    let (lo, hi) = (band_hz.0.max(1e-6), band_hz.1.max(band_hz.0 * 1.01));
    let in_band = |f: f64| f >= lo && f <= hi;
    let mut mags = Vec::new();
    let mut cohs = Vec::new();
    let mut db_values: Vec<f64> = Vec::new();
    for c in curves {
        let pts: Vec<(f64, f64)> = c
            .freq_hz
            .iter()
            .zip(&c.magnitude)
            .filter(|(f, _)| in_band(**f))
            .map(|(f, m)| (*f, 20.0 * m.log10()))
            .collect();
        db_values.extend(pts.iter().map(|p| p.1).filter(|v| v.is_finite()));
        let mut s = Series::line(pts, &c.color, 1.5).labelled(c.label.clone());
        if c.dashed {
            s = s.dashed("5 3");
        }
        mags.push(s);
        if let Some(coh) = &c.coherence {
            let pts: Vec<(f64, f64)> = c
                .freq_hz
                .iter()
                .zip(coh)
                .filter(|(f, _)| in_band(**f))
                .map(|(f, g)| (*f, *g))
                .collect();
            let mut s = Series::line(pts, &c.color, 1.2).labelled(format!("γ² {}", c.label));
            if c.dashed {
                s = s.dashed("5 3");
            }
            cohs.push(s);
        }
    }
    let mut panels = vec![Panel::new(
        Axis::linear(magnitude_label, padded_range([db_values.as_slice()], 0.08)),
        mags,
    )];
    if !cohs.is_empty() {
        let mut p = Panel::new(
            Axis::linear("coherence γ²", (0.0, 1.02)).with_ticks(vec![0.0, 0.25, 0.5, 0.75, 1.0]),
            cohs,
        );
        p.weight = 0.45;
        panels.push(p);
    }
    Figure {
        title: title.to_string(),
        subtitle,
        x: Axis::new("frequency [Hz]", Scale::Log, (lo, hi)),
        panels,
        markers: marks
            .iter()
            .map(|m| Marker {
                x: m.hz,
                label: Some(m.label.clone()),
                color: BOUND.into(),
            })
            .collect(),
        width: 900.0,
        height: 560.0,
    }
}

/// A table rendered as Markdown or HTML (cells are plain text; HTML escapes them).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    /// Column titles.
    pub header: Vec<String>,
    /// Rows (each as long as the header).
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these column titles.
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        Self {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row (padded or cut to the header's width).
    pub fn row<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) -> &mut Self {
        let mut r: Vec<String> = cells.into_iter().map(Into::into).collect();
        r.resize(self.header.len(), String::new());
        self.rows.push(r);
        self
    }

    /// GitHub-flavoured Markdown (`|` in cells escaped).
    pub fn to_markdown(&self) -> String {
        let cell = |c: &str| c.replace('|', "\\|").replace('\n', " ");
        let mut s = String::new();
        let _ = writeln!(
            s,
            "| {} |",
            self.header
                .iter()
                .map(|h| cell(h))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(s, "|{}", "---|".repeat(self.header.len()));
        for r in &self.rows {
            let _ = writeln!(
                s,
                "| {} |",
                r.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | ")
            );
        }
        s
    }

    /// An HTML `<table>`.
    pub fn to_html(&self) -> String {
        let mut s = String::from("<table>\n<thead><tr>");
        for h in &self.header {
            let _ = write!(s, "<th>{}</th>", svg::escape(h));
        }
        s.push_str("</tr></thead>\n<tbody>\n");
        for r in &self.rows {
            s.push_str("<tr>");
            for c in r {
                let _ = write!(s, "<td>{}</td>", svg::escape(c));
            }
            s.push_str("</tr>\n");
        }
        s.push_str("</tbody>\n</table>\n");
        s
    }
}

/// A small standalone HTML page around `body` (already HTML).
pub fn html_page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n\
         <style>\nbody{{font-family:Helvetica,Arial,sans-serif;max-width:960px;margin:2em auto;\
         padding:0 1em;color:#222}}\ntable{{border-collapse:collapse;margin:1em 0}}\n\
         th,td{{border:1px solid #ccc;padding:3px 8px;text-align:right}}\n\
         th:first-child,td:first-child{{text-align:left}}\nth{{background:#f2f2f2}}\n\
         img{{max-width:100%;border:1px solid #ddd;margin:0.5em 0}}\n</style>\n</head>\n<body>\n{}\
         </body>\n</html>\n",
        svg::escape(title),
        body
    )
}

/// A file name made from free text (run ids): ASCII letters, digits, `-`, `_` and `.` kept,
/// anything else `_`.
pub fn file_stem(text: &str) -> String {
    let s: String = text
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let s = s.trim_start_matches('.').to_string();
    if s.is_empty() {
        "run".into()
    } else {
        s
    }
}

/// Name of the file that marks a folder as a flexarm report (it may be replaced).
pub const REPORT_MARKER: &str = ".flexarm-report";

/// Errors of [`ReportDir`] (the binary wraps them with `anyhow` context).
#[derive(Debug)]
pub struct ReportError {
    /// The folder or file concerned.
    pub path: PathBuf,
    /// What was being done or what is wrong.
    pub message: String,
}

impl std::fmt::Display for ReportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "report folder {}: {}", self.path.display(), self.message)
    }
}

impl std::error::Error for ReportError {}

/// The files of a report, held in memory and written as one folder: into a temporary sibling
/// first, then renamed into place, so a reader sees the old report or the new one, never
/// half of one. The target must not exist, be an empty folder, or be an earlier flexarm
/// report (which is replaced).
#[derive(Debug, Clone, Default)]
pub struct ReportDir {
    files: Vec<(String, Vec<u8>)>,
}

impl ReportDir {
    /// An empty report.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or replaces) a file by name (a plain file name, no folders).
    pub fn add(&mut self, name: impl Into<String>, content: impl Into<Vec<u8>>) {
        let name = name.into();
        let content = content.into();
        match self.files.iter_mut().find(|(n, _)| *n == name) {
            Some(f) => f.1 = content,
            None => self.files.push((name, content)),
        }
    }

    /// Names of the files, in the order added.
    pub fn names(&self) -> Vec<&str> {
        self.files.iter().map(|(n, _)| n.as_str()).collect()
    }

    /// Content of a file.
    pub fn get(&self, name: &str) -> Option<&[u8]> {
        self.files
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| c.as_slice())
    }

    /// Checks that a report could be written to `dir` (before long work): the parent is an
    /// existing folder, and `dir` is absent, an empty folder or an earlier report.
    pub fn check_target(dir: &Path) -> Result<(), ReportError> {
        let err = |m: String| ReportError {
            path: dir.to_path_buf(),
            message: m,
        };
        let parent = match dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if dir.file_name().is_none() {
            return Err(err("names no folder (it ends in `..` or is a root)".into()));
        }
        match std::fs::metadata(&parent) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => return Err(err(format!("{} is not a folder", parent.display()))),
            Err(e) => {
                return Err(err(format!(
                    "parent folder {} is not usable: {e}",
                    parent.display()
                )))
            }
        }
        match std::fs::symlink_metadata(dir) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(err(e.to_string())),
            Ok(m) if !m.is_dir() => Err(err("exists and is not a folder".into())),
            Ok(_) => {
                if dir.join(REPORT_MARKER).is_file() {
                    return Ok(());
                }
                let empty = std::fs::read_dir(dir)
                    .map_err(|e| err(e.to_string()))?
                    .next()
                    .is_none();
                if empty {
                    Ok(())
                } else {
                    Err(err(
                        "exists, is not empty and is not an earlier flexarm report \
                         (refusing to replace it)"
                            .into(),
                    ))
                }
            }
        }
    }

    /// Writes the report to `dir`, whole or not at all.
    pub fn write(&self, dir: &Path) -> Result<(), ReportError> {
        Self::check_target(dir)?;
        for (n, _) in &self.files {
            if n.is_empty() || n.contains(['/', '\\']) || n == "." || n == ".." {
                return Err(ReportError {
                    path: dir.to_path_buf(),
                    message: format!("bad file name `{n}`"),
                });
            }
        }
        // A temporary sibling folder, filled and renamed into place (an earlier report is
        // moved aside and removed); files and folder get the modes the umask asks for.
        let fail = |e: flexarm_ingest::IngestError| ReportError {
            path: dir.to_path_buf(),
            message: e.to_string(),
        };
        let staged = flexarm_ingest::StagedDir::new(dir).map_err(fail)?;
        for (name, content) in &self.files {
            flexarm_ingest::write_bytes_atomic(&staged.path().join(name), content).map_err(fail)?;
        }
        flexarm_ingest::write_bytes_atomic(
            &staged.path().join(REPORT_MARKER),
            b"written by flexarm\n",
        )
        .map_err(fail)?;
        staged.commit().map_err(fail)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_keeps_extremes_and_bounds_the_point_count() {
        let mut y: Vec<f64> = (0..20_000).map(|k| (k as f64 * 0.01).sin()).collect();
        y[12_345] = 7.0;
        y[3_333] = -9.0;
        let e = envelope(0.0, 1e-3, &y, 1000);
        assert!(e.len() <= 1002, "{}", e.len());
        assert!(e.iter().any(|p| p.1 == 7.0 && (p.0 - 12.345).abs() < 1e-9));
        assert!(e.iter().any(|p| p.1 == -9.0));
        assert!(e.windows(2).all(|w| w[0].0 < w[1].0));
        let short = envelope(1.0, 0.5, &[1.0, 2.0, 3.0], 1000);
        assert_eq!(short, vec![(1.0, 1.0), (1.5, 2.0), (2.0, 3.0)]);
    }

    #[test]
    fn tables_escape_their_cells() {
        let mut t = Table::new(["name", "value"]);
        t.row(["a|b", "<1>"]).row(["c"]);
        let md = t.to_markdown();
        assert!(md.contains("a\\|b"));
        assert_eq!(md.lines().count(), 4);
        assert!(md.lines().nth(2).unwrap().ends_with("| <1> |"));
        let html = t.to_html();
        assert!(html.contains("<td>&lt;1&gt;</td>"));
        assert_eq!(html.matches("<tr>").count(), 3);
        assert_eq!(file_stem("../a b/c"), "_a_b_c");
    }

    #[test]
    fn correlation_figure_draws_stems_bounds_and_the_feedback_side() {
        let t = CrossCorrelationTest {
            positive: CorrelationTest {
                lags: vec![0, 1, 2],
                values: vec![0.1, -0.05, 0.02],
                bound_99: vec![0.08; 3],
                outside: vec![0],
                statistic: 1.0,
                dof: 3,
                p_value: 0.5,
                passes: true,
            },
            negative: CorrelationTest {
                lags: vec![-2, -1],
                values: vec![0.3, 0.2],
                bound_99: vec![0.08; 2],
                outside: vec![-2, -1],
                statistic: 1.0,
                dof: 2,
                p_value: 0.001,
                passes: false,
            },
        };
        let p = CorrelationPanel::cross_correlation("r_ue", &t);
        assert_eq!(p.lags, vec![-2, -1, 0, 1, 2]);
        assert_eq!(p.values[0], 0.3);
        let svg = correlation_figure("x", None, &[p]).to_svg();
        // five stems (one polyline each) and two bound lines
        assert_eq!(svg.matches("<polyline").count(), 7);
        assert!(svg.contains("feedback side"));
        assert_eq!(svg.matches('<').count(), svg.matches('>').count());
    }

    #[test]
    fn report_dir_is_written_whole_and_replaces_only_reports() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("rep");
        let mut r = ReportDir::new();
        r.add("index.md", "# hi\n");
        r.add("a.svg", "<svg/>");
        r.write(&target).unwrap();
        assert_eq!(
            std::fs::read_to_string(target.join("a.svg")).unwrap(),
            "<svg/>"
        );
        // an earlier report is replaced, leaving no temporary folders
        let mut r2 = ReportDir::new();
        r2.add("index.md", "# again\n");
        r2.write(&target).unwrap();
        assert!(!target.join("a.svg").exists());
        let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
        assert_eq!(left.len(), 1);
        // a folder with other content is refused
        let other = d.path().join("other");
        std::fs::create_dir(&other).unwrap();
        std::fs::write(other.join("keep.txt"), "x").unwrap();
        let e = r2.write(&other).unwrap_err();
        assert!(e.to_string().contains("not empty"), "{e}");
        assert!(other.join("keep.txt").exists());
        // a missing parent is refused before anything is written
        let e = ReportDir::check_target(&d.path().join("no/such/rep")).unwrap_err();
        assert!(e.to_string().contains("parent folder"), "{e}");
    }
}
