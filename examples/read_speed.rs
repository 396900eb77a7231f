//! Reading speed per layout, for a process timer to measure (`scripts/read-speed.sh`):
//!
//! - `read_speed write DIR` writes one hour of a 200 Hz walk (720,000 samples) in every text
//!   layout pednav reads, as `DIR/LAYOUT.txt`, and as a Sensor Logger export's zip;
//! - `read_speed read FILE [columns]` reads FILE through the checks and prints the sample
//!   count (`columns`: the declared layout `write` used).
//!
//! The samples are a still start and then a sway of a few rad/s: what the reader and its
//! checks see in a walk, without the filter's cost.

use pednav::ingest::{ColumnMap, Delimiter, G, IngestOptions, SampleReader, TimeUnit};
use std::io::{BufWriter, Write};

const SAMPLES: u64 = 720_000;
const PERIOD_US: u64 = 5_000;

fn sample(i: u64) -> (u64, [f64; 3], [f64; 3]) {
    let t = 1_000_000 + i * PERIOD_US;
    let x = i as f64;
    let k = if i < 400 { 0.0 } else { 1.0 };
    let a = [
        0.013 * (x * 0.37).sin() + k * (x * 0.031).sin(),
        0.011 * (x * 0.53).cos() + k * 0.5 * (x * 0.029).cos(),
        9.81 + 0.012 * (x * 0.71).sin(),
    ];
    let w = [
        0.003 * (x * 0.41).cos() + k * 3.0 * (x * 0.031).sin(),
        0.002 * (x * 0.67).sin() + k * (x * 0.027).cos(),
        0.002 * (x * 0.83).cos(),
    ];
    (t, a, w)
}

fn write(dir: &std::path::Path) -> std::io::Result<()> {
    let node = "inertial-6253.76535";
    let id = "Shimmer_8A7B";
    let layouts: [(&str, String); 9] = [
        ("csv", "t,ax,ay,az,gx,gy,gz\n".into()),
        (
            "xio",
            "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),\
             Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\n"
                .into(),
        ),
        (
            "pyshoe",
            "t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps\n".into(),
        ),
        (
            "sensorconnect",
            format!(
                "Time,{node}:scaledAccelX,{node}:scaledAccelY,{node}:scaledAccelZ,\
                 {node}:scaledGyroX,{node}:scaledGyroY,{node}:scaledGyroZ\n"
            ),
        ),
        (
            "px4",
            "timestamp,gyro_rad[0],gyro_rad[1],gyro_rad[2],accelerometer_m_s2[0],\
             accelerometer_m_s2[1],accelerometer_m_s2[2]\n"
                .into(),
        ),
        (
            "movella",
            "sep=,\nDeviceTag:,DOT 1\nPacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n"
                .into(),
        ),
        (
            "xsens",
            "// General information:\n//  MT Manager version: 2022.2.0\n// Update Rate: 200.0Hz\n\
             PacketCounter\tSampleTimeFine\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y\tGyr_Z\n"
                .into(),
        ),
        (
            "shimmer",
            format!(
                "\"sep=;\"\n{id}_Timestamp_Unix_CAL;{id}_Accel_LN_X_CAL;{id}_Accel_LN_Y_CAL;\
                 {id}_Accel_LN_Z_CAL;{id}_Gyro_X_CAL;{id}_Gyro_Y_CAL;{id}_Gyro_Z_CAL;\n\
                 CAL;CAL;CAL;CAL;CAL;CAL;CAL;\nms;m/(s^2);m/(s^2);m/(s^2);deg/s;deg/s;deg/s;\n"
            ),
        ),
        ("columns", "T_MS;ACC_X;ACC_Y;ACC_Z;GYR_X;GYR_Y;GYR_Z\n".into()),
    ];
    for (name, header) in layouts {
        let mut f = BufWriter::new(std::fs::File::create(dir.join(format!("{name}.txt")))?);
        f.write_all(header.as_bytes())?;
        for i in 0..SAMPLES {
            let (t_us, a, w) = sample(i);
            let t = t_us as f64 * 1e-6;
            let d = w.map(f64::to_degrees);
            let g = a.map(|v| v / G);
            match name {
                "csv" | "pyshoe" => writeln!(
                    f,
                    "{t},{},{},{},{},{},{}",
                    a[0], a[1], a[2], w[0], w[1], w[2]
                )?,
                "xio" => writeln!(
                    f,
                    "{t},{},{},{},{},{},{}",
                    d[0], d[1], d[2], g[0], g[1], g[2]
                )?,
                "sensorconnect" => writeln!(
                    f,
                    "{t},{},{},{},{},{},{}",
                    g[0], g[1], g[2], w[0], w[1], w[2]
                )?,
                "px4" => writeln!(
                    f,
                    "{t_us},{},{},{},{},{},{}",
                    w[0], w[1], w[2], a[0], a[1], a[2]
                )?,
                "movella" => writeln!(
                    f,
                    "{i},{t_us},{},{},{},{},{},{}",
                    a[0], a[1], a[2], d[0], d[1], d[2]
                )?,
                "xsens" => writeln!(
                    f,
                    "{i}\t{}\t{}\t{}\t{}\t{}\t{}\t{}",
                    t_us / 100,
                    a[0],
                    a[1],
                    a[2],
                    w[0],
                    w[1],
                    w[2]
                )?,
                "shimmer" => writeln!(
                    f,
                    "{};{};{};{};{};{};{};",
                    t_us as f64 / 1e3,
                    a[0],
                    a[1],
                    a[2],
                    d[0],
                    d[1],
                    d[2]
                )?,
                _ => writeln!(
                    f,
                    "{};{};{};{};{};{};{}",
                    t_us as f64 / 1e3,
                    a[0],
                    a[1],
                    a[2],
                    w[0],
                    w[1],
                    w[2]
                )?,
            }
        }
        f.flush()?;
    }
    Ok(())
}

