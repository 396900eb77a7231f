//! Load on the live endpoint: N devices stream at once, each at a sample rate in batches, in
//! real time, for a while; every batch's time from sending to its ack is measured. Prints one
//! line of figures. `scripts/live-load.sh` starts the server and runs this for several N.
//!
//! cargo run --release --example live_load -- URL KEY WALK.csv DEVICES SECONDS [RATE_HZ BATCH]
//!
//! `live_load --null-server ADDR [SYNC_FILE]` serves a null endpoint instead: it speaks the
//! protocol and parses each batch as the server does, but runs nothing and acks at once. The
//! same load against it measures the floor that this machine, the loopback, WebSocket and
//! JSON set, without the service: what the service adds is the difference. With SYNC_FILE it
//! appends each batch there and acks once an `fdatasync` has covered it (group commit, one
//! thread), as the service's durable acks must: the floor that this disk adds.

use futures_util::{SinkExt, StreamExt};
use pednav::ingest::{IngestOptions, SampleReader};
use pednav::live::protocol::READ_BUFFER;
use serde_json::json;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::Mutex;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;

#[tokio::main]
async fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--null-server") {
        let addr = args.get(2).expect("--null-server ADDR");
        return null_server(addr, args.get(3).map(std::path::PathBuf::from)).await;
    }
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
    // (sent at, from the start; time to the ack; device) of every acknowledged batch.
    let latencies = Arc::new(Mutex::new(Vec::<(f64, f64, usize)>::new()));
    let failures = Arc::new(Mutex::new(Vec::<String>::new()));
    // Sample time → the batch it goes in (its seq), to time each position from its batch.
    let seq_of: Arc<SeqOf> = Arc::new(
        rows.iter()
            .enumerate()
            .map(|(i, r)| (r[0].to_bits(), i / batch + 1))
            .collect(),
    );
    // Time from sending a batch to receiving each position it gave.
    let lags = Arc::new(Mutex::new(Vec::<f64>::new()));
    let started = Instant::now();
    let started_unix = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let cpu0 = own_cpu_s();
    let mut tasks = Vec::new();
    for d in 0..devices {
        let (url, key, rows) = (url.clone(), key.clone(), rows.clone());
        let (latencies, failures) = (latencies.clone(), failures.clone());
        let (seq_of, lags) = (seq_of.clone(), lags.clone());
        tasks.push(tokio::spawn(async move {
            // Spread the devices' batch times over one period.
            tokio::time::sleep(period.mul_f64(d as f64 / devices as f64)).await;
            if let Err(e) = device(
                &url,
                &key,
                &rows,
                (batches, batch, period),
                (started, d),
                &latencies,
                (seq_of, lags),
            )
            .await
            {
                failures.lock().await.push(format!("device {d}: {e}"));
            }
        }));
    }
    for t in tasks {
        let _ = t.await;
    }
    let wall = started.elapsed().as_secs_f64();
    let generator_cpu = own_cpu_s().zip(cpu0).map(|(b, a)| (b - a) / wall);
    let all = latencies.lock().await.clone();
    // LIVE_LOAD_DUMP=FILE: every batch as `sent_s latency_ms device`, to see whether slow
    // acks come together (a stall) or alone.
    if let Ok(path) = std::env::var("LIVE_LOAD_DUMP") {
        let text: String = std::iter::once(format!("# started at {started_unix:.3} (Unix time)\n"))
            .chain(
                all.iter()
                    .map(|(at, l, d)| format!("{at:.4} {:.3} {d}\n", l * 1e3)),
            )
            .collect();
        std::fs::write(&path, text).expect("LIVE_LOAD_DUMP");
    }
    let mut l: Vec<f64> = all.iter().map(|a| a.1).collect();
    l.sort_by(f64::total_cmp);
    let q = |p: f64| {
        l.get(((l.len() as f64 * p) as usize).min(l.len().saturating_sub(1)))
            .copied()
            .unwrap_or(f64::NAN)
    };
    let f = failures.lock().await;
    let mut lag = lags.lock().await.clone();
    lag.sort_by(f64::total_cmp);
    let lq = |p: f64| {
        lag.get(((lag.len() as f64 * p) as usize).min(lag.len().saturating_sub(1)))
            .copied()
            .unwrap_or(f64::NAN)
    };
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
    println!(
        "  positions once aligned: {} timed; from sending their batch: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        lag.len(),
        lq(0.5) * 1e3,
        lq(0.99) * 1e3,
        lag.last().copied().unwrap_or(f64::NAN) * 1e3
    );
    if let Some(c) = generator_cpu {
        println!(
            "  load generator CPU: {:.0} % of one core (on the same cores)",
            c * 100.0
        );
    }
}

