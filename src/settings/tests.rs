use super::*;
use crate::cli::{Cli, Command};
use clap::Parser;
use serde_json::json;

fn cli_settings(args: &[&str]) -> Result<Settings, clap::Error> {
    let mut argv = vec!["pednav", "process", "walk.csv"];
    argv.extend_from_slice(args);
    match Cli::try_parse_from(argv)?.command {
        Command::Process(p) => Ok(p.settings),
        _ => unreachable!("parsed a process command"),
    }
}

fn query(pairs: &[(&str, &str)]) -> Result<Settings, SettingError> {
    let params: BTreeMap<String, String> = pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    parse(Source::Query, &from_query(&params)?).map(|(s, _)| s)
}

fn object(origin: Source, v: Value) -> Result<(Settings, Labels), SettingError> {
    match v {
        Value::Object(m) => parse(origin, &m),
        _ => panic!("not an object: {v}"),
    }
}

/// The defaults are the flags': no flag, no parameter and an empty object mean one thing.
#[test]
fn the_defaults_are_the_flags() {
    let none = cli_settings(&[]).unwrap();
    assert_eq!(none, Settings::default());
    assert_eq!(query(&[]).unwrap(), none);
    assert_eq!(object(Source::Metadata, json!({})).unwrap().0, none);
    none.validate(Source::Cli).expect("the defaults are valid");
}

#[test]
fn params_mean_what_the_flags_mean() {
    let params = [
        ("format", "xio"),
        ("rotation", "back-and-forth"),
        ("rotation_rate_deg_s", "3"),
        ("heading_deg", "-20"),
        ("latitude_deg", "0.1"),
        ("no_smoothing", "true"),
        ("no_earth_rate", "false"),
        ("loop", "1"),
        ("skip_rows", "2"),
        ("gyro_unit", "DEG"),
        ("detector", "ared"),
        ("gyro_bias_sigma_deg_s", "0.2"),
    ];
    let flags = cli_settings(&[
        "--format",
        "xio",
        "--rotation",
        "back-and-forth",
        "--rotation-rate-deg-s",
        "3",
        "--heading-deg",
        "-20",
        "--latitude-deg",
        "0.1",
        "--no-smoothing",
        "--loop",
        "--skip-rows",
        "2",
        "--gyro-unit",
        "deg",
        "--detector",
        "ared",
        "--gyro-bias-sigma-deg-s",
        "0.2",
    ])
    .unwrap();
    assert_eq!(query(&params).unwrap(), flags);
    // And the JSON of the metadata part, typed.
    let metadata = json!({
        "format": "xio", "rotation": "back-and-forth", "rotation_rate_deg_s": 3,
        "heading_deg": -20.0, "latitude_deg": 0.1, "no_smoothing": true,
        "no_earth_rate": false, "loop": true, "skip_rows": 2, "gyro_unit": "deg",
        "detector": "ared", "gyro_bias_sigma_deg_s": 0.2, "name": "walk 1", "device": null,
    });
    let (s, labels) = object(Source::Metadata, metadata).unwrap();
    assert_eq!(s, flags);
    assert_eq!(labels.name.as_deref(), Some("walk 1"));
    assert_eq!(labels.device, None);
}

