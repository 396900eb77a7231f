//! The walk settings: one type for every caller. `pednav process`, `evaluate` and `replay` take
//! it as flags (clap's derive), an upload as query parameters or its metadata part's JSON, a
//! reprocess and a live `start` as JSON (serde's derive on the same struct); the session
//! stores it as that JSON and its job and live filter run from it. It is checked once, by
//! [`Settings::validate`], whose error names the setting the way its caller wrote it
//! ([`Source`]). The display units (degrees) end here: [`Settings::nav_config`] gives the
//! core's SI settings.

use clap::{Args, ValueEnum};
use ingest::{Caller, IngestOptions, Named};
use nav::config::{Config, GyroBiasInit};
use nav::rotation::Rotation;
use nav::zupt::DetectorKind;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::sync::LazyLock;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RotationMode {
    None,
    Auto,
    Continuous,
    BackAndForth,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BiasStart {
    Standstill,
    Zero,
}

/// Everything that decides how a walk is read and processed, in display units, named as the
/// API names it (`--` and `-` for `_` on the command line). Serialized flat: a session's
/// `settings`. A field missing from the JSON takes its default, so sessions stored before a
/// setting existed read back.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    #[command(flatten)]
    #[serde(flatten)]
    pub ingest: IngestOptions,
    /// How the IMU's platform turns about the sensor y axis.
    #[arg(long, value_enum, default_value = "auto")]
    pub rotation: RotationMode,
    /// Platform turn rate [°/s] for `continuous` and `back-and-forth` (checked whatever the
    /// mode).
    #[arg(long, default_value_t = 6.0)]
    pub rotation_rate_deg_s: f64,
    /// Platform sweep [°] for `back-and-forth` (the paper's scheme 2 is 360).
    #[arg(long, default_value_t = 360.0)]
    pub rotation_span_deg: f64,
    /// Heading of the sensor x axis at the start [°] from north.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub heading_deg: f64,
    /// Latitude for gravity and Earth rate [°].
    #[arg(long, default_value_t = 45.0, allow_negative_numbers = true)]
    pub latitude_deg: f64,
    /// Longitude of the start [°]: where a session's track is put on the globe. The CLI's
    /// outputs are in local metres; `replay` has it as a flag of its own.
    #[arg(skip)]
    pub longitude_deg: f64,
    /// Ellipsoidal height for gravity [m].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub height_m: f64,
    /// Leave Earth rate out of the mechanization (it is modelled by default).
    #[arg(long)]
    pub no_earth_rate: bool,
    /// Zero-velocity detector.
    #[arg(long, default_value = "shoe", value_parser = Named::new(&DETECTORS, parse_detector))]
    pub detector: DetectorKind,
    /// Detector threshold (statistic on the reference noise scale; each detector has its own
    /// default).
    #[arg(long)]
    pub detector_threshold: Option<f64>,
    /// Statistic below which a ZUPT has its full weight (above it, less and less).
    #[arg(long)]
    pub detector_full_weight_below: Option<f64>,
    /// Detector window [s].
    #[arg(long)]
    pub detector_window_s: Option<f64>,
    /// Give the forward filter's track, not the smoothed one (live tracking gives this one).
    #[arg(long)]
    pub no_smoothing: bool,
    /// The walk ends where it started: `rpe_m` is then its return error (a closed loop's
    /// figure); otherwise it is only where the walk ended, as far from the start.
    #[arg(long = "loop", id = "loop")]
    #[serde(rename = "loop")]
    pub closed_loop: bool,
    /// Where the gyro bias estimate starts: the mean of the first standstill (its still part),
    /// or zero (trusting a factory calibration).
    #[arg(long, value_enum, default_value = "standstill")]
    pub gyro_bias_start: BiasStart,
    /// 1σ of a gyro bias that starts at zero [°/s] (default 0.02, a calibrated gyro's residual;
    /// the paper's specification for the GX3-25 is 0.2).
    #[arg(long, allow_negative_numbers = true)]
    pub gyro_bias_sigma_deg_s: Option<f64>,
    /// Fit the initial heading (one rotation about the start) before comparing with the
    /// reference track (field note 7). On the command line it is `process --fit-heading`,
    /// which needs `--reference`.
    #[arg(skip)]
    pub fit_heading: bool,
}

