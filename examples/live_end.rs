//! The job at a live walk's end, for a process timer to measure (`scripts/live-end.sh`):
//!
//! - `live_end store DB` stores an hour of a simulated 200 Hz walk (720,000 samples) as a
//!   live walk's batches of 20 in a new SQLite database `DB`, and ends the walk (its job is
//!   queued);
//! - `live_end job DB ID direct` runs that walk's (`ID`, which `store` prints) job as the
//!   service does now: the stored batches straight into the reader and the filter;
//! - `live_end job DB ID csv` runs it as the service did before: the batches written out as the
//!   walk's CSV (the code it used, copied below), then that text parsed by the reader.
//!
//! A job prints its wall time, the process's peak resident memory (`VmHWM`) and a digest of
//! its results (the two ways must agree); the results are not stored, so that runs may
//! alternate on one database.

use pednav::jobs::run;
use pednav::nav::sim::{SimConfig, Simulator};
use pednav::store::{Location, NewBatch, NewLive, Node, Store, Upload};
use std::time::Instant;

/// An hour at 200 Hz, in batches of 20 (what a device sends 10 times a second).
const SAMPLES: usize = 720_000;
const BATCH: usize = 20;
/// Batches in one group commit, as the service's writer takes them at most.
const GROUP: usize = 512;
/// The live lease the example walk is created with: longer than the whole run, so that it never
/// lapses in between.
const LEASE: std::time::Duration = std::time::Duration::from_secs(3600);

#[tokio::main(flavor = "current_thread")]
async fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "live_end store DB | live_end job DB ID direct|csv";
    let (mode, db) = match (args.get(1), args.get(2)) {
        (Some(m), Some(db)) => (m.as_str(), std::path::PathBuf::from(db)),
        _ => panic!("{usage}"),
    };
    match mode {
        "store" => store(&db).await,
        "job" => match (args.get(3), args.get(4)) {
            (Some(id), Some(how)) => job(&db, id, how).await,
            _ => panic!("{usage}"),
        },
        _ => panic!("{usage}"),
    }
}

async fn store(db: &std::path::Path) {
    let store = Store::open(Location::Sqlite(db.to_path_buf()))
        .await
        .expect("a new database");
    let (key, _) = store.create_key("bench").await.expect("a key");
    let mut settings = pednav::settings::Settings {
        latitude_deg: 52.94,
        ..Default::default()
    };
    settings.ingest.format = pednav::ingest::Format::Csv;
    let row = store
        .create_live(NewLive {
            owner_key_id: key.id,
            name: Some("an hour".into()),
            device: None,
            settings: serde_json::to_string(&settings).expect("settings"),
            params: "{}".into(),
            latitude_deg: 52.94,
            longitude_deg: 0.0,
            height_m: 50.0,
            holder: Node {
                id: "bench".into(),
                url: "http://127.0.0.1:0".into(),
            },
            lease: LEASE,
        })
        .await
        .expect("a live walk");
    let sim = Simulator::new(SimConfig {
        rounds: 1000,
        ..Default::default()
    })
    .expect("the simulation");
    let rows: Vec<[f64; 7]> = sim
        .take(SAMPLES)
        .map(|s| {
            let (a, g) = (s.imu.accel, s.imu.gyro);
            [s.imu.t, a.x, a.y, a.z, g.x, g.y, g.z]
        })
        .collect();
    let mut sink = store.batch_sink().await.expect("the writer's connection");
    let batches: Vec<NewBatch> = rows
        .chunks(BATCH)
        .zip(1..)
        .map(|(c, seq)| NewBatch {
            session_id: row.id.clone(),
            seq,
            samples: pednav::store::encode_batch(c),
            // The walk's first holder: `create_live` gives it epoch 1.
            epoch: 1,
        })
        .collect();
    for group in batches.chunks(GROUP) {
        for r in sink.append(group).await {
            r.expect("stored");
        }
    }
    store.end_live(&row.id, 1).await.expect("ended");
    println!("{}", row.id);
}

async fn job(db: &std::path::Path, id: &str, how: &str) {
    let store = Store::open(Location::Sqlite(db.to_path_buf()))
        .await
        .expect("the database");
    let how = how.to_string();
    let started = Instant::now();
    let settings = store.session_settings(id).await.expect("settings");
    let Upload::Live(batches) = store.upload(id).await.expect("the upload") else {
        panic!("{id} is not a live walk");
    };
    let out = tokio::task::spawn_blocking(move || match how.as_str() {
        "direct" => run::run_live(batches, &settings),
        "csv" => run::run(&csv(batches), None, &settings, u64::MAX),
        _ => panic!("direct or csv"),
    })
    .await
    .expect("the job's thread")
    .expect("the job");
    let secs = started.elapsed().as_secs_f64();
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let peak = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .map_or("?".into(), |v| v.trim().to_string());
    // FNV-1a over what the job stores: equal digests, equal results.
    let mut digest: u64 = 0xcbf2_9ce4_8422_2325;
    for b in [
        out.metrics.as_bytes(),
        &out.points,
        out.footfalls.as_bytes(),
        out.biases.as_bytes(),
    ]
    .concat()
    {
        digest = (digest ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    let metrics: serde_json::Value = serde_json::from_str(&out.metrics).expect("metrics");
    println!(
        "{} {secs:.3} s, peak {peak}, {} samples, {} steps, results {digest:016x}",
        std::env::args().nth(4).unwrap_or_default(),
        metrics["samples"],
        metrics["steps"]
    );
}

/// The walk's CSV as `store::live::csv` made it at the walk's end before this (on the
/// blocking pool there, on the job's thread here).
fn csv(batches: Vec<(i64, Vec<u8>)>) -> Vec<u8> {
    use std::fmt::Write;
    let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
    for (_, blob) in batches {
        for r in pednav::store::decode_batch(&blob) {
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{}",
                r[0], r[1], r[2], r[3], r[4], r[5], r[6]
            );
        }
    }
    csv.into_bytes()
}
