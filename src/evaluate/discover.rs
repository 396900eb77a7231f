//! Finding walks and their truth by the development set's layout (`../shared/data/README.md`):
//! a directory is a data source, or holds sources one level down; in a source,
//!
//! - `NAME.gcp.csv` beside `NAME.csv` gives the walk ground control points;
//! - `NAME_vicon.csv` beside it (a `t,north,east` track), or `t_s, gt_x_m, gt_y_m` columns in
//!   the walk's own file, give it a reference track;
//! - a walk in a directory named as one of [`LOOP_SOURCES`] is a closed loop (their READMEs say
//!   the walker returned to the start).
//!
//! What is left (a file with no truth) is skipped with a reason, never guessed.

use super::{Truth, Walk, truth};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Sources whose every walk is a closed loop: OpenShoe's loops ("returned to his starting
/// position within ±1 cm") and x-io's Gait-Tracking walk.
pub const LOOP_SOURCES: [&str; 2] = ["openshoe", "xio"];

/// A file found but not evaluated, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Skipped {
    pub file: PathBuf,
    pub reason: String,
}

/// Walks and skipped files under the paths given.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Found {
    pub walks: Vec<Walk>,
    pub skipped: Vec<Skipped>,
}

/// Files that are truth or notes, never walks.
fn is_companion(name: &str) -> bool {
    let lower = name.to_ascii_lowercase();
    lower.ends_with(".gcp.csv")
        || lower.ends_with("_vicon.csv")
        || lower.ends_with(".md")
        || lower.starts_with("readme")
        || lower.starts_with('.')
}

/// The source a walk belongs to: its directory's name.
pub fn source_of(file: &Path) -> String {
    file.parent()
        .and_then(|d| d.file_name())
        .map_or_else(|| ".".to_string(), |n| n.to_string_lossy().into_owned())
}

/// The truth of one walk file by what lies beside it, or why there is none.
pub fn truth_for(file: &Path) -> Result<Truth, String> {
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem = name.rsplit_once('.').map_or(name.as_str(), |(s, _)| s);
    let beside = |suffix: &str| file.with_file_name(format!("{stem}{suffix}"));
    let gcp = beside(".gcp.csv");
    if gcp.is_file() {
        return Ok(Truth::ControlPoints(gcp));
    }
    let vicon = beside("_vicon.csv");
    if vicon.is_file() {
        return Ok(Truth::Track(vicon));
    }
    if truth::header(file).is_some_and(|h| truth::has_in_file_truth(&h)) {
        return Ok(Truth::Track(file.to_path_buf()));
    }
    if LOOP_SOURCES.contains(&source_of(file).as_str()) {
        return Ok(Truth::Loop);
    }
    Err(format!(
        "no truth found (no {stem}.gcp.csv or {stem}_vicon.csv beside it, no gt_x_m/gt_y_m \
         columns, not in a loop source: {}); name it with --loop, --reference or --gcp",
        LOOP_SOURCES.join(", ")
    ))
}

/// The entries of a directory, sorted by name, as (path, is a directory).
fn entries(dir: &Path) -> Result<Vec<(PathBuf, bool)>, String> {
    let rd = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut out = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| format!("{}: {e}", dir.display()))?;
        let path = entry.path();
        out.push((path.clone(), path.is_dir()));
    }
    out.sort();
    Ok(out)
}

fn add_file(found: &mut Found, file: &Path) {
    match truth_for(file) {
        Ok(truth) => found.walks.push(Walk {
            file: file.to_path_buf(),
            source: source_of(file),
            truth,
        }),
        Err(reason) => found.skipped.push(Skipped {
            file: file.to_path_buf(),
            reason,
        }),
    }
}

/// The walks in a source directory (its files); with `nested`, also those of its
/// subdirectories (each a source).
fn add_dir(found: &mut Found, dir: &Path, nested: bool) -> Result<(), String> {
    for (path, is_dir) in entries(dir)? {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        if name.as_deref().is_none_or(is_companion) {
            continue;
        }
        if is_dir {
            if nested {
                add_dir(found, &path, false)?;
            }
        } else {
            add_file(found, &path);
        }
    }
    Ok(())
}

/// The walks under `path`: a walk file (its truth found beside it), a source directory, or a
/// directory of sources such as `../shared/data`. A path that does not exist is an error.
pub fn discover(path: &Path, found: &mut Found) -> Result<(), String> {
    if path.is_dir() {
        add_dir(found, path, true)
    } else if path.is_file() {
        add_file(found, path);
        Ok(())
    } else {
        Err(format!("{}: no such file or directory", path.display()))
    }
}

/// The walks the command line names: `paths` discovered, and the explicit `--loop FILE`,
/// `--reference FILE=REF` and `--gcp FILE=GCP` (each file must exist; the flag is named).
pub fn from_args(
    paths: &[PathBuf],
    loops: &[PathBuf],
    references: &[(PathBuf, PathBuf)],
    gcps: &[(PathBuf, PathBuf)],
) -> Result<Found, String> {
    let mut found = Found::default();
    for p in paths {
        discover(p, &mut found)?;
    }
    let exists = |flag: &str, p: &Path| {
        if p.is_file() {
            Ok(())
        } else {
            Err(format!("--{flag}: {}: no such file", p.display()))
        }
    };
    let mut add = |file: &Path, truth: Truth| {
        found.walks.push(Walk {
            file: file.to_path_buf(),
            source: source_of(file),
            truth,
        })
    };
    for f in loops {
        exists("loop", f)?;
        add(f, Truth::Loop);
    }
    for (f, r) in references {
        exists("reference", f)?;
        exists("reference", r)?;
        add(f, Truth::Track(r.clone()));
    }
    for (f, g) in gcps {
        exists("gcp", f)?;
        exists("gcp", g)?;
        add(f, Truth::ControlPoints(g.clone()));
    }
    if found.walks.is_empty() && found.skipped.is_empty() {
        return Err(
            "no walks: give files or directories (such as ../shared/data), or --loop, \
             --reference, --gcp"
                .into(),
        );
    }
    Ok(found)
}
