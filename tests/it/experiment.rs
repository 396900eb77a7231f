//! Black-box tests of `pednav experiment`: the JSON shapes the issue gives, the report and
//! figures `--out` writes, and that an experiment's walk is exactly what `pednav process`
//! gives on the same walk simulated to a file.

use crate::common::{json, pednav};
use std::path::Path;

fn num(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is a number: {v}"))
}

/// No XML parser is among the dependencies, so this checks what one would: one root `<svg>`
/// element, every tag closed in order, quoted attributes, and `&` only in entities.
fn assert_well_formed_svg(path: &Path) {
    let text = std::fs::read_to_string(path).expect("svg readable");
    assert!(
        text.starts_with("<svg "),
        "{}: starts with <svg",
        path.display()
    );
    assert!(text.contains(r#"xmlns="http://www.w3.org/2000/svg""#));
    let mut stack: Vec<String> = Vec::new();
    let mut rest = text.as_str();
    let mut roots = 0;
    while let Some(open) = rest.find('<') {
        let between = &rest[..open];
        check_entities(between, path);
        let close = rest[open..].find('>').expect("tag closed") + open;
        let tag = &rest[open + 1..close];
        assert!(
            !tag.contains('<'),
            "{}: '<' inside a tag: {tag}",
            path.display()
        );
        assert_eq!(tag.matches('"').count() % 2, 0, "unbalanced quotes: {tag}");
        check_entities(tag, path);
        if let Some(name) = tag.strip_prefix('/') {
            let top = stack.pop().unwrap_or_default();
            assert_eq!(
                top,
                name.trim(),
                "{}: </{name}> closes <{top}>",
                path.display()
            );
        } else if !tag.ends_with('/') {
            let name = tag
                .split_whitespace()
                .next()
                .unwrap_or_default()
                .to_string();
            if stack.is_empty() {
                roots += 1;
            }
            stack.push(name);
        } else if stack.is_empty() {
            roots += 1;
        }
        rest = &rest[close + 1..];
    }
    assert!(stack.is_empty(), "{}: unclosed {stack:?}", path.display());
    assert_eq!(roots, 1, "{}: one root element", path.display());
    assert!(rest.trim().is_empty());
}

fn check_entities(s: &str, path: &Path) {
    for (i, _) in s.match_indices('&') {
        let entity = &s[i..];
        assert!(
            ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"]
                .iter()
                .any(|e| entity.starts_with(e)),
            "{}: bare & at {:?}",
            path.display(),
            &entity[..entity.len().min(12)]
        );
    }
}

#[test]
fn the_svg_check_catches_broken_documents() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bad = [
        r#"<svg xmlns="http://www.w3.org/2000/svg"><g></svg>"#,
        r#"<svg xmlns="http://www.w3.org/2000/svg"><text>a & b</text></svg>"#,
        r#"<svg xmlns="http://www.w3.org/2000/svg"></svg><svg></svg>"#,
    ];
    for (i, doc) in bad.iter().enumerate() {
        let p = dir.path().join(format!("{i}.svg"));
        std::fs::write(&p, doc).expect("write");
        let caught = std::panic::catch_unwind(|| assert_well_formed_svg(&p)).is_err();
        assert!(caught, "not caught: {doc}");
    }
}

/// `walks --json` prints the issue's shape: per-trial rows with `pednav process`'s metric
/// keys, the means and the reduction; `--out` writes the report and its figures.
#[test]
fn walks_json_and_report() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out_dir = dir.path().join("report");
    let out = out_dir.to_str().expect("utf-8");
    let v = json(&pednav(&[
        "experiment",
        "walks",
        "--trials",
        "1",
        "--json",
        "--out",
        out,
    ]));
    let trials = v["trials"].as_array().expect("trials");
    assert_eq!(trials.len(), 2, "one trial, turning and fixed");
    let methods: Vec<&str> = trials
        .iter()
        .map(|t| t["method"].as_str().unwrap())
        .collect();
    assert_eq!(methods, ["rimu", "fixed"]);
    for t in trials {
        assert_eq!(t["trial"], 1);
        for key in [
            "samples",
            "duration_s",
            "distance_m",
            "rpe_m",
            "rpe_percent",
            "mean_hpe_m",
            "max_hpe_m",
            "max_pe_north_m",
            "max_pe_east_m",
            "zupt_fraction",
        ] {
            assert!(num(t, key).is_finite(), "{key}");
        }
        assert_eq!(t["gyro_bias_deg_s"].as_array().map(|a| a.len()), Some(3));
        // About the paper's 13.4 min and 458–470 m (Table 1).
        assert!((num(t, "duration_s") / 60.0 - 13.4).abs() < 0.5);
        assert!((num(t, "distance_m") - 462.0).abs() < 10.0);
    }
    for m in ["rimu", "fixed"] {
        for key in [
            "max_hpe_m",
            "mean_hpe_m",
            "rpe_m",
            "max_pe_north_m",
            "max_pe_east_m",
        ] {
            assert!(num(&v["mean"][m], key).is_finite(), "mean.{m}.{key}");
        }
    }
    let reduction = num(&v, "max_hpe_reduction_percent");
    let (r, f) = (
        num(&v["mean"]["rimu"], "max_hpe_m"),
        num(&v["mean"]["fixed"], "max_hpe_m"),
    );
    assert!((reduction - 100.0 * (1.0 - r / f)).abs() < 1e-9);

    let report = std::fs::read_to_string(out_dir.join("walks.md")).expect("walks.md");
    for svg in [
        "table1-max-hpe.svg",
        "fig6-z-bias.svg",
        "fig7-tracks-trial-1.svg",
    ] {
        assert_well_formed_svg(&out_dir.join(svg));
        assert!(report.contains(svg), "the report shows {svg}");
    }
    let saved: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("walks.json")).expect("walks.json"))
            .expect("JSON");
    assert_eq!(saved, v, "the saved results are the printed ones");
}

