//! One walk, any layout: the same samples written in every text layout pednav reads (each in
//! its own units, time base and delimiter) read back as the same samples, within what the
//! layout's units and number text keep.

use pednav::ingest::{ColumnMap, Delimiter, Format, G, IngestOptions, SampleReader, TimeUnit};
use pednav::nav::ImuSample;
use proptest::prelude::*;

/// Relative error a unit conversion and back leaves (g, °/s: a multiply and a divide, each
/// rounded to within half an ulp, with the shortest decimal text in between).
const UNIT_ROUND_TRIP: f64 = 1e-14;

/// Half a tick of Xsens's 10 kHz `SampleTimeFine`: the time the layout keeps.
const XSENS_HALF_TICK_S: f64 = 0.5e-4;

/// Samples on a whole-microsecond grid (every layout's time base holds them exactly), starting
/// still and then moving, at a plausible rate.
fn walk() -> impl Strategy<Value = Vec<ImuSample>> {
    (
        100u32..=400,
        proptest::collection::vec(
            (
                prop::array::uniform3(-0.3f64..0.3),
                prop::array::uniform3(-0.02f64..0.02),
            ),
            60..120,
        ),
    )
        .prop_map(|(hz, noise)| {
            let period_us = 1_000_000 / u64::from(hz);
            noise
                .iter()
                .enumerate()
                .map(|(i, (a, w))| {
                    let t = (1_000_000 + i as u64 * period_us) as f64 * 1e-6;
                    // Still for the checks' window, then swinging.
                    let k = if i < 55 { 0.0 } else { 100.0 };
                    ImuSample::new(
                        t,
                        [a[0] * 0.01, a[1] * 0.01, 9.81 + a[2] * 0.01],
                        [w[0] * (1.0 + k), w[1] * (1.0 + k), w[2] * (1.0 + k)],
                    )
                })
                .collect()
        })
}

fn us(t: f64) -> u64 {
    (t * 1e6).round() as u64
}

