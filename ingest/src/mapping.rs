//! A declared layout for files no known layout matches: which column holds which value
//! (`t=Time,ax=Acc_X,…` by name or 1-based index), the time unit and the delimiter. Each type
//! parses from and prints as the text the CLI, the query and a live `start` take, and is
//! stored with a session as that text.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::names::ParseNameError;

/// The seven values a sample needs, as `--columns` names them.
pub const VALUE_KEYS: [&str; 7] = ["t", "ax", "ay", "az", "gx", "gy", "gz"];

/// Where one value is: a header name (matched ignoring case and surrounding spaces) or a
/// 1-based field index.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum ColumnRef {
    Name(String),
    Index(usize),
}

impl fmt::Display for ColumnRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ColumnRef::Name(n) => f.write_str(n),
            ColumnRef::Index(i) => write!(f, "{i}"),
        }
    }
}

/// `t=Time,ax=Acc_X,ay=Acc_Y,az=Acc_Z,gx=Gyr_X,gy=Gyr_Y,gz=Gyr_Z`: every value once.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ColumnMap {
    /// In the order of [`VALUE_KEYS`].
    pub columns: [ColumnRef; 7],
}

impl ColumnMap {
    /// True when any value is found by name, so the file needs a header row.
    pub fn by_name(&self) -> bool {
        self.columns.iter().any(|c| matches!(c, ColumnRef::Name(_)))
    }
}

/// Why a `--columns` text is not a mapping.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0} (expected t=…,ax=…,ay=…,az=…,gx=…,gy=…,gz=… with header names or 1-based indexes)")]
pub struct ParseColumnsError(pub String);

impl FromStr for ColumnMap {
    type Err = ParseColumnsError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut found: [Option<ColumnRef>; 7] = Default::default();
        for part in s.split(',') {
            let part = part.trim();
            if part.is_empty() {
                continue;
            }
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| ParseColumnsError(format!("{part:?} has no '='")))?;
            let (key, value) = (key.trim(), value.trim());
            let slot = VALUE_KEYS
                .iter()
                .position(|k| k.eq_ignore_ascii_case(key))
                .ok_or_else(|| ParseColumnsError(format!("unknown value {key:?}")))?;
            if value.is_empty() {
                return Err(ParseColumnsError(format!("{key}= names no column")));
            }
            let column = match value.parse::<usize>() {
                Ok(0) => return Err(ParseColumnsError(format!("{key}=0: indexes start at 1"))),
                Ok(i) => ColumnRef::Index(i),
                Err(_) => ColumnRef::Name(value.to_string()),
            };
            if found[slot].replace(column).is_some() {
                return Err(ParseColumnsError(format!("{key} given twice")));
            }
        }
        let missing: Vec<&str> = VALUE_KEYS
            .iter()
            .zip(&found)
            .filter(|(_, c)| c.is_none())
            .map(|(k, _)| *k)
            .collect();
        if !missing.is_empty() {
            return Err(ParseColumnsError(format!("missing {}", missing.join(", "))));
        }
        Ok(ColumnMap {
            columns: found.map(|c| c.unwrap_or(ColumnRef::Index(1))),
        })
    }
}

impl fmt::Display for ColumnMap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, (k, c)) in VALUE_KEYS.iter().zip(&self.columns).enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{k}={c}")?;
        }
        Ok(())
    }
}

/// Unit of the time column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TimeUnit {
    S,
    Ms,
    Us,
    Ns,
}

impl TimeUnit {
    pub const ALL: [TimeUnit; 4] = [TimeUnit::S, TimeUnit::Ms, TimeUnit::Us, TimeUnit::Ns];
    pub fn name(self) -> &'static str {
        match self {
            TimeUnit::S => "s",
            TimeUnit::Ms => "ms",
            TimeUnit::Us => "us",
            TimeUnit::Ns => "ns",
        }
    }
    /// Factor to seconds.
    pub fn to_si(self) -> f64 {
        match self {
            TimeUnit::S => 1.0,
            TimeUnit::Ms => 1e-3,
            TimeUnit::Us => 1e-6,
            TimeUnit::Ns => 1e-9,
        }
    }
}