/// `rates` and `schemes` (one short run per case): the issue's shapes, `null` for a case that
/// never converged, and the figures.
#[test]
fn rates_and_schemes_json_and_figures() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().to_str().expect("utf-8");
    let short = [
        "--seeds",
        "1",
        "--duration-s",
        "150",
        "--json",
        "--out",
        out,
    ];
    let rates = json(&pednav(&[&["experiment", "rates"][..], &short].concat()));
    // The experiment's own gyro noise, fitted to the paper's time scale (§3.3).
    assert_eq!(num(&rates["setup"], "gyro_noise_deg_rt_s"), 0.06, "{rates}");
    let rows = rates["rates"].as_array().expect("rates");
    let got: Vec<f64> = rows.iter().map(|r| num(r, "rate_deg_s")).collect();
    assert_eq!(got, [0.6, 1.0, 6.0]);
    for r in rows {
        assert!(r["ttc_0_1_s"].is_f64() || r["ttc_0_1_s"].is_null(), "{r}");
        assert!(r.get("ttc_0_01_s").is_some(), "{r}");
    }
    // 150 s leaves 50 s after the 100 s hold: the 0.01 °/s band is seldom reached and held
    // that soon, so at least one case is null: the key is there, as null.
    assert!(rows.iter().any(|r| r["ttc_0_01_s"].is_null()), "{rates}");

    let schemes = json(&pednav(&[&["experiment", "schemes"][..], &short].concat()));
    let rows = schemes["schemes"].as_array().expect("schemes");
    let got: Vec<u64> = rows.iter().map(|r| r["scheme"].as_u64().unwrap()).collect();
    assert_eq!(got, [1, 2, 3, 4, 5]);
    for r in rows {
        assert!(
            r.get("ttc_0_1_s").is_some()
                && r.get("ttc_0_01_s").is_some()
                && r.get("sigma_below_0_01_s").is_some(),
            "{r}"
        );
    }
    for f in ["fig4-rates.svg", "fig5-schemes.svg"] {
        assert_well_formed_svg(&dir.path().join(f));
    }
    for f in ["rates.md", "schemes.md", "rates.json", "schemes.json"] {
        assert!(dir.path().join(f).is_file(), "{f}");
    }
    // Without --json: the Markdown table.
    let text = pednav(&["experiment", "rates", "--seeds", "1", "--duration-s", "150"]);
    assert!(text.status.success());
    assert!(String::from_utf8_lossy(&text.stdout).contains("| rate [°/s] |"));
}

