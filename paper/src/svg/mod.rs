//! Hand-written SVG line and bar charts for the experiment reports: a few hundred lines
//! instead of a plotting crate and its dependencies. Output is plain SVG 1.1, one `<svg>`
//! element, every text escaped, so any browser or XML parser reads it.

use std::fmt::Write;

/// Colours that stay apart for the colour-blind (Okabe and Ito's palette).
pub const PALETTE: [&str; 7] = [
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
];

/// Most points drawn per line: more than the pixels across a panel gains nothing.
const MAX_POINTS: usize = 1000;

const PANEL_W: f64 = 560.0;
const PANEL_H: f64 = 300.0;
const MARGIN_L: f64 = 70.0;
const MARGIN_R: f64 = 20.0;
const MARGIN_T: f64 = 34.0;
const MARGIN_B: f64 = 50.0;
const LEGEND_H: f64 = 32.0;
const TITLE_H: f64 = 30.0;

mod bars;
pub use bars::bars;

/// One line of a panel.
#[derive(Debug, Clone)]
pub struct Line {
    pub label: String,
    pub color: &'static str,
    pub points: Vec<(f64, f64)>,
    pub dashed: bool,
    pub width: f64,
}

impl Line {
    pub fn new(label: impl Into<String>, color: &'static str, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            color,
            points,
            dashed: false,
            width: 1.5,
        }
    }

    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }

    pub fn width(mut self, w: f64) -> Self {
        self.width = w;
        self
    }
}

/// One chart: lines over axes, optional shaded horizontal bands (a tolerance).
#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    pub lines: Vec<Line>,
    /// `(y0, y1, label)`: shaded from y0 to y1.
    pub bands: Vec<(f64, f64, String)>,
    /// The same metres per pixel on both axes (tracks on a map).
    pub equal_aspect: bool,
}

/// Escapes text for SVG (XML) content and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

/// A round tick step giving about `n` intervals over `span`: 1, 2 or 5 times a power of ten.
fn tick_step(span: f64, n: f64) -> f64 {
    if !(span.is_finite() && span > 0.0) {
        return 1.0;
    }
    let raw = span / n;
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let k = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    k * p
}

fn ticks(lo: f64, hi: f64, n: f64) -> Vec<f64> {
    let step = tick_step(hi - lo, n);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A tick label without float noise: as many decimals as the step needs.
fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

fn data_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.04 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Every `k`-th point, and the last, so a line keeps its end.
fn decimate(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    if points.len() <= MAX_POINTS {
        return points.to_vec();
    }
    let k = points.len().div_ceil(MAX_POINTS);
    let mut out: Vec<_> = points.iter().step_by(k).copied().collect();
    if let Some(&last) = points.last()
        && out.last() != Some(&last)
    {
        out.push(last);
    }
    out
}

fn draw_panel(svg: &mut String, p: &Panel, ox: f64, oy: f64) {
    let (w, h) = (PANEL_W - MARGIN_L - MARGIN_R, PANEL_H - MARGIN_T - MARGIN_B);
    let all = || p.lines.iter().flat_map(|l| l.points.iter());
    let mut xr = p.x_range.unwrap_or_else(|| data_range(all().map(|q| q.0)));
    let mut yr = p.y_range.unwrap_or_else(|| data_range(all().map(|q| q.1)));
    if p.equal_aspect {
        // Widen the narrower range so one unit is as many pixels across as up.
        let scale = ((xr.1 - xr.0) / w).max((yr.1 - yr.0) / h);
        let (cx, cy) = (0.5 * (xr.0 + xr.1), 0.5 * (yr.0 + yr.1));
        xr = (cx - 0.5 * scale * w, cx + 0.5 * scale * w);
        yr = (cy - 0.5 * scale * h, cy + 0.5 * scale * h);
    }
    let (x0, y0) = (ox + MARGIN_L, oy + MARGIN_T);
    let sx = |x: f64| x0 + (x - xr.0) / (xr.1 - xr.0) * w;
    let sy = |y: f64| y0 + h - (y - yr.0) / (yr.1 - yr.0) * h;
    let clip = format!("clip{}_{}", ox as i64, oy as i64);
    let _ = writeln!(
        svg,
        r#"<clipPath id="{clip}"><rect x="{x0:.1}" y="{y0:.1}" width="{w:.1}" height="{h:.1}"/></clipPath>"#
    );
    let _ = writeln!(
        svg,
        r##"<text x="{:.1}" y="{:.1}" font-size="14" font-weight="bold">{}</text>"##,
        x0,
        oy + 20.0,
        escape(&p.title)
    );
    let _ = writeln!(
        svg,
        r##"<rect x="{x0:.1}" y="{y0:.1}" width="{w:.1}" height="{h:.1}" fill="#ffffff" stroke="#888888"/>"##
    );
    for (b0, b1, label) in &p.bands {
        let (top, bottom) = (sy(b0.max(*b1).min(yr.1)), sy(b0.min(*b1).max(yr.0)));
        if bottom > top {
            let _ = writeln!(
                svg,
                r##"<rect x="{x0:.1}" y="{top:.1}" width="{w:.1}" height="{:.1}" fill="#999999" fill-opacity="0.18"><title>{}</title></rect>"##,
                bottom - top,
                escape(label)
            );
        }
    }
    let xstep = tick_step(xr.1 - xr.0, 6.0);
    for x in ticks(xr.0, xr.1, 6.0) {
        let px = sx(x);
        let _ = writeln!(
            svg,
            r##"<line x1="{px:.1}" y1="{y0:.1}" x2="{px:.1}" y2="{:.1}" stroke="#dddddd"/><text x="{px:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text>"##,
            y0 + h,
            y0 + h + 15.0,
            tick_label(x, xstep)
        );
    }
    let ystep = tick_step(yr.1 - yr.0, 5.0);
    for y in ticks(yr.0, yr.1, 5.0) {
        let py = sy(y);
        let _ = writeln!(
            svg,
            r##"<line x1="{x0:.1}" y1="{py:.1}" x2="{:.1}" y2="{py:.1}" stroke="#dddddd"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{}</text>"##,
            x0 + w,
            x0 - 5.0,
            py + 4.0,
            tick_label(y, ystep)
        );
    }
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">{}</text>"#,
        x0 + 0.5 * w,
        y0 + h + 34.0,
        escape(&p.x_label)
    );
    let (lx, ly) = (ox + 16.0, y0 + 0.5 * h);
    let _ = writeln!(
        svg,
        r#"<text x="{lx:.1}" y="{ly:.1}" font-size="12" text-anchor="middle" transform="rotate(-90 {lx:.1} {ly:.1})">{}</text>"#,
        escape(&p.y_label)
    );
    for line in &p.lines {
        let pts: Vec<String> = decimate(&line.points)
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| format!("{:.1},{:.1}", sx(x), sy(y)))
            .collect();
        if pts.is_empty() {
            continue;
        }
        let dash = if line.dashed {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        };
        let _ = writeln!(
            svg,
            r#"<polyline clip-path="url(#{clip})" fill="none" stroke="{}" stroke-width="{:.1}"{dash} points="{}"/>"#,
            line.color,
            line.width,
            pts.join(" ")
        );
    }
    // Legend under the axis label, wrapping to a second row.
    let mut x = x0;
    let mut ly = oy + PANEL_H - 2.0;
    for line in &p.lines {
        let item_w = 30.0 + 6.5 * line.label.chars().count() as f64;
        if x > x0 && x + item_w > ox + PANEL_W - MARGIN_R {
            x = x0;
            ly += 15.0;
        }
        let dash = if line.dashed {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        };
        let _ = writeln!(
            svg,
            r#"<line x1="{x:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="2"{dash}/><text x="{:.1}" y="{ly:.1}" font-size="11">{}</text>"#,
            ly - 4.0,
            x + 18.0,
            ly - 4.0,
            line.color,
            x + 22.0,
            escape(&line.label)
        );
        x += item_w;
    }
}

