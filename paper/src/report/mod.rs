//! The Markdown reports and SVG figures of `pednav experiment … --out DIR`, with the paper's
//! published figures beside ours, one file per experiment. What is compared is computed from
//! the results (an ordering "holds" only if the numbers say so); nothing in a report is typed
//! in by hand but the paper's own numbers.

mod convergence;
mod heading;
mod walks;

pub use convergence::{rates_figure, rates_markdown, schemes_figure, schemes_markdown};
pub use heading::{heading_figure, heading_markdown};
pub use walks::{tracks_figure_name, walks_figures, walks_markdown};

pub const RATES_FIGURE: &str = "fig4-rates.svg";
pub const SCHEMES_FIGURE: &str = "fig5-schemes.svg";
pub const BIAS_FIGURE: &str = "fig6-z-bias.svg";
pub const TABLE_FIGURE: &str = "table1-max-hpe.svg";
pub const HEADING_FIGURE: &str = "heading-init.svg";

pub(super) fn secs(t: Option<f64>) -> String {
    t.map_or("never".into(), |t| format!("{t:.0}"))
}

pub(super) fn list(v: &[Option<f64>]) -> String {
    v.iter().map(|t| secs(*t)).collect::<Vec<_>>().join(", ")
}

pub(super) fn max_f(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NAN, f64::max)
}

/// `a < b` with "never" as the longest time.
pub(super) fn faster(a: Option<f64>, b: Option<f64>) -> bool {
    a.unwrap_or(f64::INFINITY) < b.unwrap_or(f64::INFINITY)
}

pub(super) fn verdict(ok: bool) -> &'static str {
    if ok { "**holds**" } else { "**does not hold**" }
}
