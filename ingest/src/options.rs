//! What the caller chooses: the format and the units, with the names the CLI and the API use.
//! [`IngestOptions`] is the reading part of the service's walk settings, which flatten it
//! into its flags and its JSON, so each option is declared here once.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::G;
use super::mapping::{ColumnMap, Delimiter, TimeUnit};
use super::names::{ParseNameError, parse_name};

/// A file format, or `Auto` to recognise it from the content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Format {
    #[default]
    Auto,
    Csv,
    Xio,
    Pyshoe,
    OpenShoe,
    MicroStrain,
    SensorConnect,
    Px4,
    Movella,
    Xsens,
    Shimmer,
    /// Sensor Logger's multi-file export (Android/iOS).
    SensorLogger,
    Phyphox,
    /// MbientLab MetaWear CSVs as MetaBase writes them.
    MetaWear,
    /// The layout declared with [`IngestOptions::columns`].
    Columns,
}

impl Format {
    pub const ALL: [Format; 15] = [
        Format::Auto,
        Format::Csv,
        Format::Xio,
        Format::Pyshoe,
        Format::OpenShoe,
        Format::MicroStrain,
        Format::SensorConnect,
        Format::Px4,
        Format::Movella,
        Format::Xsens,
        Format::Shimmer,
        Format::SensorLogger,
        Format::Phyphox,
        Format::MetaWear,
        Format::Columns,
    ];

    /// The name used on the command line and in the API.
    pub fn name(self) -> &'static str {
        match self {
            Format::Auto => "auto",
            Format::Csv => "csv",
            Format::Xio => "xio",
            Format::Pyshoe => "pyshoe",
            Format::OpenShoe => "openshoe",
            Format::MicroStrain => "microstrain",
            Format::SensorConnect => "sensorconnect",
            Format::Px4 => "px4",
            Format::Movella => "movella",
            Format::Xsens => "xsens",
            Format::Shimmer => "shimmer",
            Format::SensorLogger => "sensorlogger",
            Format::Phyphox => "phyphox",
            Format::MetaWear => "metawear",
            Format::Columns => "columns",
        }
    }

    /// A phrase for messages.
    pub fn describe(self) -> &'static str {
        match self {
            Format::Auto => "automatically detected",
            Format::Csv => "canonical CSV",
            Format::Xio => "x-io CSV export",
            Format::Pyshoe => "PyShoe CSV",
            Format::OpenShoe => "OpenShoe/MicroStrain text log",
            Format::MicroStrain => "MicroStrain 3DM-GX3-25 binary stream",
            Format::SensorConnect => "SensorConnect CSV export",
            Format::Px4 => "PX4 sensor_combined CSV (ulog2csv)",
            Format::Movella => "Movella DOT CSV export",
            Format::Xsens => "Xsens MT Manager text export",
            Format::Shimmer => "Shimmer Consensys CSV export",
            Format::SensorLogger => "Sensor Logger export",
            Format::Phyphox => "phyphox export",
            Format::MetaWear => "MbientLab MetaWear (MetaBase) export",
            Format::Columns => "delimited text file with declared columns",
        }
    }

    /// [`Format::describe`] with its indefinite article, for "this is …" messages.
    pub fn with_article(self) -> String {
        let d = self.describe();
        let vowel = matches!(
            self,
            Format::Auto | Format::Xio | Format::OpenShoe | Format::MetaWear
        );
        format!("{} {d}", if vowel { "an" } else { "a" })
    }
}

impl FromStr for Format {
    type Err = ParseNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_name("format", s, &Format::ALL, Format::name)
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Unit of the accelerometer columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AccelUnit {
    /// m/s².
    Mps2,
    /// Standard gravities, 9.80665 m/s².
    G,
}

impl AccelUnit {
    pub const ALL: [AccelUnit; 2] = [AccelUnit::Mps2, AccelUnit::G];
    pub fn name(self) -> &'static str {
        match self {
            AccelUnit::Mps2 => "mps2",
            AccelUnit::G => "g",
        }
    }
    /// Factor to m/s².
    pub fn to_si(self) -> f64 {
        match self {
            AccelUnit::Mps2 => 1.0,
            AccelUnit::G => G,
        }
    }
}

impl FromStr for AccelUnit {
    type Err = ParseNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_name("accelerometer unit", s, &AccelUnit::ALL, AccelUnit::name)
    }
}

