//! The WAL stays bounded under a steady live load and shrinks once the load stops.

use super::{WAIT, recv, send, ws};
use crate::common::Server;
use futures_util::SinkExt;
use serde_json::json;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

const DEVICES: usize = 4;
/// Samples a batch: the protocol's largest (10 s at 200 Hz), 112 KB stored.
const BATCH: usize = 2000;
/// Batches each device sends, paced to `RATE` in all: 48 MB of batches, which on main all
/// stayed in the WAL.
const BATCHES: usize = 108;
/// Batches a second from all devices together (about 4 MB/s, the README's 200 devices).
const RATE: f64 = 36.0;
/// The WAL at most under the load: the 8 MiB it is started over at, plus what flows in
/// between two checkpoints (a second) with room for a slow machine.
const BOUND: u64 = 32 << 20;
/// The WAL at most once the load has stopped.
const AFTER: u64 = 1 << 20;

fn wal_size(server: &Server) -> u64 {
    let mut wal = server.db.clone().into_os_string();
    wal.push("-wal");
    std::fs::metadata(wal).map_or(0, |m| m.len())
}

/// A binary batch (`protocol::binary_batch`): seq, then stationary samples at 200 Hz.
fn frame(seq: i64, first: usize) -> Vec<u8> {
    let mut out = seq.to_le_bytes().to_vec();
    for i in first..first + BATCH {
        for v in [i as f64 / 200.0, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_wal_stays_bounded_under_live_load_and_shrinks_after() {
    let server = Server::start().await;
    let key = server.key("alice");
    let started = Instant::now();
    let mut tasks = tokio::task::JoinSet::new();
    for _ in 0..DEVICES {
        let mut dev = ws(&server, "/v1/live", Some(&key)).await;
        send(
            &mut dev,
            json!({"type": "start", "settings": {"latitude_deg": 51.5, "accel_unit": "mps2",
                   "gyro_unit": "rad"}}),
        )
        .await;
        assert_eq!(
            recv(&mut dev, WAIT).await.expect("started")["type"],
            "started"
        );
        tasks.spawn(async move {
            let every = Duration::from_secs_f64(DEVICES as f64 / RATE);
            for b in 0..BATCHES {
                tokio::time::sleep_until((started + every * b as u32).into()).await;
                dev.send(Message::Binary(frame(b as i64 + 1, b * BATCH).into()))
                    .await
                    .expect("send");
                loop {
                    let msg = recv(&mut dev, WAIT).await.expect("the walk went on");
                    if msg["type"] == "ack" {
                        break;
                    }
                }
            }
            send(&mut dev, json!({"type": "end"})).await;
        });
    }
    let mut peak = 0;
    let load = async {
        while let Some(r) = tasks.join_next().await {
            r.expect("device");
        }
    };
    let mut load = std::pin::pin!(load);
    loop {
        tokio::select! {
            () = &mut load => break,
            () = tokio::time::sleep(Duration::from_millis(100)) => {
                peak = peak.max(wal_size(&server));
            }
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the load took too long"
        );
    }
    assert!(peak <= BOUND, "the WAL grew to {peak} bytes under the load");
    let stopped = Instant::now();
    while wal_size(&server) > AFTER {
        assert!(
            stopped.elapsed() < Duration::from_secs(10),
            "the WAL is {} bytes 10 s after the load",
            wal_size(&server)
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    eprintln!(
        "WAL peak {:.1} MB under {:.0} batches/s, {} bytes {:.1} s after",
        peak as f64 / 1e6,
        RATE,
        wal_size(&server),
        stopped.elapsed().as_secs_f64()
    );
    server.stop().await;
}