/// A bad value or an unknown name is refused naming it, in the words of whoever sent it.
#[test]
fn bad_values_are_named_in_the_callers_words() {
    for (pairs, name, says) in [
        (vec![("format", "fancy")], "format", "fancy"),
        (
            vec![("rotation_rate_deg_s", "fast")],
            "rotation_rate_deg_s",
            "a number",
        ),
        (vec![("colour", "red")], "colour", "unknown"),
        (
            vec![("no_smoothing", "yes")],
            "no_smoothing",
            "true or false",
        ),
        (vec![("skip_rows", "-1")], "skip_rows", "-1"),
        (vec![("skip_rows", "2.5")], "skip_rows", "whole number"),
        (vec![("time_unit", "1")], "time_unit", "unknown time unit"),
        (vec![("rotation", "sideways")], "rotation", "sideways"),
        (vec![("name", "a\u{7}b")], "name", ""),
    ] {
        let e = query(&pairs).unwrap_err();
        assert_eq!(e.name, name, "{e}");
        assert!(e.message.contains(says), "{e}");
        assert!(
            e.to_string()
                .starts_with(&format!("query parameter {name}: ")),
            "{e}"
        );
    }
    for (v, name, says) in [
        (
            json!({"rotation": 1}),
            "rotation",
            "expected a string, got 1",
        ),
        (
            json!({"latitude_deg": "51"}),
            "latitude_deg",
            "expected a number",
        ),
        (json!({"loop": "true"}), "loop", "true or false"),
        (json!({"skip_rows": 2.5}), "skip_rows", "whole number"),
        (json!({"name": 3}), "name", "a string"),
    ] {
        let e = object(Source::Metadata, v).unwrap_err();
        assert_eq!((e.name.as_str(), e.origin), (name, Source::Metadata), "{e}");
        assert!(e.message.contains(says), "{e}");
        assert!(
            e.to_string().starts_with(&format!("setting {name}: ")),
            "{e}"
        );
    }
    // A live start is told the names it takes, which are not a file's layout.
    let e = object(Source::Live, json!({"colour": "red"})).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("start setting colour: unknown; accepted: "),
        "{e}"
    );
    assert!(
        e.message.contains("accel_unit") && e.message.contains("device"),
        "{e}"
    );
    assert!(
        !e.message.contains("skip_rows") && !e.message.contains("fit_heading"),
        "{e}"
    );
}

/// Each range is checked once, by `validate`, for every caller: a value just outside is
/// refused naming its setting, the value at the edge is taken.
#[test]
fn each_range_is_checked_once_for_every_caller() {
    for (name, outside, edge) in [
        ("rotation_rate_deg_s", json!(572.95), json!(572.9)),
        ("rotation_rate_deg_s", json!(0.0009), json!(0.001)),
        ("rotation_span_deg", json!(720.1), json!(720)),
        ("rotation_span_deg", json!(0), json!(0.001)),
        ("latitude_deg", json!(90.01), json!(-90)),
        ("longitude_deg", json!(-180.5), json!(180)),
        ("height_m", json!(100_000), json!(99_999)),
        ("gyro_bias_sigma_deg_s", json!(-0.01), json!(0)),
        ("detector_threshold", json!(0), json!(1e-9)),
        ("detector_full_weight_below", json!(-1), json!(0.5)),
        ("detector_window_s", json!(1.01), json!(1)),
    ] {
        let mut m = Map::new();
        m.insert(name.into(), outside.clone());
        let e = parse(Source::Reprocess, &m).unwrap_err();
        assert_eq!(e.name, name, "{name}={outside}: {e}");
        assert!(
            e.to_string()
                .starts_with(&format!("reprocess field {name}: ")),
            "{e}"
        );
        m.insert(name.into(), edge.clone());
        parse(Source::Reprocess, &m).unwrap_or_else(|e| panic!("{name}={edge}: {e}"));
    }
    // The same check, in the words of the flag, the query and a live start.
    let sigma = Settings {
        gyro_bias_sigma_deg_s: Some(-1.0),
        ..Settings::default()
    };
    for (origin, words) in [
        (Source::Cli, "--gyro-bias-sigma-deg-s: "),
        (Source::Query, "query parameter gyro_bias_sigma_deg_s: "),
        (Source::Metadata, "setting gyro_bias_sigma_deg_s: "),
        (Source::Live, "start setting gyro_bias_sigma_deg_s: "),
    ] {
        let e = sigma.validate(origin).unwrap_err().to_string();
        assert!(e.starts_with(words), "{e}");
    }
    // A flag the parser took is checked the same way, after it.
    let cli = cli_settings(&["--rotation-span-deg", "800"]).unwrap();
    let e = cli.validate(Source::Cli).unwrap_err().to_string();
    assert!(e.starts_with("--rotation-span-deg: must be"), "{e}");
    let e = query(&[("heading_deg", "inf")]).unwrap_err();
    assert_eq!(e.name, "heading_deg", "{e}");
}

