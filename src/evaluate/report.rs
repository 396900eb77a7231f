//! The evaluation's summary per data source, in the terms of issue 12's targets, and its
//! table and JSON.

use super::discover::Skipped;
use super::{Truth, WalkResult};
use serde::Serialize;
use std::io::{self, Write};

/// A walk "ends far" when its end error is more than this fraction of its true length
/// (issue 12's SensorConnect target: no walk ending farther than 10 % of its length).
pub const FAR_END_FRACTION: f64 = 0.10;
/// A step count is "right" within this many strides of the truth (issue 12: within one).
pub const STRIDE_SLACK: u64 = 1;

/// The figures of one source, by its kind of truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "truth", rename_all = "kebab-case")]
pub enum Figures {
    Loop {
        mean_return_percent: Option<f64>,
        max_return_percent: Option<f64>,
        /// Each scored walk's return error [%], in the table's order.
        return_percent: Vec<f64>,
    },
    Track {
        mean_armse_m: Option<f64>,
        max_armse_m: Option<f64>,
    },
    ControlPoints {
        /// Walks whose strides are within [`STRIDE_SLACK`] of the truth.
        strides_within_one: usize,
        /// Walks scored by matched footfalls (the rest by nearest track point).
        matched: usize,
        mean_footfall_error_m: Option<f64>,
        median_end_error_m: Option<f64>,
        /// Walks ending farther than [`FAR_END_FRACTION`] of their true length from the end.
        ending_beyond_10_percent: usize,
    },
}

/// One source's summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SourceSummary {
    pub source: String,
    pub walks: usize,
    pub refused: usize,
    #[serde(flatten)]
    pub figures: Figures,
}

/// What `pednav evaluate --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    pub walks: Vec<WalkResult>,
    pub sources: Vec<SourceSummary>,
    pub skipped: Vec<Skipped>,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn max(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::max)
}

/// The middle value (the mean of the two middle ones for an even count).
pub fn median(v: &[f64]) -> Option<f64> {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(s[n / 2]),
        _ => Some(0.5 * (s[n / 2 - 1] + s[n / 2])),
    }
}

/// Summaries per (source, kind of truth), in the order the sources first appear.
pub fn summarise(results: &[WalkResult]) -> Vec<SourceSummary> {
    let mut keys: Vec<(&str, &'static str)> = Vec::new();
    for r in results {
        let k = (r.walk.source.as_str(), r.walk.truth.name());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|(source, kind)| {
            let rows: Vec<&WalkResult> = results
                .iter()
                .filter(|r| r.walk.source == source && r.walk.truth.name() == kind)
                .collect();
            let scored: Vec<_> = rows.iter().filter_map(|r| r.scores.as_ref()).collect();
            let figures = match rows[0].walk.truth {
                Truth::Loop => {
                    let p: Vec<f64> = scored
                        .iter()
                        .filter_map(|s| s.return_error_percent)
                        .collect();
                    Figures::Loop {
                        mean_return_percent: mean(&p),
                        max_return_percent: max(&p),
                        return_percent: p,
                    }
                }
                Truth::Track(_) => {
                    let a: Vec<f64> = scored.iter().filter_map(|s| s.armse_m).collect();
                    Figures::Track {
                        mean_armse_m: mean(&a),
                        max_armse_m: max(&a),
                    }
                }
                Truth::ControlPoints(_) => {
                    let cp: Vec<_> = scored
                        .iter()
                        .filter_map(|s| s.control_points.as_ref())
                        .collect();
                    let foot: Vec<f64> = cp.iter().map(|c| c.footfall_error_m).collect();
                    let end: Vec<f64> = cp.iter().map(|c| c.end_error_m).collect();
                    Figures::ControlPoints {
                        strides_within_one: scored
                            .iter()
                            .filter(|s| {
                                s.true_strides
                                    .is_some_and(|t| s.strides.abs_diff(t) <= STRIDE_SLACK)
                            })
                            .count(),
                        matched: cp
                            .iter()
                            .filter(|c| c.pairing == super::gcp::Pairing::Matched)
                            .count(),
                        mean_footfall_error_m: mean(&foot),
                        median_end_error_m: median(&end),
                        ending_beyond_10_percent: cp
                            .iter()
                            .filter(|c| c.end_error_percent > 100.0 * FAR_END_FRACTION)
                            .count(),
                    }
                }
            };
            SourceSummary {
                source: source.to_string(),
                walks: rows.len(),
                refused: rows.len() - scored.len(),
                figures,
            }
        })
        .collect()
}

/// A refused row's error is cut to this many characters in the table (`--json` has it whole).
const ERROR_CHARS: usize = 200;

fn opt(v: Option<f64>, unit: &str, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}{unit}"))
}