/// The same hour as a Sensor Logger export's zip (`sensorlogger.txt`: a zip is told by its
/// first bytes): `TotalAcceleration.csv` and `Gyroscope.csv`, `time` in ns, `z,y,x`,
/// deflated, read through the merge of the two streams.
fn sensor_logger(dir: &std::path::Path) -> Result<(), Box<dyn std::error::Error>> {
    let f = BufWriter::new(std::fs::File::create(dir.join("sensorlogger.txt"))?);
    let mut zip = zip::ZipWriter::new(f);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    for (name, gyro) in [("TotalAcceleration.csv", false), ("Gyroscope.csv", true)] {
        zip.start_file(name, opts)?;
        let mut text = String::from("time,seconds_elapsed,z,y,x\n");
        for i in 0..SAMPLES {
            let (t_us, a, w) = sample(i);
            let v = if gyro { w } else { a };
            let elapsed = (t_us - 1_000_000) as f64 * 1e-6;
            text.push_str(&format!(
                "{}000,{elapsed},{},{},{}\n",
                t_us, v[2], v[1], v[0]
            ));
        }
        zip.write_all(text.as_bytes())?;
    }
    zip.finish()?.flush()?;
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["write", dir] => {
            write(std::path::Path::new(dir))?;
            sensor_logger(std::path::Path::new(dir))?;
        }
        ["read", file, ref rest @ ..] => {
            let mut opts = IngestOptions::default();
            if rest == ["columns"] {
                let map: ColumnMap =
                    "t=T_MS,ax=ACC_X,ay=ACC_Y,az=ACC_Z,gx=GYR_X,gy=GYR_Y,gz=GYR_Z".parse()?;
                opts.columns = Some(map);
                opts.delimiter = Some(Delimiter(b';'));
                opts.time_unit = Some(TimeUnit::Ms);
            }
            let input = std::io::BufReader::new(std::fs::File::open(file)?);
            let mut n = 0u64;
            for s in SampleReader::new(input, &opts)? {
                s?;
                n += 1;
            }
            println!("{n}");
        }
        _ => return Err("usage: read_speed write DIR | read_speed read FILE [columns]".into()),
    }
    Ok(())
}
