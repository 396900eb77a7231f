//! What the caller chooses: the format and the units, with the names the CLI and the API use.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::G;

/// A file format, or `Auto` to recognise it from the content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    #[default]
    Auto,
    Csv,
    Xio,
    Pyshoe,
    #[serde(rename = "openshoe")]
    OpenShoe,
    #[serde(rename = "microstrain")]
    MicroStrain,
    #[serde(rename = "sensorconnect")]
    SensorConnect,
}

impl Format {
    pub const ALL: [Format; 7] = [
        Format::Auto,
        Format::Csv,
        Format::Xio,
        Format::Pyshoe,
        Format::OpenShoe,
        Format::MicroStrain,
        Format::SensorConnect,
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
        }
    }

    /// [`Format::describe`] with its indefinite article, for "this is …" messages.
    pub fn with_article(self) -> String {
        let d = self.describe();
        let vowel = matches!(self, Format::Auto | Format::Xio | Format::OpenShoe);
        format!("{} {d}", if vowel { "an" } else { "a" })
    }
}

/// A name that is not one of the accepted ones.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} {given:?} (expected one of: {})", accepted.join(", "))]
pub struct ParseNameError {
    pub what: &'static str,
    pub given: String,
    pub accepted: Vec<&'static str>,
}

fn parse_name<T: Copy>(
    what: &'static str,
    s: &str,
    all: &[T],
    name: fn(T) -> &'static str,
) -> Result<T, ParseNameError> {
    let s = s.trim();
    all.iter()
        .copied()
        .find(|&v| name(v).eq_ignore_ascii_case(s))
        .ok_or_else(|| ParseNameError {
            what,
            given: s.to_string(),
            accepted: all.iter().map(|&v| name(v)).collect(),
        })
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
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

/// How to read an input.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IngestOptions {
    /// `Auto` (the default) recognises the format from the content.
    pub format: Format,
    /// `None`: the format's own unit (canonical CSV: m/s²). `Some` overrides it.
    pub accel_unit: Option<AccelUnit>,
    /// `None`: the format's own unit (canonical CSV: rad/s). `Some` overrides it.
    pub gyro_unit: Option<GyroUnit>,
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
            "unknown format \"xls\" (expected one of: auto, csv, xio, pyshoe, openshoe, microstrain, sensorconnect)"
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
