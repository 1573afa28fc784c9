//! A categorical heat map (raster) as hand-written SVG: one or more panels side by side over
//! the same grid, each cell coloured by its category, a legend, optional vertical markers.
//! Used for the stability maps of `flexarm stability --map` (class of each replay over
//! `K_f × f_d` or `K_f × K_v`).

use crate::svg::{escape, fmt_num, linear_ticks, open_svg};
use std::fmt::Write as _;

/// One panel: a label and the category index of every cell, row-major (`y` outer, `x` inner).
#[derive(Debug, Clone)]
pub struct RasterPanel {
    /// Panel title.
    pub label: String,
    /// Category index per cell (`usize::MAX`: no data, drawn grey).
    pub cells: Vec<usize>,
}

/// A figure of raster panels sharing the grid and the legend.
#[derive(Debug, Clone)]
pub struct HeatMap {
    /// Title.
    pub title: String,
    /// Smaller line under the title.
    pub subtitle: Option<String>,
    /// x axis label (with unit).
    pub x_label: String,
    /// y axis label (with unit).
    pub y_label: String,
    /// Grid values along x (cell centres, increasing).
    pub xs: Vec<f64>,
    /// Grid values along y (cell centres, increasing).
    pub ys: Vec<f64>,
    /// Categories: name and SVG colour.
    pub categories: Vec<(String, String)>,
    /// Panels, left to right.
    pub panels: Vec<RasterPanel>,
    /// Vertical markers `(x, label)` drawn in every panel (e.g. a critical gain).
    pub markers: Vec<(f64, String)>,
}

/// Cell edges from centres: midpoints, the outer ones half a step outside.
fn edges(c: &[f64]) -> Vec<f64> {
    match c.len() {
        0 => Vec::new(),
        1 => {
            let h = if c[0] == 0.0 { 0.5 } else { 0.5 * c[0].abs() };
            vec![c[0] - h, c[0] + h]
        }
        n => {
            let mut e = Vec::with_capacity(n + 1);
            e.push(c[0] - 0.5 * (c[1] - c[0]));
            for i in 1..n {
                e.push(0.5 * (c[i - 1] + c[i]));
            }
            e.push(c[n - 1] + 0.5 * (c[n - 1] - c[n - 2]));
            e
        }
    }
}