/// The CPU time this process has used so far, user and system, from `/proc/self/stat` (in
/// clock ticks of `CLK_TCK`, which the script passes; 100 on Linux unless set otherwise).
fn own_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The fields after the command's closing parenthesis: utime and stime are 14 and 15 of
    // the whole line, so 12 and 13 after it.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = std::env::var("CLK_TCK")
        .ok()
        .and_then(|t| t.parse().ok())
        .unwrap_or(100.0);
    let user: f64 = f.get(11)?.parse().ok()?;
    let system: f64 = f.get(12)?.parse().ok()?;
    Some((user + system) / ticks)
}

/// A sample's time (its bits) → the seq of the batch it goes in.
type SeqOf = std::collections::HashMap<u64, usize>;

/// What the server sends, as far as the generator reads it.
#[derive(serde::Deserialize)]
struct Reply {
    #[serde(rename = "type")]
    kind: String,
    seq: Option<u64>,
    t: Option<f64>,
    detail: Option<String>,
}

async fn device(
    url: &str,
    key: &str,
    rows: &[[f64; 7]],
    (batches, batch, period): (usize, usize, Duration),
    (t0, d): (Instant, usize),
    latencies: &Mutex<Vec<(f64, f64, usize)>>,
    (seq_of, lags): (Arc<SeqOf>, Arc<Mutex<Vec<f64>>>),
) -> Result<(), String> {
    let mut req = format!("{url}/v1/live")
        .into_client_request()
        .map_err(|e| e.to_string())?;
    req.headers_mut()
        .insert("sec-websocket-protocol", "pednav.v1".parse().unwrap());
    req.headers_mut()
        .insert("authorization", format!("Bearer {key}").parse().unwrap());
    let (ws, _) = tokio_tungstenite::connect_async_with_config(req, Some(ws_config()), true)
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
    // As a device must (it needs the session id to resume): stream once the walk is started.
    loop {
        match rx.next().await {
            Some(Ok(Message::Text(t))) if t.contains("\"started\"") => break,
            Some(Ok(Message::Text(t))) => return Err(format!("before started: {t}")),
            Some(Ok(_)) => {}
            other => return Err(format!("no started: {other:?}")),
        }
    }
    // When each batch went out. A plain mutex, held for a store or a load and never across
    // an await: the generator's own waits are not the server's latency.
    let sent: Arc<std::sync::Mutex<Vec<Option<Instant>>>> =
        Arc::new(std::sync::Mutex::new(vec![None; batches + 1]));
    let sent_r = sent.clone();
    let reader = tokio::spawn(async move {
        let (mut acks, mut lags) = (Vec::new(), Vec::new());
        // Until the standstill at the start has been used to align, the filter has not run:
        // the positions of the samples before then come all at once when it ends. Lags are
        // timed for the samples sent after the first position came.
        let mut aligned: Option<Instant> = None;
        while let Some(Ok(msg)) = rx.next().await {
            // Read the clock first, before any parsing.
            let now = Instant::now();
            // The server's close, with its code and reason: why a device failed.
            if let Message::Close(frame) = &msg {
                return Err(format!("closed by the server: {frame:?}"));
            }
            let Message::Text(t) = msg else { continue };
            let m: Reply = serde_json::from_str(&t).map_err(|e| e.to_string())?;
            let sent_at = |seq: usize| {
                sent_r
                    .lock()
                    .ok()
                    .and_then(|s| s.get(seq).copied().flatten())
            };
            match m.kind.as_str() {
                "ack" => {
                    if let Some(at) = m.seq.and_then(|s| sent_at(s as usize)) {
                        acks.push((
                            at.duration_since(t0).as_secs_f64(),
                            (now - at).as_secs_f64(),
                            d,
                        ));
                    }
                }
                "position" => {
                    let aligned_at = *aligned.get_or_insert(now);
                    if let Some(at) =
                        m.t.and_then(|t| seq_of.get(&t.to_bits()))
                            .and_then(|&seq| sent_at(seq))
                        && at > aligned_at
                    {
                        lags.push((now - at).as_secs_f64());
                    }
                }
                "ended" => return Ok((acks, lags)),
                "error" => return Err(format!("error: {}", m.detail.unwrap_or_default())),
                _ => {}
            }
        }
        Err("connection ended".to_string())
    });
    let binary = std::env::var("BINARY").is_ok_and(|v| v == "1");
    let mut tick = tokio::time::interval(period);
    for b in 0..batches {
        tick.tick().await;
        let chunk = &rows[b * batch..(b + 1) * batch];
        // BINARY=1: the binary frame form of the same batch.
        let msg = if binary {
            let mut f = ((b + 1) as i64).to_le_bytes().to_vec();
            f.extend(chunk.iter().flatten().flat_map(|v| v.to_le_bytes()));
            Message::Binary(f.into())
        } else {
            Message::Text(
                json!({"type": "samples", "seq": b + 1, "samples": chunk})
                    .to_string()
                    .into(),
            )
        };
        if let Ok(mut s) = sent.lock() {
            s[b + 1] = Some(Instant::now());
        }
        if let Err(e) = tx.send(msg).await {
            // The reader saw why (the server's close frame), if the server said.
            return Err(match reader.await {
                Ok(Err(why)) => format!("{e}; {why}"),
                _ => e.to_string(),
            });
        }
    }
    tx.send(Message::Text(json!({"type": "end"}).to_string().into()))
        .await
        .map_err(|e| e.to_string())?;
    let (acks, position_lags) = reader.await.map_err(|e| e.to_string())??;
    lags.lock().await.extend(position_lags);
    if acks.len() != batches {
        return Err(format!("{} of {batches} acknowledged", acks.len()));
    }
    latencies.lock().await.extend(acks);
    Ok(())
}