/// The defaults, which are also the flags' (a test checks the two agree).
impl Default for Settings {
    fn default() -> Self {
        Self {
            ingest: IngestOptions::default(),
            rotation: RotationMode::Auto,
            rotation_rate_deg_s: 6.0,
            rotation_span_deg: 360.0,
            heading_deg: 0.0,
            latitude_deg: 45.0,
            longitude_deg: 0.0,
            height_m: 0.0,
            no_earth_rate: false,
            detector: DetectorKind::default(),
            detector_threshold: None,
            detector_full_weight_below: None,
            detector_window_s: None,
            no_smoothing: false,
            closed_loop: false,
            gyro_bias_start: BiasStart::Standstill,
            gyro_bias_sigma_deg_s: None,
            fit_heading: false,
        }
    }
}

/// The detectors' names (`nav` knows no CLI; a test checks that each names a different one).
const DETECTORS: [&str; 4] = ["shoe", "ared", "mv", "mag"];

fn parse_detector(s: &str) -> Result<DetectorKind, String> {
    s.parse()
}

/// Who gave the settings, so that an error names a setting as that caller wrote it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// Flags of `pednav process`, `evaluate` or `replay`.
    Cli,
    /// Query parameters of an upload.
    Query,
    /// The `metadata` part of a multipart upload.
    Metadata,
    /// The body of a reprocess.
    Reprocess,
    /// The `settings` of a live walk's `start`.
    Live,
}

impl Source {
    /// Setting `name` (as the API spells it) in the caller's words.
    pub fn field(self, name: &str) -> String {
        match self {
            Source::Cli => format!("--{}", name.replace('_', "-")),
            Source::Query => format!("query parameter {name}"),
            Source::Metadata => format!("setting {name}"),
            Source::Reprocess => format!("reprocess field {name}"),
            Source::Live => format!("start setting {name}"),
        }
    }

    /// The words ingest's messages use for this caller.
    pub fn caller(self) -> Caller {
        match self {
            Source::Cli => Caller::Cli,
            Source::Query | Source::Metadata | Source::Reprocess => Caller::Http,
            Source::Live => Caller::Live,
        }
    }
}

/// A setting refused: which (as the API names it), and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}: {message}", origin.field(name))]
pub struct SettingError {
    pub origin: Source,
    pub name: String,
    pub message: String,
}

/// A session's labels, given beside its settings (and stored in columns of their own).
pub const LABELS: [&str; 2] = ["name", "device"];

/// The labels a caller gave.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Labels {
    pub name: Option<String>,
    pub device: Option<String>,
}

/// The defaults as JSON, named as the API spells them: the settings' names and, for those
/// that are not optional, their JSON types, read off serde's own output so that they cannot
/// drift from what it takes.
static DEFAULTS: LazyLock<Map<String, Value>> =
    LazyLock::new(|| match serde_json::to_value(Settings::default()) {
        Ok(Value::Object(m)) => m,
        _ => Map::new(),
    });
/// The names in the order the struct declares them (a JSON map sorts its keys), for the
/// messages that list them.
static NAMES: LazyLock<Vec<String>> = LazyLock::new(|| {
    serde_json::to_string(&Settings::default())
        .ok()
        .and_then(|json| serde_json::from_str::<Keys>(&json).ok())
        .map(|k| k.0)
        .unwrap_or_default()
});

/// A JSON object's keys, in the order written.
struct Keys(Vec<String>);

impl<'de> Deserialize<'de> for Keys {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = Keys;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut m: A) -> Result<Keys, A::Error> {
                let mut keys = Vec::new();
                while let Some((k, _)) = m.next_entry::<String, serde::de::IgnoredAny>()? {
                    keys.push(k);
                }
                Ok(Keys(keys))
            }
        }
        d.deserialize_map(Visit)
    }
}