/// The start of an SVG document of `width` × `height`: its background and its title.
pub(super) fn document(width: f64, height: f64, title: &str) -> String {
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r##"<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif">"##
    );
    let _ = writeln!(
        svg,
        r##"<rect width="{width:.0}" height="{height:.0}" fill="#fafafa"/><text x="12" y="21" font-size="16" font-weight="bold">{}</text>"##,
        escape(title)
    );
    svg
}

/// A figure of panels in a grid of `columns`, under a title.
pub fn figure(title: &str, panels: &[Panel], columns: usize) -> String {
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1);
    let width = PANEL_W * columns as f64;
    let height = TITLE_H + (PANEL_H + LEGEND_H) * rows as f64;
    let mut svg = document(width, height, title);
    for (i, p) in panels.iter().enumerate() {
        let (c, r) = (i % columns, i / columns);
        draw_panel(
            &mut svg,
            p,
            PANEL_W * c as f64,
            TITLE_H + (PANEL_H + LEGEND_H) * r as f64,
        );
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round() {
        assert_eq!(tick_step(1800.0, 6.0), 200.0);
        assert_eq!(tick_step(0.3, 5.0), 0.05);
        assert_eq!(
            ticks(0.0, 1.0, 5.0),
            vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
        );
        assert_eq!(tick_label(0.6000000000000001, 0.2), "0.6");
        assert_eq!(tick_label(-0.0001, 0.05), "0.00");
    }

    #[test]
    fn text_is_escaped_and_the_document_is_one_element() {
        let p = Panel {
            title: "a < b & c".into(),
            lines: vec![Line::new(
                "x \"y\"",
                PALETTE[0],
                vec![(0.0, 1.0), (1.0, 2.0)],
            )],
            ..Panel::default()
        };
        let svg = figure("t", &[p], 1);
        assert!(svg.starts_with("<svg ") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("a &lt; b &amp; c") && svg.contains("x &quot;y&quot;"));
        assert_eq!(svg.matches("<svg").count(), 1);
    }

    #[test]
    fn long_lines_are_thinned_but_keep_their_end() {
        let pts: Vec<_> = (0..10_001).map(|i| (i as f64, 0.0)).collect();
        let d = decimate(&pts);
        assert!(d.len() <= MAX_POINTS + 1);
        assert_eq!(d.last(), Some(&(10_000.0, 0.0)));
    }
}
