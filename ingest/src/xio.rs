//! x-io Technologies' CSV export (NGIMU, as in x-io's Gait-Tracking `short_walk.csv`):
//! `Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),
//! Accelerometer Y (g),Accelerometer Z (g)`. Gyro comes before accel, in °/s and g. Columns are
//! found by name, so another order or extra columns (ignored) read the same.

use super::text::{Split, TextLayout};
use super::{AccelUnit, Format, GyroUnit};

/// The seven columns x-io names, in the order of [`TextLayout`]'s values (t, accel, gyro).
pub const XIO_COLUMNS: [&str; 7] = [
    "Time (s)",
    "Accelerometer X (g)",
    "Accelerometer Y (g)",
    "Accelerometer Z (g)",
    "Gyroscope X (deg/s)",
    "Gyroscope Y (deg/s)",
    "Gyroscope Z (deg/s)",
];

pub(crate) fn recognise(names: &[&str]) -> Option<TextLayout> {
    let indices = super::text::find_columns(names, &XIO_COLUMNS)?;
    Some(TextLayout::from_indices(
        Format::Xio,
        Split::Comma,
        names,
        indices,
        (AccelUnit::G, GyroUnit::Deg),
    ))
}

#[cfg(test)]
mod tests {
    use super::super::{G, IngestOptions, SampleReader};
    use nav::ImuSample;

    const HEADER: &str = "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\n";

    #[test]
    fn maps_columns_by_name_and_converts_units() {
        let input = format!("{HEADER}0,180,0,-90,0.5,0,1\n0.0025,0,0,0,0,0,1\n");
        let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        assert_eq!(r.format(), super::Format::Xio);
        let first = r.next().unwrap().unwrap();
        let pi = std::f64::consts::PI;
        let want = ImuSample::new(0.0, [0.5 * G, 0.0, G], [pi, 0.0, -pi / 2.0]);
        assert!((first.accel - want.accel).norm() < 1e-12);
        assert!((first.gyro - want.gyro).norm() < 1e-12);
        assert!(r.next().unwrap().is_ok());
        assert!(r.next().is_none());
    }

    #[test]
    fn exact_repeats_are_dropped_and_counted_once_warned() {
        let row = "0.0025,1,2,3,0,0,1\n";
        let input = format!("{HEADER}0,1,2,3,0,0,1\n{row}{row}{row}0.005,1,2,3,0,0,1\n");
        let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        let n = r.by_ref().collect::<Result<Vec<_>, _>>().unwrap().len();
        assert_eq!(n, 3);
        assert_eq!(r.stats().duplicates_dropped, 2);
        let w = r.take_warnings();
        assert_eq!(w.len(), 1);
        assert!(
            w[0].to_string()
                .starts_with("line 4: dropped a row identical"),
            "{}",
            w[0]
        );
    }

    #[test]
    fn same_time_with_different_values_is_an_error() {
        let input = format!("{HEADER}0,1,2,3,0,0,1\n0.0025,1,2,3,0,0,1\n0.0025,1,2,4,0,0,1\n");
        let r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        let e = r.filter_map(Result::err).next().unwrap();
        assert_eq!(
            e.to_string(),
            "line 4: time does not increase (t = 0.0025 s twice, with different values)"
        );
    }
}