/// The settings of a file's layout, which a live walk does not take: its rows have one. (Nor
/// does it take `fit_heading`: it has no reference track.)
pub const LAYOUT: [&str; 4] = ["format", "columns", "delimiter", "skip_rows"];

impl Settings {
    /// Every setting's name, as the API spells it.
    pub fn names() -> &'static [String] {
        &NAMES
    }

    /// Check every value against its range, once, whoever gave it; the error names the
    /// setting as `origin` spells it. Pairs of reading options that cannot go together are
    /// [`IngestOptions::check`]'s, which the reader applies.
    pub fn validate(&self, origin: Source) -> Result<(), SettingError> {
        let refuse = |name: &str, message: String| {
            Err(SettingError {
                origin,
                name: name.to_string(),
                message,
            })
        };
        // The API's schema gives these ranges. A rate or sweep is refused out of range
        // whatever the rotation mode, so that a setting means one thing everywhere. The
        // floor of 0.001 (°/s, °) keeps a denormal from turning into zero radians.
        let rate = self.rotation_rate_deg_s;
        if !(0.001..572.95).contains(&rate) {
            return refuse(
                "rotation_rate_deg_s",
                format!("must be from 0.001 to below 572.95 °/s (10 rad/s), got {rate}"),
            );
        }
        let span = self.rotation_span_deg;
        if !(0.001..=720.0).contains(&span) {
            return refuse(
                "rotation_span_deg",
                format!("must be from 0.001 to 720°, got {span}"),
            );
        }
        if !self.heading_deg.is_finite() {
            return refuse("heading_deg", "must be a finite angle [°]".into());
        }
        for (name, v, limit) in [
            ("latitude_deg", self.latitude_deg, 90.0),
            ("longitude_deg", self.longitude_deg, 180.0),
        ] {
            if !(-limit..=limit).contains(&v) {
                return refuse(name, format!("must be in [-{limit}, {limit}]°, got {v}"));
            }
        }
        // The core's bound on the height, its range for the gravity model.
        if !(self.height_m.is_finite() && self.height_m.abs() < 1.0e5) {
            return refuse(
                "height_m",
                format!("must be within ±100 km (±100000 m), got {}", self.height_m),
            );
        }
        if let Some(s) = self.gyro_bias_sigma_deg_s
            && !(s.is_finite() && s >= 0.0)
        {
            return refuse(
                "gyro_bias_sigma_deg_s",
                format!("must be a finite number ≥ 0, got {s}"),
            );
        }
        // The detector's settings are the core's own, checked by it under the names the API
        // uses (`detector_threshold`, …); anything else it refuses is named as a whole.
        match self.nav_config().validate() {
            Ok(()) => Ok(()),
            Err(nav::Error::Config { name, reason }) if NAMES.iter().any(|n| n == name) => {
                refuse(name, reason)
            }
            Err(e) => refuse("settings", e.to_string()),
        }
    }

    /// The core's settings, in SI and radians.
    pub fn nav_config(&self) -> Config {
        let mut nav = Config {
            heading: self.heading_deg.to_radians(),
            latitude: self.latitude_deg.to_radians(),
            height: self.height_m,
            earth_rate: !self.no_earth_rate,
            smoothing: !self.no_smoothing,
            rotation: match self.rotation {
                RotationMode::None => Rotation::None,
                RotationMode::Auto => Rotation::Auto,
                RotationMode::Continuous => Rotation::Continuous {
                    rate_rad_s: self.rotation_rate_deg_s.to_radians(),
                },
                RotationMode::BackAndForth => Rotation::BackAndForth {
                    rate_rad_s: self.rotation_rate_deg_s.to_radians(),
                    span_rad: self.rotation_span_deg.to_radians(),
                },
            },
            ..Config::default()
        };
        nav.detector = nav::zupt::DetectorConfig::for_kind(self.detector);
        if let Some(t) = self.detector_full_weight_below {
            nav.detector.full_weight_below = t;
        }
        if let Some(t) = self.detector_threshold {
            nav.detector.threshold = t;
        }
        if let Some(w) = self.detector_window_s {
            nav.detector.window_s = w;
        }
        if let Some(s) = self.gyro_bias_sigma_deg_s {
            nav.filter.gyro_bias_calibrated = s.to_radians();
        }
        nav.filter.gyro_bias_init = match self.gyro_bias_start {
            BiasStart::Standstill => GyroBiasInit::Standstill,
            BiasStart::Zero => GyroBiasInit::Zero,
        };
        nav
    }

    /// The reading options, their messages in `caller`'s words.
    pub fn ingest_for(&self, caller: Caller) -> IngestOptions {
        IngestOptions {
            caller,
            ..self.ingest.clone()
        }
    }

    /// A session's stored settings back (the `settings` JSON).
    pub fn from_stored(json: &str) -> Result<Self, String> {
        serde_json::from_str(json).map_err(|e| format!("stored settings unreadable: {e}"))
    }
}

