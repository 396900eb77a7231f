//! PX4's `sensor_combined` topic as `ulog2csv` (pyulog) writes it, `LOG_sensor_combined_0.csv`:
//! `timestamp` in µs since boot, `gyro_rad[0..2]` in rad/s, `accelerometer_m_s2[0..2]` in
//! m/s² (the uORB message `SensorCombined`), beside `gyro_integral_dt`,
//! `accelerometer_timestamp_relative` and clipping counters, which are ignored. The
//! accelerometer's own time is `timestamp + accelerometer_timestamp_relative`; the two are
//! read as one sample at `timestamp`, as PX4's estimator pairs them.

use super::text::{Split, TextLayout};
use super::{AccelUnit, Format, GyroUnit, TimeUnit};

/// The seven columns, in the order t, accel, gyro.
pub const PX4_COLUMNS: [&str; 7] = [
    "timestamp",
    "accelerometer_m_s2[0]",
    "accelerometer_m_s2[1]",
    "accelerometer_m_s2[2]",
    "gyro_rad[0]",
    "gyro_rad[1]",
    "gyro_rad[2]",
];

pub(crate) fn recognise(names: &[&str]) -> Option<TextLayout> {
    let indices = super::text::find_columns(names, &PX4_COLUMNS)?;
    let mut layout = TextLayout::from_indices(
        Format::Px4,
        Split::Comma,
        names,
        indices,
        (AccelUnit::Mps2, GyroUnit::Rad),
    );
    layout.time_unit = TimeUnit::Us;
    Some(layout)
}

#[cfg(test)]
mod tests {
    use super::super::{Format, IngestOptions, SampleReader};

    /// The header `ulog2csv` writes for `sensor_combined` (PX4 v1.14 and later).
    const HEADER: &str = "timestamp,gyro_rad[0],gyro_rad[1],gyro_rad[2],gyro_integral_dt,\
        accelerometer_timestamp_relative,accelerometer_m_s2[0],accelerometer_m_s2[1],\
        accelerometer_m_s2[2],accelerometer_integral_dt,accelerometer_clipping,gyro_clipping,\
        accel_calibration_count,gyro_calibration_count\n";

    #[test]
    fn microseconds_since_boot_and_si_units() {
        let mut input = HEADER.to_string();
        // 250 Hz, as the flight controller logs it, from 12.5 s after boot.
        for i in 0..60u64 {
            let t = 12_500_000 + 4_000 * i;
            input.push_str(&format!(
                "{t},0.0012,-0.0021,0.0004,4000,0,0.12,-0.31,-9.79,4000,0,0,1,1\n"
            ));
        }
        let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        assert_eq!(r.format(), Format::Px4);
        let s: Vec<_> = r.by_ref().collect::<Result<_, _>>().unwrap();
        assert_eq!(s.len(), 60);
        assert_eq!(s[0].t, 12.5);
        assert!((s[59].t - s[0].t - 59.0 * 0.004).abs() < 1e-9);
        assert_eq!(s[0].accel.z, -9.79);
        assert_eq!(s[0].gyro.y, -0.0021);
    }

    /// PX4 documents rad/s: a still gyro reading 0.3 rad/s (a bias no gyro has in rad/s,
    /// typical in °/s) is read as the file states, not guessed over; the same numbers in
    /// canonical CSV, which states no unit, are refused naming the option.
    #[test]
    fn a_stated_gyro_unit_is_not_guessed_over() {
        let rows = |i: u64| {
            (
                i,
                [0.12, -0.31, -9.79],
                [0.2 + 0.0001 * (i % 3) as f64, -0.2, 0.1],
            )
        };
        let mut px4 = HEADER.to_string();
        let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
        for i in 0..80u64 {
            let (i, a, g) = rows(i);
            let t = 12_500_000 + 4_000 * i;
            px4.push_str(&format!(
                "{t},{},{},{},4000,0,{},{},{},4000,0,0,1,1\n",
                g[0], g[1], g[2], a[0], a[1], a[2]
            ));
            csv.push_str(&format!(
                "{},{},{},{},{},{},{}\n",
                t as f64 * 1e-6,
                a[0],
                a[1],
                a[2],
                g[0],
                g[1],
                g[2]
            ));
        }
        let opts = IngestOptions::default();
        let s: Vec<_> = SampleReader::new(px4.as_bytes(), &opts)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(s.len(), 80);
        assert_eq!(s[0].gyro.x, 0.2);
        let e = SampleReader::new(csv.as_bytes(), &opts)
            .unwrap()
            .collect::<Result<Vec<_>, _>>()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("never drops below 0.30 rad/s") && e.contains("--gyro-unit deg"),
            "{e}"
        );
    }
}