/// A bad setting is refused before anything runs, and the gyro noise given is the one run.
#[test]
fn bad_settings_are_refused_and_the_gyro_noise_is_reported() {
    for (flag, value) in [
        ("--duration-s", "0"),
        ("--gyro-noise-deg-rt-s", "0"),
        ("--gyro-noise-deg-rt-s", "-0.01"),
        ("--gyro-noise-deg-rt-s", "NaN"),
    ] {
        // `--flag=value`, so that a negative value is not read as a flag.
        let out = pednav(&["experiment", "rates", &format!("{flag}={value}")]);
        assert!(!out.status.success(), "{flag} {value}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(flag),
            "{flag} {value}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let rates = json(&pednav(&[
        "experiment",
        "rates",
        "--seeds",
        "1",
        "--duration-s",
        "150",
        "--gyro-noise-deg-rt-s",
        "0.03",
        "--json",
    ]));
    assert_eq!(num(&rates["setup"], "gyro_noise_deg_rt_s"), 0.03, "{rates}");
    assert_eq!(num(&rates["setup"], "sample_rate_hz"), 100.0, "{rates}");
    // So much noise that the aligner finds no standstill (at 100 Hz, 2 °/√s is 20 °/s per
    // sample, above the aligner's 11 °/s motion level on nearly every sample; at 0.5 °/√s the
    // aligner, which now waits for motion that persists, finds one): the run and the reason
    // are named.
    let out = pednav(&[
        "experiment",
        "rates",
        "--seeds",
        "1",
        "--duration-s",
        "60",
        "--gyro-noise-deg-rt-s",
        "2",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("seed 1") && err.contains("standstill"),
        "{err}"
    );
}

/// The experiment runs walks in-process; `pednav simulate` then `pednav process` on the same
/// walk must give the same figures (the files hold the exact samples; the one pipeline).
#[test]
fn an_experiment_walk_is_what_process_gives_on_the_file() {
    use paper::walks::{self, Method};
    // Relative agreement: the reference comparison interpolates at the truth's own times,
    // which is exact up to rounding (p0 + (p − p0)·1).
    const REL_TOL: f64 = 1e-9;
    let setup = walks::Setup {
        trials: 1,
        rounds: 2,
        ..walks::Setup::default()
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg_path = dir.path().join("sim.json");
    let sim = walks::simulation(&setup, 1, Method::Rimu);
    std::fs::write(&cfg_path, serde_json::to_string(&sim).expect("json")).expect("write");
    let sim_dir = dir.path().join("sim");
    let o = pednav(&[
        "simulate",
        "--config",
        cfg_path.to_str().unwrap(),
        "--out",
        sim_dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lat = sim.latitude_rad.to_degrees().to_string();
    let height = sim.height_m.to_string();
    let v = json(&pednav(&[
        "process",
        sim_dir.join("imu.csv").to_str().unwrap(),
        "--reference",
        sim_dir.join("truth.csv").to_str().unwrap(),
        "--rotation",
        "back-and-forth",
        "--rotation-rate-deg-s",
        "6",
        "--rotation-span-deg",
        "360",
        "--latitude-deg",
        &lat,
        "--height-m",
        &height,
        "--json",
    ]));
    let r = walks::run_trial(&setup, 1, Method::Rimu).expect("walk");
    let pairs = [
        ("distance_m", r.walk.distance_m),
        ("rpe_m", r.walk.rpe_m),
        ("duration_s", r.walk.duration_s),
        ("mean_hpe_m", r.reference.mean_hpe_m),
        ("max_hpe_m", r.reference.max_hpe_m),
        ("max_pe_north_m", r.reference.max_pe_north_m),
        ("max_pe_east_m", r.reference.max_pe_east_m),
    ];
    for (key, ours) in pairs {
        let theirs = num(&v, key);
        assert!(
            (theirs - ours).abs() <= REL_TOL * ours.abs().max(1e-3),
            "{key}: process {theirs}, experiment {ours}"
        );
    }
    assert_eq!(v["samples"].as_u64(), Some(r.walk.samples));
    assert_eq!(v["steps"].as_u64(), Some(r.walk.steps));
}

/// `heading-init`: every case (both methods, both bias starts, three timings), each trial.
#[test]
fn heading_init_json() {
    let v = json(&pednav(&[
        "experiment",
        "heading-init",
        "--trials",
        "1",
        "--json",
    ]));
    let cases = v["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 12);
    for c in cases {
        assert!(["rimu", "fixed"].contains(&c["method"].as_str().unwrap()));
        assert!(["zero", "standstill"].contains(&c["gyro_bias_start"].as_str().unwrap()));
        assert_eq!(c["trials"].as_array().map(|t| t.len()), Some(1));
        for key in [
            "standstill_s",
            "alignment_s",
            "mean_abs_start_heading_error_deg",
            "mean_final_position_error_m",
            "mean_max_hpe_m",
        ] {
            assert!(num(c, key).is_finite(), "{key}: {c}");
        }
    }
}