impl FromStr for TimeUnit {
    type Err = ParseNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = if s.trim() == "µs" { "us" } else { s };
        let all = TimeUnit::ALL;
        all.iter()
            .copied()
            .find(|u| u.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| ParseNameError {
                what: "time unit",
                given: s.trim().to_string(),
                accepted: all.iter().map(|u| u.name()).collect(),
            })
    }
}

impl fmt::Display for TimeUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The field delimiter of a declared layout: one ASCII character, or `comma`, `semicolon`,
/// `tab`, `space` (which also splits on runs of spaces) or `pipe`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Delimiter(pub u8);

const DELIMITER_NAMES: [(&str, u8); 5] = [
    ("comma", b','),
    ("semicolon", b';'),
    ("tab", b'\t'),
    ("space", b' '),
    ("pipe", b'|'),
];

impl FromStr for Delimiter {
    type Err = ParseNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if let Some((_, b)) = DELIMITER_NAMES
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(s.trim()))
        {
            return Ok(Delimiter(*b));
        }
        match s.as_bytes() {
            [b'\\', b't'] => Ok(Delimiter(b'\t')),
            [b] if b.is_ascii() && !b.is_ascii_alphanumeric() && *b != b'\n' && *b != b'\r' => {
                Ok(Delimiter(*b))
            }
            _ => Err(ParseNameError {
                what: "delimiter",
                given: s.to_string(),
                accepted: vec![
                    "comma",
                    "semicolon",
                    "tab",
                    "space",
                    "pipe",
                    "or one character",
                ],
            }),
        }
    }
}

impl fmt::Display for Delimiter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match DELIMITER_NAMES.iter().find(|(_, b)| *b == self.0) {
            Some((n, _)) => f.write_str(n),
            None => write!(f, "{}", char::from(self.0)),
        }
    }
}

/// Serialized as the text it parses from, so a stored session reads like its query.
macro_rules! serde_as_text {
    ($($t:ty),*) => {$(
        impl Serialize for $t {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.collect_str(self)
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
serde_as_text!(ColumnMap, TimeUnit, Delimiter);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_parse_names_and_indexes_and_print_back() {
        let m: ColumnMap = "t=Time, ax=Acc_X,ay=Acc_Y,az=Acc_Z,gx=5,gy=6,GZ=7"
            .parse()
            .unwrap();
        assert_eq!(m.columns[0], ColumnRef::Name("Time".into()));
        assert_eq!(m.columns[4], ColumnRef::Index(5));
        assert!(m.by_name());
        assert_eq!(
            m.to_string(),
            "t=Time,ax=Acc_X,ay=Acc_Y,az=Acc_Z,gx=5,gy=6,gz=7"
        );
        assert_eq!(m.to_string().parse::<ColumnMap>(), Ok(m));
    }

    #[test]
    fn bad_columns_say_what_is_wrong() {
        let e = |s: &str| s.parse::<ColumnMap>().unwrap_err().0;
        assert_eq!(e("t=1,ax=2"), "missing ay, az, gx, gy, gz");
        assert_eq!(e("t=1,t=2"), "t given twice");
        assert_eq!(e("q=1"), "unknown value \"q\"");
        assert_eq!(e("t=0"), "t=0: indexes start at 1");
        assert_eq!(e("t"), "\"t\" has no '='");
    }

    #[test]
    fn units_and_delimiters_round_trip() {
        for u in TimeUnit::ALL {
            assert_eq!(u.to_string().parse::<TimeUnit>(), Ok(u));
        }
        for d in [",", ";", "tab", "space", "|", ":"] {
            let parsed: Delimiter = d.parse().unwrap();
            assert_eq!(parsed.to_string().parse::<Delimiter>(), Ok(parsed));
        }
        assert_eq!("\\t".parse::<Delimiter>(), Ok(Delimiter(b'\t')));
        assert!("ab".parse::<Delimiter>().is_err());
        assert!("x".parse::<Delimiter>().is_err());
    }
}