impl HeatMap {
    /// The figure as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        let np = self.panels.len().max(1) as f64;
        let (panel_w, panel_h) = (360.0, 300.0);
        let (left, right, gap) = (70.0, 150.0, 40.0);
        let top = if self.subtitle.is_some() { 70.0 } else { 54.0 };
        let bottom = 50.0;
        let w = left + np * panel_w + (np - 1.0) * gap + right;
        let h = top + panel_h + bottom;
        let mut s = String::new();
        open_svg(&mut s, w, h, &self.title, self.subtitle.as_deref());
        let (ex, ey) = (edges(&self.xs), edges(&self.ys));
        let (x0, x1) = (
            ex.first().copied().unwrap_or(0.0),
            ex.last().copied().unwrap_or(1.0),
        );
        let (y0, y1) = (
            ey.first().copied().unwrap_or(0.0),
            ey.last().copied().unwrap_or(1.0),
        );
        let nx = self.xs.len();
        for (pi, p) in self.panels.iter().enumerate() {
            let px = left + pi as f64 * (panel_w + gap);
            let mx = |v: f64| px + (v - x0) / (x1 - x0) * panel_w;
            let my = |v: f64| top + panel_h - (v - y0) / (y1 - y0) * panel_h;
            let _ = writeln!(
                s,
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-weight=\"bold\">{}</text>",
                px + panel_w / 2.0,
                top - 8.0,
                escape(&p.label)
            );
            for (i, &c) in p.cells.iter().enumerate() {
                let (xi, yi) = (i % nx.max(1), i / nx.max(1));
                if yi + 1 >= ey.len() || xi + 1 >= ex.len() {
                    continue;
                }
                let color = self
                    .categories
                    .get(c)
                    .map(|c| c.1.as_str())
                    .unwrap_or("#bbbbbb");
                let (ax, bx) = (mx(ex[xi]), mx(ex[xi + 1]));
                let (ay, by) = (my(ey[yi + 1]), my(ey[yi]));
                // Slight overlap hides hairline seams between cells in renderers.
                let _ = writeln!(
                    s,
                    "<rect x=\"{ax:.2}\" y=\"{ay:.2}\" width=\"{:.2}\" height=\"{:.2}\" fill=\"{color}\"/>",
                    bx - ax + 0.3,
                    by - ay + 0.3
                );
            }
            let _ = writeln!(
                s,
                "<rect x=\"{px:.1}\" y=\"{top:.1}\" width=\"{panel_w}\" height=\"{panel_h}\" fill=\"none\" stroke=\"black\"/>"
            );
            for t in linear_ticks(x0, x1, 6) {
                let x = mx(t);
                let _ = writeln!(
                    s,
                    "<line x1=\"{x:.1}\" y1=\"{:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"black\"/>\
                     <text x=\"{x:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
                    top + panel_h,
                    top + panel_h + 5.0,
                    top + panel_h + 18.0,
                    fmt_num(t)
                );
            }
            let _ = writeln!(
                s,
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
                px + panel_w / 2.0,
                top + panel_h + 38.0,
                escape(&self.x_label)
            );
            for t in linear_ticks(y0, y1, 6) {
                let y = my(t);
                let _ = writeln!(
                    s,
                    "<line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{px:.1}\" y2=\"{y:.1}\" stroke=\"black\"/>\
                     <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
                    px - 5.0,
                    px - 7.0,
                    y + 4.0,
                    fmt_num(t)
                );
            }
            for (mxv, label) in &self.markers {
                if *mxv < x0 || *mxv > x1 {
                    continue;
                }
                let x = mx(*mxv);
                let _ = writeln!(
                    s,
                    "<line x1=\"{x:.1}\" y1=\"{top:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"black\" \
                     stroke-width=\"1.5\" stroke-dasharray=\"5,3\"/>\
                     <text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\">{}</text>",
                    top + panel_h,
                    x + 3.0,
                    top + 12.0,
                    escape(label)
                );
            }
        }
        let _ = writeln!(
            s,
            "<text transform=\"translate(18,{:.1}) rotate(-90)\" text-anchor=\"middle\">{}</text>",
            top + panel_h / 2.0,
            escape(&self.y_label)
        );
        let lx = w - right + 15.0;
        for (i, (name, color)) in self.categories.iter().enumerate() {
            let y = top + 10.0 + 20.0 * i as f64;
            let _ = writeln!(
                s,
                "<rect x=\"{lx:.1}\" y=\"{y:.1}\" width=\"14\" height=\"14\" fill=\"{color}\" stroke=\"black\" stroke-width=\"0.5\"/>\
                 <text x=\"{:.1}\" y=\"{:.1}\">{}</text>",
                lx + 20.0,
                y + 11.0,
                escape(name)
            );
        }
        s.push_str("</svg>\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_rect_per_cell_and_the_legend() {
        let m = HeatMap {
            title: "t".into(),
            subtitle: Some("s <&>".into()),
            x_label: "K_f".into(),
            y_label: "f_d (N)".into(),
            xs: vec![0.0, 0.1, 0.2],
            ys: vec![1.0, 2.0],
            categories: vec![
                ("a".into(), "#00ff00".into()),
                ("b".into(), "#ff0000".into()),
            ],
            panels: vec![
                RasterPanel {
                    label: "p".into(),
                    cells: vec![0, 0, 1, 0, 1, 1],
                },
                RasterPanel {
                    label: "q".into(),
                    cells: vec![1; 6],
                },
            ],
            markers: vec![(0.15, "crit".into())],
        };
        let svg = m.to_svg();
        // 12 cells + 2 legend swatches filled with a category colour.
        assert_eq!(svg.matches("fill=\"#ff0000\"").count(), 3 + 6 + 1);
        assert_eq!(svg.matches("fill=\"#00ff00\"").count(), 3 + 1);
        assert!(svg.contains("s &lt;&amp;&gt;"));
        assert_eq!(svg.matches("crit").count(), 2);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
    }
}