/// The table: one row per walk, then one line per source.
pub fn print_table(out: &mut impl Write, e: &Evaluation) -> io::Result<()> {
    writeln!(
        out,
        "{:<14} {:<38} {:<6} {:>8} {:>9} {:>8} {:>8} {:>10} {:>8}",
        "source", "walk", "truth", "dist m", "strides", "return", "ARMSE", "footfall", "end"
    )?;
    for r in &e.walks {
        let name = r
            .walk
            .file
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let truth = match r.walk.truth {
            Truth::Loop => "loop",
            Truth::Track(_) => "track",
            Truth::ControlPoints(_) => "gcp",
        };
        write!(out, "{:<14} {:<38} {:<6} ", r.walk.source, name, truth)?;
        let Some(s) = &r.scores else {
            let error = r.error.as_deref().unwrap_or("no result");
            let short: String = error.chars().take(ERROR_CHARS).collect();
            let more = if short.len() < error.len() { "…" } else { "" };
            writeln!(out, "refused: {short}{more}")?;
            continue;
        };
        let strides = match s.true_strides {
            Some(t) => format!("{}/{t}", s.strides),
            None => format!("{}/-", s.strides),
        };
        let foot = s.control_points.map_or("-".into(), |c| {
            let tag = match c.pairing {
                super::gcp::Pairing::Matched => "m",
                super::gcp::Pairing::Nearest => "n",
            };
            format!("{:.3} m {tag}", c.footfall_error_m)
        });
        writeln!(
            out,
            "{:>8.2} {:>9} {:>8} {:>8} {:>10} {:>8}",
            s.distance_m,
            strides,
            opt(s.return_error_percent, " %", 2),
            opt(s.armse_m, " m", 3),
            foot,
            opt(s.end_error_m, " m", 3),
        )?;
    }
    writeln!(out)?;
    for s in &e.sources {
        let plural = if s.walks == 1 { "" } else { "s" };
        let refused = format!("{} walk{plural}, {} refused", s.walks, s.refused);
        match &s.figures {
            Figures::Loop {
                mean_return_percent,
                max_return_percent,
                return_percent,
            } => {
                let each: Vec<String> = return_percent.iter().map(|p| format!("{p:.2}")).collect();
                writeln!(
                    out,
                    "{} (loops, {refused}): return error mean {}, max {}; each [%] {}",
                    s.source,
                    opt(*mean_return_percent, " %", 2),
                    opt(*max_return_percent, " %", 2),
                    each.join(", ")
                )?;
            }
            Figures::Track {
                mean_armse_m,
                max_armse_m,
            } => writeln!(
                out,
                "{} (reference tracks, {refused}): ARMSE mean {}, max {}",
                s.source,
                opt(*mean_armse_m, " m", 3),
                opt(*max_armse_m, " m", 3),
            )?,
            Figures::ControlPoints {
                strides_within_one,
                matched,
                mean_footfall_error_m,
                median_end_error_m,
                ending_beyond_10_percent,
            } => writeln!(
                out,
                "{} (control points, {refused}): strides within one of the truth in {} of {}; \
                 footfall error mean {} ({matched} matched); end error median {}; {} ending \
                 farther than 10 % of the length",
                s.source,
                strides_within_one,
                s.walks,
                opt(*mean_footfall_error_m, " m", 3),
                opt(*median_end_error_m, " m", 3),
                ending_beyond_10_percent,
            )?,
        }
    }
    for k in &e.skipped {
        writeln!(out, "skipped {}: {}", k.file.display(), k.reason)?;
    }
    Ok(())
}
