//! Exports that write each sensor to a file of its own (one CSV per sensor, in a zip or a
//! directory): which app wrote a file, which sensor it holds, and how to read its rows.
//!
//! - **Sensor Logger** (Android/iOS, Kelvin Choi): every file has the header
//!   `time,seconds_elapsed,z,y,x` (in that order); `time` is the Unix time in ns, and the
//!   file's name says the sensor. `TotalAcceleration.csv` is the accelerometer with gravity
//!   (m/s²), `Gyroscope.csv` the rate of turn (rad/s); `Accelerometer.csv` has gravity removed
//!   and is not a strapdown input ("One-Page Unit Reference", awesome-sensor-logger
//!   `UNITS.md`). iOS writes no `TotalAcceleration.csv`: `Accelerometer.csv` + `Gravity.csv`
//!   would make it, but their sign depends on the app's "Standardise Units & Frames" setting
//!   (`COORDINATES.md`: iOS and Android differ by a sign on all three axes unless it is on),
//!   which the export does not record, so such an export is refused saying so.
//! - **phyphox** (RWTH Aachen): its CSV export is a zip with one `SET.csv` per export set and
//!   a `meta/` folder; the header names are quoted (`"Time (s)","Acceleration x (m/s^2)",…`
//!   from "Acceleration (with g)", `"Gyroscope x (rad/s)"` from "Gyroscope"), the separator
//!   a comma, tab or semicolon (the semicolon with decimal commas), numbers as
//!   `9.806650000E0`, and a column shorter than its set padded with `NaN`
//!   (phyphox-android `DataExport.java`, `CsvFormat`). `Linear Acceleration …` (without g) is
//!   not a strapdown input and is not taken.
//! - **MbientLab MetaWear** (MetaBase app): one CSV per sensor,
//!   `epoch (ms),time (-05:00),elapsed (s),x-axis (g),y-axis (g),z-axis (g)` for the
//!   accelerometer and `…,x-axis (deg/s),y-axis (deg/s),z-axis (deg/s)` for the gyro (older
//!   versions spell the first `epoc (ms)`); `epoch` is the Unix time in ms, shared by both
//!   files (`elapsed` restarts at 0 in each).

use super::error::{IngestError, IngestErrorKind, Location, excerpt};
use super::text::{Fields, Split, parse_number};
use super::{AccelUnit, Format, GyroUnit, TimeUnit};

/// What one file of a multi-file export holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Sensor {
    /// Specific force, gravity included.
    Accel,
    Gyro,
    /// Sensor Logger's `Accelerometer.csv`: acceleration with gravity removed.
    UserAccel,
    /// Sensor Logger's `Gravity.csv`.
    Gravity,
}

/// How to read one file's rows: its time and the three axes of its sensor.
#[derive(Debug, Clone)]
pub(crate) struct PartLayout {
    pub app: Format,
    pub sensor: Sensor,
    pub split: Split,
    /// Fields every row has.
    pub columns: usize,
    /// Fields of t, x, y, z.
    pub fields: [usize; 4],
    /// Their names, for messages.
    pub names: [String; 4],
    /// Numbers written with a decimal comma (phyphox's semicolon export).
    pub decimal_comma: bool,
    /// A row with an empty or `NaN` value is padding (phyphox), skipped with a warning.
    pub skip_missing: bool,
}

impl PartLayout {
    /// The app's own units: its time column's, its accelerometer's and its gyro's.
    pub fn units(app: Format) -> (TimeUnit, AccelUnit, GyroUnit) {
        match app {
            Format::SensorLogger => (TimeUnit::Ns, AccelUnit::Mps2, GyroUnit::Rad),
            Format::MetaWear => (TimeUnit::Ms, AccelUnit::G, GyroUnit::Deg),
            _ => (TimeUnit::S, AccelUnit::Mps2, GyroUnit::Rad),
        }
    }

    /// One row: `(t, [x, y, z])` in the file's units; `Ok(None)` for a padding row.
    pub fn parse(&self, line: &str) -> Result<Option<(f64, [f64; 3])>, IngestErrorKind> {
        let mut v = [0.0; 4];
        let mut found = 0;
        let mut owned = String::new();
        for (i, field) in Fields::new(self.split, line).enumerate() {
            found = i + 1;
            let Some(slot) = self.fields.iter().position(|&f| f == i) else {
                continue;
            };
            let text = if self.decimal_comma {
                owned.clear();
                owned.extend(field.chars().map(|c| if c == ',' { '.' } else { c }));
                owned.as_str()
            } else {
                field
            };
            match parse_number(&self.names[slot], text) {
                Ok(x) => v[slot] = x,
                Err(IngestErrorKind::EmptyField { .. } | IngestErrorKind::NotFinite { .. })
                    if self.skip_missing =>
                {
                    return Ok(None);
                }
                Err(e) => return Err(e),
            }
        }
        if found != self.columns {
            return Err(IngestErrorKind::FieldCount {
                found,
                expected: self.columns,
            });
        }
        Ok(Some((v[0], [v[1], v[2], v[3]])))
    }
}

