//! Plain hand-written SVG figures: stacked panels sharing one x axis, linear or logarithmic
//! axes with "nice" ticks, polylines (broken at NaN), vertical markers and a legend.
//!
//! Small on purpose: no plotting crate, the output is readable text that diffs well and
//! renders in any browser. Figures are views of result structs (see `commands::spectrum`),
//! never a second computation.

use std::fmt::Write as _;

/// Axis scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// Linear.
    Linear,
    /// Base-10 logarithmic (the range must be positive).
    Log,
}

/// One axis: label, scale and the data range shown.
#[derive(Debug, Clone)]
pub struct Axis {
    /// Label, with its unit.
    pub label: String,
    /// Linear or log.
    pub scale: Scale,
    /// Shown range `(lo, hi)`, `lo < hi` (positive for log).
    pub range: (f64, f64),
    /// Tick positions; `None` picks nice ones.
    pub ticks: Option<Vec<f64>>,
}

impl Axis {
    /// A linear axis.
    pub fn linear(label: impl Into<String>, range: (f64, f64)) -> Self {
        Self {
            label: label.into(),
            scale: Scale::Linear,
            range,
            ticks: None,
        }
    }

    /// An axis of the given scale.
    pub fn new(label: impl Into<String>, scale: Scale, range: (f64, f64)) -> Self {
        Self {
            label: label.into(),
            scale,
            range,
            ticks: None,
        }
    }

    /// Fixed tick positions.
    pub fn with_ticks(mut self, ticks: Vec<f64>) -> Self {
        self.ticks = Some(ticks);
        self
    }

    fn map(&self, v: f64) -> f64 {
        let (lo, hi) = self.range;
        match self.scale {
            Scale::Linear => (v - lo) / (hi - lo),
            Scale::Log => (v.log10() - lo.log10()) / (hi.log10() - lo.log10()),
        }
    }

    /// Major ticks (labelled) and minor ticks (unlabelled).
    fn tick_positions(&self) -> (Vec<f64>, Vec<f64>) {
        if let Some(t) = &self.ticks {
            return (t.clone(), Vec::new());
        }
        let (lo, hi) = self.range;
        match self.scale {
            Scale::Linear => (linear_ticks(lo, hi, 6), Vec::new()),
            Scale::Log => log_ticks(lo, hi),
        }
    }
}

/// "Nice" linear ticks (steps of 1, 2, 2.5 or 5 × 10^k), about `target` of them.
pub fn linear_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Vec::new();
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let e = raw.log10().floor() as i32;
    let mag = 10f64.powi(e);
    let m = [1.0, 2.0, 2.5, 5.0, 10.0]
        .into_iter()
        .find(|m| m * mag >= raw)
        .unwrap_or(10.0);
    let step = m * mag;
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    // k·m is exact; one division by a power of ten then rounds once (0.6, not 0.6000000000000001)
    let at = |k: i64| {
        if e < 0 {
            k as f64 * m / 10f64.powi(-e)
        } else {
            k as f64 * m * mag
        }
    };
    (first..=last)
        .map(at)
        .map(|v| if v == 0.0 { 0.0 } else { v }) // no -0
        .collect()
}

/// Decade ticks (labelled), with 2 and 5 labelled too when the range spans under two
/// decades; minor ticks at the other integers.
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return (Vec::new(), Vec::new());
    }
    let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let few = hi / lo < 100.0;
    let (mut major, mut minor) = (Vec::new(), Vec::new());
    for d in d0..=d1 {
        let base = 10f64.powi(d);
        for m in 1..10 {
            let v = m as f64 * base;
            if v < lo * (1.0 - 1e-9) || v > hi * (1.0 + 1e-9) {
                continue;
            }
            if m == 1 || (few && (m == 2 || m == 5)) {
                major.push(v);
            } else {
                minor.push(v);
            }
        }
    }
    (major, minor)
}