impl fmt::Display for AccelUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Unit of the gyro columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GyroUnit {
    /// rad/s.
    Rad,
    /// °/s.
    Deg,
}

impl GyroUnit {
    pub const ALL: [GyroUnit; 2] = [GyroUnit::Rad, GyroUnit::Deg];
    pub fn name(self) -> &'static str {
        match self {
            GyroUnit::Rad => "rad",
            GyroUnit::Deg => "deg",
        }
    }
    /// Factor to rad/s.
    pub fn to_si(self) -> f64 {
        match self {
            GyroUnit::Rad => 1.0,
            GyroUnit::Deg => std::f64::consts::PI / 180.0,
        }
    }
}

impl FromStr for GyroUnit {
    type Err = ParseNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_name("gyro unit", s, &GyroUnit::ALL, GyroUnit::name)
    }
}

impl fmt::Display for GyroUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Serialized as its name, and read back with its `FromStr`: the JSON of a setting takes
/// what its query parameter and flag take (any case), and a wrong name is refused with the
/// list of the right ones.
macro_rules! serde_by_name {
    ($($t:ty),*) => {$(
        impl Serialize for $t {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }
        impl<'de> Deserialize<'de> for $t {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let text = String::deserialize(d)?;
                text.parse().map_err(serde::de::Error::custom)
            }
        }
    )*};
}
serde_by_name!(Format, AccelUnit, GyroUnit);

/// How to read an input: flags of `pednav process` (flattened into the walk settings), fields
/// of a session's settings JSON, and what [`super::SampleReader::new`] takes.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
#[serde(default)]
pub struct IngestOptions {
    /// Input format; `auto` recognises each by content.
    #[cfg_attr(feature = "clap", arg(long, default_value = "auto", value_parser = Named::new(&Format::ALL.map(Format::name), text::<Format>)))]
    pub format: Format,
    /// Accelerometer unit of the samples [default: the format's own, m/s² for canonical
    /// CSV]; given, it overrides the unit any format reads in.
    #[cfg_attr(feature = "clap", arg(long, value_parser = Named::new(&AccelUnit::ALL.map(AccelUnit::name), text::<AccelUnit>)))]
    pub accel_unit: Option<AccelUnit>,
    /// Gyro unit of the samples [default: the format's own, rad/s for canonical CSV];
    /// given, it overrides the unit any format reads in.
    #[cfg_attr(feature = "clap", arg(long, value_parser = Named::new(&GyroUnit::ALL.map(GyroUnit::name), text::<GyroUnit>)))]
    pub gyro_unit: Option<GyroUnit>,
    /// Declare the layout of a file no known layout matches: `t=Time,ax=Acc_X,ay=…,az=…,
    /// gx=…,gy=…,gz=…`, header names or 1-based field indexes. It reads the file as
    /// [`Format::Columns`] (the format must be `auto` or `columns`).
    #[cfg_attr(feature = "clap", arg(long, value_parser = text::<ColumnMap>))]
    pub columns: Option<ColumnMap>,
    /// Unit of the time column: s, ms, us or ns (every known text layout is in seconds).
    #[cfg_attr(feature = "clap", arg(long, value_parser = text::<TimeUnit>))]
    pub time_unit: Option<TimeUnit>,
    /// Field delimiter of a `--columns` layout: comma (the default), semicolon, tab, space,
    /// pipe or one character.
    #[cfg_attr(feature = "clap", arg(long, value_parser = text::<Delimiter>))]
    pub delimiter: Option<Delimiter>,
    /// Lines to drop before the header (a preamble); with `--columns` of indexes only, before
    /// the first data row.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0))]
    pub skip_rows: u64,
    /// Whose options these are, for the words of the messages; not part of a setting.
    #[serde(skip)]
    #[cfg_attr(feature = "clap", arg(skip))]
    pub caller: Caller,
}

/// A value parsed with its type's own `FromStr`, its error as the message.
#[cfg(feature = "clap")]
pub(crate) fn text<T: FromStr>(s: &str) -> Result<T, String>
where
    T::Err: fmt::Display,
{
    s.parse().map_err(|e: T::Err| e.to_string())
}