/// The detector names `--help` lists are those the parser takes, one detector each.
#[test]
fn each_detector_name_is_a_detector() {
    let kinds: Vec<DetectorKind> = DETECTORS.iter().map(|n| n.parse().unwrap()).collect();
    for (i, a) in kinds.iter().enumerate() {
        assert!(!kinds[i + 1..].contains(a), "{} twice", DETECTORS[i]);
    }
    let e = "fancy".parse::<DetectorKind>().unwrap_err();
    for n in DETECTORS {
        assert!(e.contains(n), "{n} not among {e}");
    }
}

/// Every setting's name is a flag's (`-` for `_`) or one of the two the CLI takes elsewhere.
#[test]
fn every_setting_is_a_flag() {
    let cmd = Settings::augment_args(clap::Command::new("x"));
    let flags: Vec<String> = cmd
        .get_arguments()
        .filter_map(|a| a.get_long().map(|l| l.replace('-', "_")))
        .collect();
    for name in Settings::names() {
        assert!(
            flags.contains(name) || ["longitude_deg", "fit_heading"].contains(&name.as_str()),
            "{name} has no flag"
        );
    }
    assert_eq!(flags.len() + 2, Settings::names().len(), "{flags:?}");
    // In the order declared, as `--help` lists them.
    assert_eq!(Settings::names()[..2], ["format", "accel_unit"]);
    assert_eq!(
        Settings::names().last().map(String::as_str),
        Some("fit_heading")
    );
}

#[test]
fn settings_round_trip_through_json() {
    let s = query(&[
        ("rotation", "continuous"),
        ("detector", "ared"),
        ("columns", "t=1,ax=2,ay=3,az=4,gx=5,gy=6,gz=7"),
        ("delimiter", "semicolon"),
        ("time_unit", "ms"),
        ("longitude_deg", "-0.12"),
    ])
    .unwrap();
    let json = serde_json::to_string(&s).unwrap();
    assert_eq!(Settings::from_stored(&json).unwrap(), s);
}

/// What today's main stores: the settings a job runs with (`settings`) and the settings as
/// given, every value its query text (`params`).
const MAIN_SETTINGS: &str = r#"{"format":"xio","accel_unit":null,"gyro_unit":"deg","columns":null,"time_unit":null,"delimiter":null,"skip_rows":0,"rotation":"back-and-forth","rotation_rate_deg_s":3.0,"rotation_span_deg":360.0,"heading_deg":-20.0,"latitude_deg":51.5,"height_m":0.0,"no_earth_rate":false,"detector":"ared","detector_threshold":null,"detector_full_weight_below":null,"detector_window_s":null,"no_smoothing":true,"loop":false,"gyro_bias_start":"standstill","gyro_bias_sigma_deg_s":null,"fit_heading":false}"#;
const MAIN_PARAMS: &str = r#"{"detector":"ared","device":"left foot","format":"xio","gyro_unit":"deg","heading_deg":"-20","latitude_deg":"51.5","longitude_deg":"-0.12","name":"12","no_smoothing":"1","rotation":"back-and-forth","rotation_rate_deg_s":"3"}"#;

#[test]
fn sessions_stored_by_main_read_back() {
    let stored = Settings::from_stored(MAIN_SETTINGS).unwrap();
    let flags = cli_settings(&[
        "--format",
        "xio",
        "--gyro-unit",
        "deg",
        "--rotation",
        "back-and-forth",
        "--rotation-rate-deg-s",
        "3",
        "--heading-deg=-20",
        "--latitude-deg",
        "51.5",
        "--detector",
        "ared",
        "--no-smoothing",
    ])
    .unwrap();
    assert_eq!(stored, flags);
    // The given settings, as a reprocess starts from them: typed, the labels strings.
    let given = stored_given(MAIN_PARAMS).unwrap();
    assert_eq!(given["rotation_rate_deg_s"], json!(3));
    assert_eq!(given["no_smoothing"], json!(true));
    assert_eq!(given["name"], json!("12"));
    let (s, labels) = parse(Source::Reprocess, &given).unwrap();
    assert_eq!(
        s,
        Settings {
            longitude_deg: -0.12,
            ..flags
        }
    );
    assert_eq!(labels.name.as_deref(), Some("12"));
    assert_eq!(labels.device.as_deref(), Some("left foot"));
    // What this version stores reads back to the same.
    let again = stored_given(&serde_json::to_string(&given).unwrap()).unwrap();
    assert_eq!(again, given);
}
