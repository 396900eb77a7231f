//! `openapi.yaml` describes exactly the routes the router serves: a route in one and not the
//! other fails here, as does a walk setting the upload accepts and the file does not list.
//!
//! The check reads only the `paths` block, which the file writes in block style: a path at
//! two spaces, its methods at four. A line reader does that exactly and keeps a YAML crate
//! out of the build (`serde_yaml` is unmaintained; the full document is validated by
//! schemathesis once CI runs it). The test refuses flow style at those two levels, so a
//! rewrite that the reader could not follow fails loudly rather than passing.

use pednav::server::route_table;
use pednav::settings::Settings;
use std::collections::BTreeSet;

const SPEC: &str = include_str!("../../openapi.yaml");
const METHODS: [&str; 8] = [
    "get", "put", "post", "delete", "options", "head", "patch", "trace",
];

/// (METHOD, path) for every operation under `paths`.
fn spec_operations() -> BTreeSet<(String, String)> {
    let mut ops = BTreeSet::new();
    let mut in_paths = false;
    let mut path: Option<String> = None;
    for line in SPEC.lines() {
        if line.trim().is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        let indent = line.len() - line.trim_start().len();
        if indent == 0 {
            in_paths = line.trim_end() == "paths:";
            continue;
        }
        if !in_paths {
            continue;
        }
        let text = line.trim();
        if indent == 2 {
            let p = text.strip_suffix(':').unwrap_or_else(|| {
                panic!("paths: expected `  /path:` in block style, got {line:?}")
            });
            assert!(p.starts_with('/'), "paths: {line:?} is not a path");
            path = Some(p.trim_matches('"').to_string());
        } else if indent == 4 {
            let key = text.split(':').next().unwrap_or_default();
            assert!(
                text == format!("{key}:") || !METHODS.contains(&key),
                "paths: write each operation in block style, got {line:?}"
            );
            if METHODS.contains(&key) {
                let p = path.clone().expect("a method under a path");
                ops.insert((key.to_ascii_uppercase(), p));
            }
        }
    }
    ops
}

#[test]
fn the_spec_describes_exactly_the_routes_served() {
    assert!(SPEC.starts_with("openapi: 3.1."), "OpenAPI 3.1");
    let served: BTreeSet<(String, String)> = route_table()
        .into_iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    let described = spec_operations();
    let undocumented: Vec<_> = served.difference(&described).collect();
    let phantom: Vec<_> = described.difference(&served).collect();
    assert!(
        undocumented.is_empty() && phantom.is_empty(),
        "served but not in openapi.yaml: {undocumented:?}; in openapi.yaml but not served: \
         {phantom:?}"
    );
    assert!(served.len() >= 6, "the reader found the routes: {served:?}");
}

#[test]
fn the_spec_lists_every_walk_setting_the_upload_takes() {
    for name in Settings::names() {
        // `fit_heading` needs the reference part, so a raw upload's query refuses it.
        let declared = name == "fit_heading"
            || SPEC.contains(&format!("name: {name},"))
            || SPEC.contains(&format!("name: {name}\n"))
            || SPEC.contains(&format!("parameters/{name}\""));
        assert!(
            declared,
            "openapi.yaml does not declare query parameter {name}"
        );
        // And the `Settings` schema (the metadata part, a reprocess, a live start), whose
        // properties are written at eight spaces.
        assert!(
            SPEC.contains(&format!("\n        {name}:")),
            "openapi.yaml's Settings schema does not list {name}"
        );
    }
}