/// The walk in each layout, with the options that read it.
fn layouts(s: &[ImuSample]) -> Vec<(&'static str, String, IngestOptions)> {
    let deg = |w: f64| w.to_degrees();
    let mut out = Vec::new();
    let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
    let mut xio = String::from(
        "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),\
         Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\n",
    );
    let mut pyshoe =
        String::from("t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps,gt_x_m,gt_y_m\n");
    let node = "inertial-6253.76535";
    let mut sc = format!(
        "Time,{node}:scaledAccelX,{node}:scaledAccelY,{node}:scaledAccelZ,{node}:scaledGyroX,\
         {node}:scaledGyroY,{node}:scaledGyroZ,{node}:roll\n"
    );
    let mut px4 = String::from(
        "timestamp,gyro_rad[0],gyro_rad[1],gyro_rad[2],gyro_integral_dt,\
         accelerometer_timestamp_relative,accelerometer_m_s2[0],accelerometer_m_s2[1],\
         accelerometer_m_s2[2],accelerometer_integral_dt,accelerometer_clipping,gyro_clipping,\
         accel_calibration_count,gyro_calibration_count\n",
    );
    let mut dot = String::from(
        "sep=,\nDeviceTag:,DOT 1\nOutputRate:,120Hz\n\
         PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,\n",
    );
    // MT Manager, tab-separated, with NaN in a column it does not fill (UTC time) and in
    // the packets before the first sample.
    let mut xsens = String::from(
        "// General information:\n//  MT Manager version: 2022.2.0\n// Device settings:\n\
         //  Filter Profile: human(46.1)\n// Update Rate: 100.0Hz\n\
         PacketCounter\tSampleTimeFine\tUTC_Year\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y\tGyr_Z\n\
         0\t\tNaN\tNaN\tNaN\tNaN\tNaN\tNaN\tNaN\n",
    );
    let id = "Shimmer_8A7B";
    let mut shimmer = format!(
        "\"sep=;\"\n{id}_Timestamp_Unix_CAL;{id}_Accel_LN_X_CAL;{id}_Accel_LN_Y_CAL;\
         {id}_Accel_LN_Z_CAL;{id}_Battery_CAL;{id}_Gyro_X_CAL;{id}_Gyro_Y_CAL;{id}_Gyro_Z_CAL;\n\
         CAL;CAL;CAL;CAL;CAL;CAL;CAL;CAL;\nms;m/(s^2);m/(s^2);m/(s^2);mV;deg/s;deg/s;deg/s;\n"
    );
    let mut declared =
        String::from("exported by a logger\nGYR_Z;ACC_X;T_MS;ACC_Y;ACC_Z;GYR_X;GYR_Y\n");
    for (i, x) in s.iter().enumerate() {
        let (a, w) = (x.accel, x.gyro);
        csv.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            x.t, a.x, a.y, a.z, w.x, w.y, w.z
        ));
        xio.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            x.t,
            deg(w.x),
            deg(w.y),
            deg(w.z),
            a.x / G,
            a.y / G,
            a.z / G
        ));
        pyshoe.push_str(&format!(
            "{},{},{},{},{},{},{},0.1,0.2\n",
            x.t, a.x, a.y, a.z, w.x, w.y, w.z
        ));
        sc.push_str(&format!(
            "{},{},{},{},{},{},{},0.5\n",
            x.t,
            a.x / G,
            a.y / G,
            a.z / G,
            w.x,
            w.y,
            w.z
        ));
        px4.push_str(&format!(
            "{},{},{},{},4000,0,{},{},{},4000,0,0,1,1\n",
            us(x.t),
            w.x,
            w.y,
            w.z,
            a.x,
            a.y,
            a.z
        ));
        dot.push_str(&format!(
            "{i},{},{},{},{},{},{},{},\n",
            us(x.t),
            a.x,
            a.y,
            a.z,
            deg(w.x),
            deg(w.y),
            deg(w.z)
        ));
        xsens.push_str(&format!(
            "{}\t{}\tNaN\t{}\t{}\t{}\t{}\t{}\t{}\n",
            i + 1,
            (us(x.t) as f64 / 100.0).round(),
            a.x,
            a.y,
            a.z,
            w.x,
            w.y,
            w.z
        ));
        shimmer.push_str(&format!(
            "{};{};{};{};3712.5;{};{};{};\n",
            us(x.t) as f64 / 1e3,
            a.x,
            a.y,
            a.z,
            deg(w.x),
            deg(w.y),
            deg(w.z)
        ));
        declared.push_str(&format!(
            "{};{};{};{};{};{};{}\n",
            w.z,
            a.x,
            us(x.t) as f64 / 1e3,
            a.y,
            a.z,
            w.x,
            w.y
        ));
    }
    let auto = IngestOptions::default();
    out.push(("csv", csv, auto.clone()));
    out.push(("xio", xio, auto.clone()));
    out.push(("pyshoe", pyshoe, auto.clone()));
    out.push(("sensorconnect", sc, auto.clone()));
    out.push(("px4", px4, auto.clone()));
    out.push(("movella", dot, auto.clone()));
    out.push(("xsens", xsens, auto.clone()));
    out.push(("shimmer", shimmer, auto.clone()));
    let map: ColumnMap = "t=T_MS,ax=ACC_X,ay=ACC_Y,az=ACC_Z,gx=GYR_X,gy=GYR_Y,gz=GYR_Z"
        .parse()
        .unwrap();
    let opts = IngestOptions {
        columns: Some(map),
        delimiter: Some(Delimiter(b';')),
        skip_rows: 1,
        time_unit: Some(TimeUnit::Ms),
        ..auto
    };
    out.push(("columns", declared, opts));
    out
}

fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= UNIT_ROUND_TRIP * scale.max(a.abs())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn every_layout_gives_the_same_samples_back(samples in walk()) {
        for (name, text, opts) in layouts(&samples) {
            let mut r = SampleReader::new(text.as_bytes(), &opts)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let want = if name == "columns" { Format::Columns } else { name.parse().unwrap() };
            prop_assert_eq!(r.format(), want);
            let got: Vec<ImuSample> = r
                .by_ref()
                .collect::<Result<_, _>>()
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            prop_assert_eq!(got.len(), samples.len(), "{}", name);
            for (g, s) in got.iter().zip(&samples) {
                // Times in µs or ms are exact on the µs grid, up to the scaling's rounding.
                if name == "xsens" {
                    prop_assert!((g.t - s.t).abs() <= XSENS_HALF_TICK_S + 1e-12, "{}: t {} vs {}", name, g.t, s.t);
                } else {
                    prop_assert!(close(g.t, s.t, 1.0), "{}: t {} vs {}", name, g.t, s.t);
                }
                for k in 0..3 {
                    prop_assert!(close(g.accel[k], s.accel[k], G), "{}: accel {:?} vs {:?}", name, g.accel, s.accel);
                    prop_assert!(close(g.gyro[k], s.gyro[k], 1.0), "{}: gyro {:?} vs {:?}", name, g.gyro, s.gyro);
                }
            }
        }
    }
}