/// A compact tick label: up to 4 significant digits, no trailing zeros.
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.1e}");
    }
    let decimals = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// A line series.
#[derive(Debug, Clone)]
pub struct Series {
    /// `(x, y)` points; a non-finite coordinate breaks the line.
    pub points: Vec<(f64, f64)>,
    /// SVG colour.
    pub color: String,
    /// Stroke width in px.
    pub width: f64,
    /// Dash pattern (`"4 3"`), or `None` for solid.
    pub dash: Option<String>,
    /// Legend entry, or `None`.
    pub label: Option<String>,
}

impl Series {
    /// A solid line.
    pub fn line(points: Vec<(f64, f64)>, color: &str, width: f64) -> Self {
        Self {
            points,
            color: color.into(),
            width,
            dash: None,
            label: None,
        }
    }

    /// With a legend entry.
    pub fn labelled(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }

    /// Dashed.
    pub fn dashed(mut self, pattern: &str) -> Self {
        self.dash = Some(pattern.into());
        self
    }
}

/// A vertical marker line across every panel, with an optional label in the first panel.
#[derive(Debug, Clone)]
pub struct Marker {
    /// Position on the x axis.
    pub x: f64,
    /// Label printed beside the line in the top panel.
    pub label: Option<String>,
    /// SVG colour.
    pub color: String,
}

/// One panel: a y axis and its series. Horizontal reference lines are optional.
#[derive(Debug, Clone)]
pub struct Panel {
    /// The y axis.
    pub y: Axis,
    /// Series drawn in order.
    pub series: Vec<Series>,
    /// Horizontal dashed lines at these y values (e.g. a threshold).
    pub hlines: Vec<(f64, String)>,
    /// Relative height (panels share the plot height in these proportions).
    pub weight: f64,
    /// Shaded x intervals `(from, to, colour, label)` drawn under the series (e.g. the
    /// feedback side of a cross-correlation); the label sits at the top left of the band.
    pub bands: Vec<(f64, f64, String, Option<String>)>,
}

impl Panel {
    /// A panel with weight 1 and no reference lines.
    pub fn new(y: Axis, series: Vec<Series>) -> Self {
        Self {
            y,
            series,
            hlines: Vec::new(),
            weight: 1.0,
            bands: Vec::new(),
        }
    }
}

/// A figure: a title, panels stacked over one shared x axis, markers.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Title (top).
    pub title: String,
    /// A second, smaller line under the title.
    pub subtitle: Option<String>,
    /// The shared x axis (labelled under the bottom panel).
    pub x: Axis,
    /// Panels, top to bottom.
    pub panels: Vec<Panel>,
    /// Vertical markers.
    pub markers: Vec<Marker>,
    /// Width in px.
    pub width: f64,
    /// Height in px.
    pub height: f64,
}

/// XML text escaping.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

const MARGIN_LEFT: f64 = 70.0;
const MARGIN_RIGHT: f64 = 20.0;
const GAP: f64 = 18.0;
const FONT: &str = "font-family=\"Helvetica, Arial, sans-serif\"";

/// Opens an SVG document of `w × h` px on `s`: the root element, a white background, the
/// centred title and, if given, the subtitle under it (every figure of the binary starts so).
pub fn open_svg(s: &mut String, w: f64, h: f64, title: &str, subtitle: Option<&str>) {
    let _ = writeln!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" \
         viewBox=\"0 0 {w} {h}\" {FONT} font-size=\"12\">"
    );
    let _ = writeln!(s, "<rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>");
    let _ = writeln!(
        s,
        "<text x=\"{:.1}\" y=\"20\" text-anchor=\"middle\" font-size=\"15\" font-weight=\"bold\">{}</text>",
        w / 2.0,
        escape(title)
    );
    if let Some(sub) = subtitle {
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"38\" text-anchor=\"middle\" font-size=\"11\" fill=\"#444\">{}</text>",
            w / 2.0,
            escape(sub)
        );
    }
}