/// The settings and labels a caller gave as a JSON object (a metadata part, a reprocess's
/// result, a live `start`'s `settings`): each value must have its setting's JSON type, `null`
/// is "not given" (the default), an unknown name is refused with the list of the known ones.
/// Checked with [`Settings::validate`].
pub fn parse(
    origin: Source,
    given: &Map<String, Value>,
) -> Result<(Settings, Labels), SettingError> {
    let err = |name: &str, message: String| SettingError {
        origin,
        name: name.to_string(),
        message,
    };
    let mut fields = Map::new();
    let mut labels = Labels::default();
    for (k, v) in given {
        if LABELS.contains(&k.as_str()) {
            let label = match v {
                Value::Null => None,
                Value::String(s) => match crate::label::problem(s) {
                    Some(p) => return Err(err(k, p)),
                    None => Some(s.clone()),
                },
                _ => return Err(err(k, format!("expected a string, got {v}"))),
            };
            if k == "name" {
                labels.name = label;
            } else {
                labels.device = label;
            }
            continue;
        }
        if !NAMES.contains(k) {
            return Err(err(k, format!("unknown; accepted: {}", accepted(origin))));
        }
        if v.is_null() {
            continue;
        }
        // One field at a time, so that a wrong type is named by its field: serde's own
        // message does not say which.
        one(k, v.clone()).map_err(|e| err(k, e))?;
        fields.insert(k.clone(), v.clone());
    }
    let settings: Settings = serde_json::from_value(Value::Object(fields))
        .map_err(|e| err("settings", e.to_string()))?;
    settings.validate(origin)?;
    Ok((settings, labels))
}

