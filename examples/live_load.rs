//! Load on the live endpoint: N devices stream at once, each at a sample rate in batches, in
//! real time, for a while; every batch's time from sending to its ack is measured. Prints one
//! line of figures. `scripts/live-load.sh` starts the server and runs this for several N.
//!
//! cargo run --release --example live_load -- URL KEY WALK.csv DEVICES SECONDS [RATE_HZ BATCH]

use futures_util::{SinkExt, StreamExt};
use pednav::ingest::{IngestOptions, SampleReader};
use serde_json::{Value, json};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::Mutex;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

#[tokio::main]
async fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 6 {
        eprintln!("usage: live_load URL KEY WALK.csv DEVICES SECONDS [RATE_HZ BATCH]");
        std::process::exit(2);
    }
    let (url, key, walk) = (args[1].clone(), args[2].clone(), args[3].clone());
    let devices: usize = args[4].parse().expect("DEVICES");
    let seconds: f64 = args[5].parse().expect("SECONDS");
    let rate: f64 = args.get(6).map_or(200.0, |a| a.parse().expect("RATE_HZ"));
    let batch: usize = args.get(7).map_or(20, |a| a.parse().expect("BATCH"));
    let bytes = std::fs::read(&walk).expect("the walk");
    let rows: Arc<Vec<[f64; 7]>> = Arc::new(
        SampleReader::new(&bytes[..], &IngestOptions::default())
            .expect("reader")
            .map(|s| {
                let s = s.expect("sample");
                [
                    s.t, s.accel.x, s.accel.y, s.accel.z, s.gyro.x, s.gyro.y, s.gyro.z,
                ]
            })
            .collect(),
    );
    let period = Duration::from_secs_f64(batch as f64 / rate);
    let batches = ((seconds * rate) as usize / batch).min(rows.len() / batch);
    let latencies = Arc::new(Mutex::new(Vec::<f64>::new()));
    let failures = Arc::new(Mutex::new(Vec::<String>::new()));
    let started = Instant::now();
    let mut tasks = Vec::new();
    for d in 0..devices {
        let (url, key, rows) = (url.clone(), key.clone(), rows.clone());
        let (latencies, failures) = (latencies.clone(), failures.clone());
        tasks.push(tokio::spawn(async move {
            // Spread the devices' batch times over one period.
            tokio::time::sleep(period.mul_f64(d as f64 / devices as f64)).await;
            if let Err(e) = device(&url, &key, &rows, batches, batch, period, &latencies).await {
                failures.lock().await.push(format!("device {d}: {e}"));
            }
        }));
    }
    for t in tasks {
        let _ = t.await;
    }
    let wall = started.elapsed().as_secs_f64();
    let mut l = latencies.lock().await.clone();
    l.sort_by(f64::total_cmp);
    let q = |p: f64| {
        l.get(((l.len() as f64 * p) as usize).min(l.len().saturating_sub(1)))
            .copied()
            .unwrap_or(f64::NAN)
    };
    let f = failures.lock().await;
    println!(
        "devices {devices}: {} of {} batches acknowledged in {wall:.1} s; ack latency p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; {} devices failed{}",
        l.len(),
        devices * batches,
        q(0.5) * 1e3,
        q(0.99) * 1e3,
        l.last().copied().unwrap_or(f64::NAN) * 1e3,
        f.len(),
        f.first()
            .map(|e| format!(" (first: {e})"))
            .unwrap_or_default()
    );
}

async fn device(
    url: &str,
    key: &str,
    rows: &[[f64; 7]],
    batches: usize,
    batch: usize,
    period: Duration,
    latencies: &Mutex<Vec<f64>>,
) -> Result<(), String> {
    let mut req = format!("{url}/v1/live")
        .into_client_request()
        .map_err(|e| e.to_string())?;
    req.headers_mut()
        .insert("sec-websocket-protocol", "pednav.v1".parse().unwrap());
    req.headers_mut()
        .insert("authorization", format!("Bearer {key}").parse().unwrap());
    let (ws, _) = tokio_tungstenite::connect_async(req)
        .await
        .map_err(|e| e.to_string())?;
    let (mut tx, mut rx) = ws.split();
    tx.send(Message::Text(
        json!({"type": "start", "settings": {"accel_unit": "mps2", "gyro_unit": "rad"}})
            .to_string()
            .into(),
    ))
    .await
    .map_err(|e| e.to_string())?;
    let sent: Arc<Mutex<Vec<Option<Instant>>>> = Arc::new(Mutex::new(vec![None; batches + 1]));
    let sent_r = sent.clone();
    let reader = tokio::spawn(async move {
        let mut acks = Vec::new();
        while let Some(Ok(msg)) = rx.next().await {
            let Message::Text(t) = msg else { continue };
            let v: Value = serde_json::from_str(&t).map_err(|e| e.to_string())?;
            match v["type"].as_str() {
                Some("ack") => {
                    let seq = v["seq"].as_u64().unwrap_or(0) as usize;
                    if let Some(Some(at)) = sent_r.lock().await.get(seq) {
                        acks.push(at.elapsed().as_secs_f64());
                    }
                }
                Some("ended") => return Ok(acks),
                Some("error") => return Err(format!("error: {}", v["detail"])),
                _ => {}
            }
        }
        Err("connection ended".to_string())
    });
    let mut tick = tokio::time::interval(period);
    for b in 0..batches {
        tick.tick().await;
        let chunk = &rows[b * batch..(b + 1) * batch];
        let msg = json!({"type": "samples", "seq": b + 1, "samples": chunk}).to_string();
        sent.lock().await[b + 1] = Some(Instant::now());
        tx.send(Message::Text(msg.into()))
            .await
            .map_err(|e| e.to_string())?;
    }
    tx.send(Message::Text(json!({"type": "end"}).to_string().into()))
        .await
        .map_err(|e| e.to_string())?;
    let acks = reader.await.map_err(|e| e.to_string())??;
    if acks.len() != batches {
        return Err(format!("{} of {batches} acknowledged", acks.len()));
    }
    latencies.lock().await.extend(acks);
    Ok(())
}