/// The null endpoint: `started` for a start, an ack for each batch (parsed as the server
/// parses it), `ended` for an end; nothing stored, nothing run.
async fn null_server(addr: &str, sync: Option<std::path::PathBuf>) {
    use tokio_tungstenite::tungstenite::handshake::server::{Request, Response};
    let listener = tokio::net::TcpListener::bind(addr).await.expect("bind");
    let log = sync.map(sync_log);
    loop {
        let Ok((tcp, _)) = listener.accept().await else {
            continue;
        };
        let _ = tcp.set_nodelay(true);
        let log = log.clone();
        tokio::spawn(async move {
            let offer = |_: &Request, mut resp: Response| {
                resp.headers_mut()
                    .insert("sec-websocket-protocol", "pednav.v1".parse().unwrap());
                Ok(resp)
            };
            let Ok(mut ws) =
                tokio_tungstenite::accept_hdr_async_with_config(tcp, offer, Some(ws_config()))
                    .await
            else {
                return;
            };
            while let Some(Ok(msg)) = ws.next().await {
                let Message::Text(t) = msg else { continue };
                let Ok(m) = serde_json::from_str::<Incoming>(&t) else {
                    continue;
                };
                if let (Some(log), "samples") = (&log, m.kind.as_str()) {
                    let (done, synced) = tokio::sync::oneshot::channel();
                    if log.send((t.as_bytes().to_vec(), done)).is_err() || synced.await.is_err() {
                        return;
                    }
                }
                let reply = match m.kind.as_str() {
                    "start" => json!({"type": "started", "session_id": "null"}),
                    "samples" => json!({"type": "ack", "seq": m.seq, "n": m.samples.len()}),
                    "end" => json!({"type": "ended", "session_id": "null"}),
                    _ => continue,
                };
                if ws
                    .send(Message::Text(reply.to_string().into()))
                    .await
                    .is_err()
                {
                    return;
                }
            }
        });
    }
}

type Synced = tokio::sync::oneshot::Sender<()>;

/// The null endpoint's log: a thread that appends what it is sent to `path` and answers each
/// once an `fdatasync` after it has returned, taking all that waits into one write and sync.
fn sync_log(path: std::path::PathBuf) -> std::sync::mpsc::Sender<(Vec<u8>, Synced)> {
    use std::io::Write;
    let (tx, rx) = std::sync::mpsc::channel::<(Vec<u8>, Synced)>();
    std::thread::spawn(move || {
        let mut file = std::fs::File::create(&path).expect("SYNC_FILE");
        while let Ok(first) = rx.recv() {
            let mut group = vec![first];
            group.extend(rx.try_iter());
            for (bytes, _) in &group {
                file.write_all(bytes).expect("write");
            }
            file.sync_data().expect("fdatasync");
            for (_, done) in group {
                let _ = done.send(());
            }
        }
    });
    tx
}

/// A device's message, as the null endpoint reads it.
#[derive(serde::Deserialize)]
struct Incoming {
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    seq: i64,
    #[serde(default)]
    samples: Vec<Vec<f64>>,
}

/// The server's read buffer, on both ends: the default zero-fills 128 KiB before every read,
/// CPU that this machine shares with the server under test.
fn ws_config() -> WebSocketConfig {
    WebSocketConfig::default().read_buffer_size(READ_BUFFER)
}