/// The last path component of an entry name, without `.csv`.
fn stem(entry: &str) -> &str {
    let base = entry.rsplit(['/', '\\']).next().unwrap_or(entry);
    match base.len().checked_sub(4) {
        Some(cut) if base.is_char_boundary(cut) && base[cut..].eq_ignore_ascii_case(".csv") => {
            &base[..cut]
        }
        _ => base,
    }
}

/// The layout of the file `entry` whose first line is `header`, if it is one sensor of a
/// multi-file export pednav reads; `None` for any other file (metadata, other sensors).
pub(crate) fn recognise(entry: &str, header: &str) -> Option<PartLayout> {
    let header = header.strip_prefix('\u{feff}').unwrap_or(header);
    let split = Split::of_header(header);
    let names = split.names(header);
    let find = |want: &str| {
        names
            .iter()
            .position(|n| n.trim().eq_ignore_ascii_case(want))
    };
    let layout = |app, sensor, fields: [usize; 4], decimal_comma, skip_missing| PartLayout {
        app,
        sensor,
        split,
        columns: names.len(),
        fields,
        names: fields.map(|f| names[f].trim().to_string()),
        decimal_comma,
        skip_missing,
    };
    // Sensor Logger: one header for every sensor, the file's name says which.
    if let (Some(t), Some(_), Some(x), Some(y), Some(z)) = (
        find("time"),
        find("seconds_elapsed"),
        find("x"),
        find("y"),
        find("z"),
    ) {
        let sensor = match stem(entry).to_ascii_lowercase().as_str() {
            "totalacceleration" => Sensor::Accel,
            "gyroscope" => Sensor::Gyro,
            "accelerometer" => Sensor::UserAccel,
            "gravity" => Sensor::Gravity,
            _ => return None,
        };
        return Some(layout(
            Format::SensorLogger,
            sensor,
            [t, x, y, z],
            false,
            false,
        ));
    }
    // phyphox: `Time (s)` and three axes named with their unit.
    if let Some(t) = find("Time (s)") {
        let decimal_comma = split == Split::Char(';');
        for (prefix, unit, sensor) in [
            ("Acceleration", "m/s^2", Sensor::Accel),
            ("Gyroscope", "rad/s", Sensor::Gyro),
        ] {
            let axis = |a: char| find(&format!("{prefix} {a} ({unit})"));
            if let (Some(x), Some(y), Some(z)) = (axis('x'), axis('y'), axis('z')) {
                return Some(layout(
                    Format::Phyphox,
                    sensor,
                    [t, x, y, z],
                    decimal_comma,
                    true,
                ));
            }
        }
        return None;
    }
    // MetaWear (MetaBase): `epoch (ms)` and `x-axis (UNIT)`.
    if let Some(t) = find("epoch (ms)").or_else(|| find("epoc (ms)")) {
        for (unit, sensor) in [("g", Sensor::Accel), ("deg/s", Sensor::Gyro)] {
            let axis = |a: char| find(&format!("{a}-axis ({unit})"));
            if let (Some(x), Some(y), Some(z)) = (axis('x'), axis('y'), axis('z')) {
                return Some(layout(Format::MetaWear, sensor, [t, x, y, z], false, false));
            }
        }
    }
    None
}

/// A file of a multi-file export given alone: the error to say so, if `header` is one.
pub(crate) fn alone(header: &str) -> Option<IngestErrorKind> {
    // The name decides Sensor Logger's sensor; any of its names will do to know the app.
    let layout = recognise("Gyroscope.csv", header)?;
    Some(IngestErrorKind::BadHeader(format!(
        "this is one file of {}, which writes each sensor to a file of its own: give the \
         export's zip, its directory, or its accelerometer and gyroscope files together (the \
         header is {:?})",
        layout.app.with_article(),
        excerpt(header, 120)
    )))
}