/// A clap value parser for a named choice that parses with the type's own `FromStr` (so its
/// error lists the names, on the command line and over HTTP alike) and shows the names in
/// `--help`.
#[cfg(feature = "clap")]
#[derive(Clone)]
pub struct Named<T> {
    names: Vec<&'static str>,
    parse: fn(&str) -> Result<T, String>,
}

#[cfg(feature = "clap")]
impl<T> Named<T> {
    pub fn new(names: &[&'static str], parse: fn(&str) -> Result<T, String>) -> Self {
        Self {
            names: names.to_vec(),
            parse,
        }
    }
}

#[cfg(feature = "clap")]
impl<T: Clone + Send + Sync + 'static> clap::builder::TypedValueParser for Named<T> {
    type Value = T;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<T, clap::Error> {
        self.parse.parse_ref(cmd, arg, value)
    }

    fn possible_values(
        &self,
    ) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        Some(Box::new(
            self.names.iter().map(clap::builder::PossibleValue::new),
        ))
    }
}

/// Who gives the options, so that a message names each the way its caller writes it: a flag
/// on the command line, a query parameter or metadata field over HTTP, a field of a live
/// `start`'s settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Caller {
    #[default]
    Cli,
    Http,
    Live,
}

impl Caller {
    /// Option `name` (as the API spells it, `gyro_unit`) alone: `--gyro-unit`, `gyro_unit`,
    /// `"gyro_unit"`.
    pub fn name(self, name: &str) -> String {
        match self {
            Caller::Cli => format!("--{}", name.replace('_', "-")),
            Caller::Http => name.to_string(),
            Caller::Live => format!("\"{name}\""),
        }
    }

    /// Option `name` set to `value`: `--gyro-unit deg`, `gyro_unit=deg`, `"gyro_unit":"deg"`.
    pub fn set(self, name: &str, value: &str) -> String {
        match self {
            Caller::Cli => format!("--{} {value}", name.replace('_', "-")),
            Caller::Http => format!("{name}={value}"),
            Caller::Live => format!("\"{name}\":\"{value}\""),
        }
    }
}

impl IngestOptions {
    /// Options that cannot go together, said in the caller's words.
    pub fn check(&self) -> Result<(), String> {
        let c = self.caller;
        match (self.format, &self.columns) {
            (Format::Auto | Format::Columns, Some(_)) | (_, None) => {}
            (f, Some(_)) => {
                return Err(format!(
                    "{} declares the layout, so it cannot be read as {}; leave {}",
                    c.name("columns"),
                    c.set("format", f.name()),
                    c.set("format", "auto"),
                ));
            }
        }
        if self.format == Format::Columns && self.columns.is_none() {
            return Err(format!(
                "{} needs {}",
                c.set("format", "columns"),
                c.set("columns", "t=…,ax=…,ay=…,az=…,gx=…,gy=…,gz=…")
            ));
        }
        if self.delimiter.is_some() && self.columns.is_none() {
            return Err(format!(
                "{} is for a layout declared with {} (known layouts know their own)",
                c.name("delimiter"),
                c.name("columns")
            ));
        }
        if self.format == Format::MicroStrain && (self.skip_rows > 0 || self.time_unit.is_some()) {
            return Err(format!(
                "{} and {} are for text files, not {}",
                c.name("skip_rows"),
                c.name("time_unit"),
                c.set("format", "microstrain")
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for f in Format::ALL {
            assert_eq!(f.to_string().parse::<Format>(), Ok(f));
        }
        for u in AccelUnit::ALL {
            assert_eq!(u.to_string().parse::<AccelUnit>(), Ok(u));
        }
        for u in GyroUnit::ALL {
            assert_eq!(u.to_string().parse::<GyroUnit>(), Ok(u));
        }
        assert_eq!(
            "xls".parse::<Format>().unwrap_err().to_string(),
            "unknown format \"xls\" (expected one of: auto, csv, xio, pyshoe, openshoe, microstrain, sensorconnect, px4, movella, xsens, shimmer, sensorlogger, phyphox, metawear, columns)"
        );
        assert_eq!("G".parse::<AccelUnit>(), Ok(AccelUnit::G));
    }

    #[test]
    fn serde_names_match_display() {
        for f in Format::ALL {
            assert_eq!(serde_json::to_string(&f).unwrap(), format!("\"{f}\""));
        }
    }
}
