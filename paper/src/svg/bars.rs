//! Grouped bar charts (Table 1's max HPE, the heading-initialisation errors).

use super::{
    MARGIN_B, MARGIN_L, MARGIN_R, PALETTE, PANEL_H, PANEL_W, TITLE_H, escape, tick_label,
    tick_step, ticks,
};
use std::fmt::Write;

/// Grouped bars: one group per category, one bar per series in it.
pub fn bars(
    title: &str,
    y_label: &str,
    categories: &[String],
    series: &[(String, Vec<f64>)],
) -> String {
    let width = (MARGIN_L + MARGIN_R + 110.0 * categories.len().max(1) as f64).max(PANEL_W);
    let height = TITLE_H + PANEL_H;
    let (x0, y0) = (MARGIN_L, TITLE_H + 10.0);
    let (w, h) = (width - MARGIN_L - MARGIN_R, PANEL_H - 10.0 - MARGIN_B);
    let top = series
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max)
        .max(1e-9)
        * 1.08;
    let sy = |y: f64| y0 + h - y / top * h;
    let mut svg = super::document(width, height, title);
    let _ = writeln!(
        svg,
        r##"<rect x="{x0:.1}" y="{y0:.1}" width="{w:.1}" height="{h:.1}" fill="#ffffff" stroke="#888888"/>"##
    );
    let step = tick_step(top, 5.0);
    for y in ticks(0.0, top, 5.0) {
        let py = sy(y);
        let _ = writeln!(
            svg,
            r##"<line x1="{x0:.1}" y1="{py:.1}" x2="{:.1}" y2="{py:.1}" stroke="#dddddd"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{}</text>"##,
            x0 + w,
            x0 - 5.0,
            py + 4.0,
            tick_label(y, step)
        );
    }
    let (lx, ly) = (16.0, y0 + 0.5 * h);
    let _ = writeln!(
        svg,
        r#"<text x="{lx:.1}" y="{ly:.1}" font-size="12" text-anchor="middle" transform="rotate(-90 {lx:.1} {ly:.1})">{}</text>"#,
        escape(y_label)
    );
    let group_w = w / categories.len().max(1) as f64;
    let bar_w = 0.8 * group_w / series.len().max(1) as f64;
    for (ci, cat) in categories.iter().enumerate() {
        let gx = x0 + group_w * ci as f64 + 0.1 * group_w;
        for (si, (label, values)) in series.iter().enumerate() {
            let v = values.get(ci).copied().unwrap_or(f64::NAN);
            if !v.is_finite() {
                continue;
            }
            let color = PALETTE[si % PALETTE.len()];
            let _ = writeln!(
                svg,
                r#"<rect x="{:.1}" y="{:.1}" width="{bar_w:.1}" height="{:.1}" fill="{color}"><title>{}: {v:.3}</title></rect>"#,
                gx + bar_w * si as f64,
                sy(v),
                sy(0.0) - sy(v),
                escape(&format!("{cat}, {label}"))
            );
        }
        let _ = writeln!(
            svg,
            r#"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text>"#,
            gx + 0.4 * group_w,
            y0 + h + 15.0,
            escape(cat)
        );
    }
    let mut x = x0;
    let ly = y0 + h + 36.0;
    for (si, (label, _)) in series.iter().enumerate() {
        let color = PALETTE[si % PALETTE.len()];
        let _ = writeln!(
            svg,
            r#"<rect x="{x:.1}" y="{:.1}" width="12" height="10" fill="{color}"/><text x="{:.1}" y="{ly:.1}" font-size="11">{}</text>"#,
            ly - 9.0,
            x + 16.0,
            escape(label)
        );
        x += 30.0 + 6.5 * label.chars().count() as f64;
    }
    svg.push_str("</svg>\n");
    svg
}