/// The two files a walk is read from, chosen among the export's (`(name, layout)` for each
/// file recognised; the rest are ignored): the accelerometer's and the gyro's.
pub(crate) fn choose(
    found: &[(String, PartLayout)],
    entries: &[String],
) -> Result<(usize, usize), IngestError> {
    let bad = |m: String| {
        Err(IngestError::new(
            Location::Start,
            IngestErrorKind::BadHeader(m),
        ))
    };
    let of = |s: Sensor| -> Vec<usize> {
        (0..found.len())
            .filter(|&i| found[i].1.sensor == s)
            .collect()
    };
    let listed = || {
        let mut names: Vec<&str> = entries.iter().map(String::as_str).take(20).collect();
        if entries.len() > 20 {
            names.push("…");
        }
        names.join(", ")
    };
    if found.is_empty() {
        return bad(format!(
            "no accelerometer or gyroscope file of a Sensor Logger, phyphox or MetaWear export \
             among {} files ({}); Sensor Logger's are TotalAcceleration.csv and \
             Gyroscope.csv, phyphox's have `Time (s)` and `Acceleration x (m/s^2)` or \
             `Gyroscope x (rad/s)`, MetaWear's `epoch (ms)` and `x-axis (g)` or \
             `x-axis (deg/s)`",
            entries.len(),
            listed()
        ));
    }
    let apps: Vec<Format> = found.iter().map(|(_, l)| l.app).collect();
    if let Some(other) = apps.iter().find(|&&a| a != apps[0]) {
        return bad(format!(
            "the files come from two apps ({} and {}), whose clocks are not one time base",
            apps[0].with_article(),
            other.with_article()
        ));
    }
    let (accel, gyro) = (of(Sensor::Accel), of(Sensor::Gyro));
    for (what, list) in [("accelerometer", &accel), ("gyroscope", &gyro)] {
        if list.len() > 1 {
            return bad(format!(
                "two {what} files ({} and {}): give one walk at a time",
                found[list[0]].0, found[list[1]].0
            ));
        }
    }
    let app = apps[0];
    match (accel.first(), gyro.first()) {
        (Some(&a), Some(&g)) => Ok((a, g)),
        (None, _) if app == Format::SensorLogger && !of(Sensor::UserAccel).is_empty() => bad(
            "this Sensor Logger export has no TotalAcceleration.csv (iOS writes none): its \
             Accelerometer.csv has gravity removed, and adding Gravity.csv back gives a sign \
             that depends on the app's \"Standardise Units & Frames\" setting, which the \
             export does not record; record on Android, or convert the walk to the canonical \
             CSV `t,ax,ay,az,gx,gy,gz` with gravity in it"
                .to_string(),
        ),
        (None, _) => bad(format!(
            "{} without its accelerometer file (files: {})",
            app.with_article(),
            listed()
        )),
        (_, None) => bad(format!(
            "{} without its gyroscope file (files: {})",
            app.with_article(),
            listed()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_app_is_told_by_its_header_and_sensor_logger_by_the_name() {
        let sl = "time,seconds_elapsed,z,y,x";
        let l = recognise("rec/TotalAcceleration.csv", sl).unwrap();
        assert_eq!(
            (l.app, l.sensor, l.fields),
            (Format::SensorLogger, Sensor::Accel, [0, 4, 3, 2])
        );
        assert_eq!(recognise("Gyroscope.csv", sl).unwrap().sensor, Sensor::Gyro);
        assert!(
            recognise("Magnetometer.csv", sl).is_none(),
            "same header, other sensor"
        );
        let ph = "\"Time (s)\";\"Gyroscope x (rad/s)\";\"Gyroscope y (rad/s)\";\"Gyroscope z (rad/s)\";\"Absolute (rad/s)\"";
        let l = recognise("Gyroscope.csv", ph).unwrap();
        assert_eq!(
            (l.app, l.sensor, l.columns, l.decimal_comma),
            (Format::Phyphox, Sensor::Gyro, 5, true)
        );
        assert_eq!(
            l.parse("1,5E-2;1,0E0;2,0E0;-3,0E0;4,0E0").unwrap(),
            Some((0.015, [1.0, 2.0, -3.0]))
        );
        assert_eq!(l.parse("1,5E-2;NaN;NaN;NaN;NaN").unwrap(), None, "padding");
        let lin = "\"Time (s)\",\"Linear Acceleration x (m/s^2)\",\"Linear Acceleration y (m/s^2)\",\"Linear Acceleration z (m/s^2)\"";
        assert!(recognise("Linear Acceleration.csv", lin).is_none());
        let mw = "epoc (ms),time (-05:00),elapsed (s),x-axis (deg/s),y-axis (deg/s),z-axis (deg/s)";
        let l = recognise("MetaWear_Gyroscope_100.000Hz.csv", mw).unwrap();
        assert_eq!(
            (l.app, l.sensor, l.fields),
            (Format::MetaWear, Sensor::Gyro, [0, 3, 4, 5])
        );
    }

    #[test]
    fn a_row_with_the_wrong_count_or_a_bad_number_is_named() {
        let l = recognise("Gyroscope.csv", "time,seconds_elapsed,z,y,x").unwrap();
        assert_eq!(
            l.parse("1,0.1,2,3").unwrap_err().to_string(),
            "row has 4 fields, expected 5"
        );
        assert_eq!(
            l.parse("1,0.1,2,3,abc").unwrap_err().to_string(),
            "x: \"abc\" is not a number"
        );
    }
}