/// The names `origin` takes, for the message that refuses another.
fn accepted(origin: Source) -> String {
    NAMES
        .iter()
        .map(String::as_str)
        .filter(|n| !(origin == Source::Query && *n == "fit_heading"))
        .filter(|n| !(origin == Source::Live && (LAYOUT.contains(n) || *n == "fit_heading")))
        .chain(LABELS)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Setting `name` alone set to `v`: the setting as read, or serde's reason.
fn one(name: &str, v: Value) -> Result<Settings, String> {
    // A value of another JSON type than the default's is refused as such: serde would read
    // an object as a named choice's variant (`{"rotation": {"a": 1}}`, "unknown variant").
    let kind = |v: &Value| match v {
        Value::String(_) => Some("a string"),
        Value::Number(_) => Some("a number"),
        Value::Bool(_) => Some("true or false"),
        _ => None,
    };
    if let Some(expected) = DEFAULTS.get(name).and_then(kind)
        && kind(&v) != Some(expected)
    {
        return Err(format!("expected {expected}, got {v}"));
    }
    let mut m = Map::new();
    m.insert(name.to_string(), v.clone());
    serde_json::from_value::<Settings>(Value::Object(m)).map_err(|e| {
        // serde says "invalid type: string \"x\", expected f64"; say it in the schema's words.
        let text = e.to_string();
        match text.split_once(", expected ") {
            Some((_, expected)) if text.starts_with("invalid type") => {
                format!("expected {}, got {v}", json_type(expected))
            }
            _ => text,
        }
    })
}

/// serde's name of what it expected, as the API's schema says it.
fn json_type(expected: &str) -> &str {
    match expected {
        "f64" => "a number",
        "u64" => "a whole number ≥ 0",
        "a boolean" => "true or false",
        e if e.starts_with("a string") || e.starts_with("string") => "a string",
        e => e,
    }
}

/// A query parameter's value as the JSON value it stands for: `6` and `-0.5` numbers, `true`
/// and `false` booleans (also `1` and `0`, which the query has always taken for a switch),
/// anything else a string, tried in that order against the setting's type. A label or an
/// unknown name stays a string (for [`parse`] to check or refuse).
fn query_value(name: &str, v: &str) -> Result<Value, SettingError> {
    let text = Value::String(v.to_string());
    if LABELS.contains(&name) || !NAMES.iter().any(|n| n == name) {
        return Ok(text);
    }
    let mut tries = Vec::with_capacity(3);
    if let Ok(n) = v.parse::<u64>() {
        tries.push(Value::from(n));
    } else if let Ok(n) = v.parse::<i64>() {
        tries.push(Value::from(n));
    } else if let Ok(x) = v.parse::<f64>()
        && x.is_finite()
    {
        // Parsed as the CLI parses a flag, so that a query and a flag give the same bits.
        tries.push(Value::from(x));
    }
    match v {
        "true" | "1" => tries.push(Value::Bool(true)),
        "false" | "0" => tries.push(Value::Bool(false)),
        _ => {}
    }
    let mut errors = Vec::with_capacity(tries.len() + 1);
    for t in tries.into_iter().chain([text.clone()]) {
        match one(name, t.clone()) {
            Ok(_) => return Ok(t),
            Err(e) => errors.push((t, e)),
        }
    }
    // The reason of the try of the setting's own JSON type (`skip_rows=2.5`: not a whole
    // number), else the string's (`time_unit=1`: not a unit's name), with the value as sent.
    let own = |t: &Value| match DEFAULTS.get(name) {
        Some(Value::Number(_)) => t.is_number(),
        Some(Value::Bool(_)) => t.is_boolean(),
        _ => false,
    };
    let message = match errors.iter().position(|(t, _)| own(t)) {
        Some(i) => errors.swap_remove(i).1,
        None => errors.pop().map(|(_, e)| e).unwrap_or_default(),
    };
    Err(SettingError {
        origin: Source::Query,
        name: name.to_string(),
        message: message.replace(&format!("got {text}"), &format!("got {v:?}")),
    })
}

/// Query parameters (name, value as sent) as the JSON object of settings they stand for,
/// each value checked against its setting's type.
pub fn from_query(params: &BTreeMap<String, String>) -> Result<Map<String, Value>, SettingError> {
    params
        .iter()
        .map(|(k, v)| Ok((k.clone(), query_value(k, v)?)))
        .collect()
}

/// A session's stored `params` (the settings as given) as a JSON object of settings. Those
/// stored before the settings had one type hold every value as its query text (`"6"`,
/// `"true"`), which is read as the query is read.
pub fn stored_given(params: &str) -> Result<Map<String, Value>, String> {
    let m: Map<String, Value> =
        serde_json::from_str(params).map_err(|e| format!("stored settings unreadable: {e}"))?;
    m.into_iter()
        .map(|(k, v)| match v {
            Value::String(s) => query_value(&k, &s)
                .map(|v| (k, v))
                .map_err(|e| format!("stored settings unreadable: {e}")),
            v => Ok((k, v)),
        })
        .collect()
}

#[cfg(test)]
mod tests;