impl Figure {
    /// The figure as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        let mut s = String::new();
        let (w, h) = (self.width, self.height);
        let top = if self.subtitle.is_some() { 52.0 } else { 36.0 };
        let bottom = 46.0;
        let plot_w = w - MARGIN_LEFT - MARGIN_RIGHT;
        let total_weight: f64 = self.panels.iter().map(|p| p.weight).sum::<f64>().max(1e-9);
        let plot_h_all = h - top - bottom - GAP * (self.panels.len().saturating_sub(1)) as f64;
        open_svg(&mut s, w, h, &self.title, self.subtitle.as_deref());
        let mut y0 = top;
        let n = self.panels.len();
        for (pi, panel) in self.panels.iter().enumerate() {
            let ph = plot_h_all * panel.weight / total_weight;
            self.panel_svg(&mut s, pi, panel, y0, plot_w, ph, pi + 1 == n);
            y0 += ph + GAP;
        }
        s.push_str("</svg>\n");
        s
    }

    #[allow(clippy::too_many_arguments)]
    fn panel_svg(
        &self,
        s: &mut String,
        index: usize,
        panel: &Panel,
        y0: f64,
        pw: f64,
        ph: f64,
        last: bool,
    ) {
        let x0 = MARGIN_LEFT;
        let px = |v: f64| x0 + self.x.map(v) * pw;
        let py = |v: f64| y0 + (1.0 - panel.y.map(v)) * ph;
        let clip = format!("clip{index}");
        let _ = writeln!(
            s,
            "<clipPath id=\"{clip}\"><rect x=\"{x0:.1}\" y=\"{y0:.1}\" width=\"{pw:.1}\" height=\"{ph:.1}\"/></clipPath>"
        );
        // shaded bands, under the grid
        for (a, b, color, label) in &panel.bands {
            let (lo, hi) = self.x.range;
            let (a, b) = (a.max(lo), b.min(hi));
            if a.partial_cmp(&b) != Some(std::cmp::Ordering::Less) {
                continue;
            }
            let (xa, xb) = (px(a), px(b));
            let _ = writeln!(
                s,
                "<rect x=\"{xa:.1}\" y=\"{y0:.1}\" width=\"{:.1}\" height=\"{ph:.1}\" fill=\"{color}\" fill-opacity=\"0.35\"/>",
                xb - xa
            );
            if let Some(l) = label {
                let _ = writeln!(
                    s,
                    "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\" fill=\"#555\">{}</text>",
                    xa + 4.0,
                    y0 + 12.0,
                    escape(l)
                );
            }
        }
        // grid and ticks
        let (xmaj, xmin) = self.x.tick_positions();
        let (ymaj, ymin) = panel.y.tick_positions();
        for v in &xmin {
            let x = px(*v);
            let _ = writeln!(
                s,
                "<line x1=\"{x:.1}\" y1=\"{y0:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#eee\"/>",
                y0 + ph
            );
        }
        for v in &ymin {
            let y = py(*v);
            let _ = writeln!(
                s,
                "<line x1=\"{x0:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#eee\"/>",
                x0 + pw
            );
        }
        for v in &xmaj {
            let x = px(*v);
            let _ = writeln!(
                s,
                "<line x1=\"{x:.1}\" y1=\"{y0:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/>",
                y0 + ph
            );
            if last {
                let _ = writeln!(
                    s,
                    "<text x=\"{x:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
                    y0 + ph + 15.0,
                    fmt_num(*v)
                );
            }
        }
        for v in &ymaj {
            let y = py(*v);
            let _ = writeln!(
                s,
                "<line x1=\"{x0:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/>",
                x0 + pw
            );
            let _ = writeln!(
                s,
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
                x0 - 5.0,
                y + 4.0,
                fmt_num(*v)
            );
        }
        let _ = writeln!(
            s,
            "<text transform=\"translate({:.1},{:.1}) rotate(-90)\" text-anchor=\"middle\">{}</text>",
            x0 - 50.0,
            y0 + ph / 2.0,
            escape(&panel.y.label)
        );
        if last {
            let _ = writeln!(
                s,
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
                x0 + pw / 2.0,
                y0 + ph + 34.0,
                escape(&self.x.label)
            );
        }
        // reference lines
        for (v, color) in &panel.hlines {
            let y = py(*v);
            if (y0..=y0 + ph).contains(&y) {
                let _ = writeln!(
                    s,
                    "<line x1=\"{x0:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{color}\" stroke-dasharray=\"5 4\"/>",
                    x0 + pw
                );
            }
        }
        // markers
        for (mi, m) in self.markers.iter().enumerate() {
            if !self.in_x(m.x) {
                continue;
            }
            let x = px(m.x);
            let _ = writeln!(
                s,
                "<line x1=\"{x:.1}\" y1=\"{y0:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"{}\" stroke-dasharray=\"3 3\"/>",
                y0 + ph,
                m.color
            );
            if index == 0 {
                if let Some(label) = &m.label {
                    // staggered rows so that close markers stay readable; labels that would
                    // run off the right edge are drawn to the left of their line
                    let row = (mi % 3) as f64;
                    let width_px = 6.2 * label.chars().count() as f64;
                    let (lx, anchor) = if x + 4.0 + width_px > x0 + pw {
                        (x - 4.0, "end")
                    } else {
                        (x + 4.0, "start")
                    };
                    let _ = writeln!(
                        s,
                        "<text x=\"{lx:.1}\" y=\"{:.1}\" fill=\"{}\" font-size=\"11\" text-anchor=\"{anchor}\">{}</text>",
                        y0 + 13.0 + 13.0 * row,
                        m.color,
                        escape(label)
                    );
                }
            }
        }
        // series
        let _ = writeln!(s, "<g clip-path=\"url(#{clip})\" fill=\"none\">");
        for ser in &panel.series {
            let dash = ser
                .dash
                .as_ref()
                .map(|d| format!(" stroke-dasharray=\"{d}\""))
                .unwrap_or_default();
            for run in self.polyline_runs(ser, &panel.y) {
                let pts: Vec<String> = run
                    .iter()
                    .map(|(x, y)| format!("{:.2},{:.2}", px(*x), py(*y)))
                    .collect();
                let _ = writeln!(
                    s,
                    "<polyline points=\"{}\" stroke=\"{}\" stroke-width=\"{}\" stroke-linejoin=\"round\"{dash}/>",
                    pts.join(" "),
                    ser.color,
                    ser.width
                );
            }
        }
        s.push_str("</g>\n");
        let _ = writeln!(
            s,
            "<rect x=\"{x0:.1}\" y=\"{y0:.1}\" width=\"{pw:.1}\" height=\"{ph:.1}\" fill=\"none\" stroke=\"#333\"/>"
        );
        // legend, bottom right, on a white box
        let entries = panel.series.iter().filter(|s| s.label.is_some()).count();
        let box_h = 14.0 * entries as f64 + 6.0;
        let longest = panel
            .series
            .iter()
            .filter_map(|s| s.label.as_ref())
            .map(|l| l.chars().count())
            .max()
            .unwrap_or(0);
        let box_w = 36.0 + 6.2 * longest as f64;
        let lx = x0 + pw - box_w;
        let mut ly = y0 + ph - box_h + 14.0;
        if entries > 0 {
            let _ = writeln!(
                s,
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{box_h:.1}\" fill=\"white\" fill-opacity=\"0.85\" stroke=\"#ccc\"/>",
                lx - 4.0,
                y0 + ph - box_h - 2.0,
                box_w
            );
        }
        for ser in panel.series.iter().filter(|s| s.label.is_some()) {
            let dash = ser
                .dash
                .as_ref()
                .map(|d| format!(" stroke-dasharray=\"{d}\""))
                .unwrap_or_default();
            let _ = writeln!(
                s,
                "<line x1=\"{lx:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{}\" stroke-width=\"{}\"{dash}/>",
                ly - 4.0,
                lx + 22.0,
                ly - 4.0,
                ser.color,
                ser.width.max(1.5)
            );
            let _ = writeln!(
                s,
                "<text x=\"{:.1}\" y=\"{ly:.1}\" font-size=\"11\">{}</text>",
                lx + 27.0,
                escape(ser.label.as_deref().unwrap_or_default())
            );
            ly += 14.0;
        }
    }

    fn in_x(&self, v: f64) -> bool {
        let (lo, hi) = self.x.range;
        v.is_finite() && v >= lo && v <= hi && (self.x.scale == Scale::Linear || v > 0.0)
    }

    /// Splits a series into drawable runs: non-finite points, points off a log axis and
    /// points outside the x range end a run.
    fn polyline_runs(&self, ser: &Series, y: &Axis) -> Vec<Vec<(f64, f64)>> {
        let mut runs = Vec::new();
        let mut cur: Vec<(f64, f64)> = Vec::new();
        for &(xv, yv) in &ser.points {
            let ok = self.in_x(xv) && yv.is_finite() && (y.scale == Scale::Linear || yv > 0.0);
            if ok {
                cur.push((xv, yv));
            } else if !cur.is_empty() {
                runs.push(std::mem::take(&mut cur));
            }
        }
        if !cur.is_empty() {
            runs.push(cur);
        }
        runs.retain(|r| !r.is_empty());
        runs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_linear_ticks() {
        assert_eq!(
            linear_ticks(0.0, 1.0, 5),
            vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
        );
        assert_eq!(linear_ticks(-180.0, 180.0, 4), vec![-100.0, 0.0, 100.0]);
        let t = linear_ticks(-37.0, 12.0, 5);
        assert_eq!(t, vec![-30.0, -20.0, -10.0, 0.0, 10.0]);
        assert!(linear_ticks(1.0, 1.0, 5).is_empty());
    }

    #[test]
    fn log_ticks_decades_and_minors() {
        let (maj, min) = log_ticks(0.5, 500.0);
        assert_eq!(maj, vec![1.0, 10.0, 100.0]);
        assert!(min.contains(&0.5) && min.contains(&200.0) && !min.contains(&600.0));
        let (maj, _) = log_ticks(1.0, 50.0);
        assert_eq!(maj, vec![1.0, 2.0, 5.0, 10.0, 20.0, 50.0]);
    }

    #[test]
    fn numbers_and_escaping() {
        assert_eq!(fmt_num(2.5), "2.5");
        assert_eq!(fmt_num(100.0), "100");
        assert_eq!(fmt_num(-0.25), "-0.25");
        assert_eq!(fmt_num(1e-6), "1.0e-6");
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }

    #[test]
    fn breaks_lines_at_nan_and_keeps_document_well_formed() {
        let fig = Figure {
            title: "T & <x>".into(),
            subtitle: None,
            x: Axis::new("f [Hz]", Scale::Log, (1.0, 100.0)),
            panels: vec![Panel::new(
                Axis::linear("y", (0.0, 1.0)),
                vec![Series::line(
                    vec![
                        (1.0, 0.1),
                        (2.0, 0.2),
                        (3.0, f64::NAN),
                        (4.0, 0.4),
                        (5.0, 0.5),
                    ],
                    "black",
                    1.0,
                )],
            )],
            markers: vec![Marker {
                x: 3.0,
                label: Some("m".into()),
                color: "red".into(),
            }],
            width: 600.0,
            height: 400.0,
        };
        let svg = fig.to_svg();
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("T &amp; &lt;x&gt;"));
        assert_eq!(svg.matches('<').count(), svg.matches('>').count());
    }
}
