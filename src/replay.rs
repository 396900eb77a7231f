//! `pednav replay`: a recorded walk streamed to `GET /v1/live` as a device would stream it, in
//! real time or faster, printing the positions the server sends back (tab-separated, one a
//! line, after a header) and a summary on stderr.

use crate::cli::ReplayArgs;
use crate::live::protocol::{READ_BUFFER, SUBPROTOCOL};
use crate::settings::{LAYOUT, Settings, Source};
use anyhow::{Context, Result, bail};
use futures_util::{SinkExt, StreamExt};
use ingest::SampleReader;
use serde_json::{Value, json};
use std::io::{BufReader, Write};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;

/// How long to wait for the server's answer to `start` or `end`, and for the last acks.
const ANSWER: Duration = Duration::from_secs(60);

/// The start settings: the walk settings as given, less those a live walk does not take (the
/// samples have one layout), with the start's longitude. Samples go in SI units and seconds,
/// whatever the file's, since they are converted on reading.
fn start_settings(args: &ReplayArgs) -> Value {
    let mut settings = match serde_json::to_value(&args.settings) {
        Ok(Value::Object(m)) => m,
        _ => serde_json::Map::new(),
    };
    for k in LAYOUT.into_iter().chain(["fit_heading", "time_unit"]) {
        settings.remove(k);
    }
    let name = args
        .file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    for (k, v) in [
        ("accel_unit", json!("mps2")),
        ("gyro_unit", json!("rad")),
        ("longitude_deg", json!(args.longitude_deg)),
        ("name", json!(name)),
        ("device", json!("pednav replay")),
    ] {
        settings.insert(k.into(), v);
    }
    Value::Object(settings)
}

/// What the caller gave is wrong (a flag's value, the file, a key the server refuses): the
/// command exits 2, as every command does for bad input; any other error exits 1.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

fn bad(message: String) -> anyhow::Error {
    BadInput(message).into()
}

/// The device endpoint for `--url`: `ws://HOST:PORT`, with or without the path `/v1/live`
/// (or under a prefix a proxy adds, `ws://HOST/pednav`).
pub fn live_url(url: &str) -> Result<String> {
    let scheme = url.split_once("://").map(|(s, _)| s.to_ascii_lowercase());
    if !matches!(scheme.as_deref(), Some("ws" | "wss")) {
        return Err(bad(format!(
            "--url {url}: expected ws://HOST:PORT or wss://HOST:PORT"
        )));
    }
    let base = url.trim_end_matches('/');
    if base.ends_with("/v1/live") {
        Ok(base.to_string())
    } else {
        Ok(format!("{base}/v1/live"))
    }
}

pub async fn run(args: &ReplayArgs) -> Result<()> {
    if !(args.speed >= 0.0 && args.speed.is_finite()) {
        return Err(bad(format!(
            "--speed {}: must be 0 (as fast as acknowledged) or a positive number",
            args.speed
        )));
    }
    let url = live_url(&args.url)?;
    let path = args.file.display();
    let file = std::fs::File::open(&args.file).map_err(|e| bad(format!("{path}: {e}")))?;
    // Checked here, so that a bad value is named as the flag it came in.
    Settings {
        longitude_deg: args.longitude_deg,
        ..args.settings.clone()
    }
    .validate(Source::Cli)
    .map_err(|e| bad(e.to_string()))?;
    let reader = SampleReader::new(BufReader::new(file), &args.settings.ingest)
        .map_err(|e| bad(format!("{path}: {e}")))?;
    let mut rows: Vec<[f64; 7]> = Vec::new();
    for s in reader {
        let s = s.map_err(|e| bad(format!("{path}: {e}")))?;
        rows.push([
            s.t, s.accel.x, s.accel.y, s.accel.z, s.gyro.x, s.gyro.y, s.gyro.z,
        ]);
    }
    if rows.is_empty() {
        return Err(bad(format!("{path}: no samples")));
    }

    let mut req = url
        .as_str()
        .into_client_request()
        .map_err(|e| bad(format!("--url {}: {e}", args.url)))?;
    req.headers_mut()
        .insert("sec-websocket-protocol", SUBPROTOCOL.parse()?);
    let bearer = format!("Bearer {}", args.key)
        .parse()
        .map_err(|_| bad("--key: not a key (it holds characters no header can carry)".into()))?;
    req.headers_mut().insert("authorization", bearer);
    let (ws, _) = match tokio_tungstenite::connect_async_with_config(
        req,
        Some(WebSocketConfig::default().read_buffer_size(READ_BUFFER)),
        true,
    )
    .await
    {
        Ok(ok) => ok,
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
            return Err(refused(&url, &resp));
        }
        Err(e) => return Err(anyhow::Error::new(e).context(format!("connecting to {url}"))),
    };
    let (mut tx, mut rx) = ws.split();

    tx.send(Message::Text(
        json!({"type": "start", "settings": start_settings(args)})
            .to_string()
            .into(),
    ))
    .await?;
    let started = next_json(&mut rx).await?;
    if started["type"] != "started" {
        bail!("the server did not start the walk: {started}");
    }
    let id = started["session_id"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    eprintln!("session {id}: streaming {} samples", rows.len());

    // The reader prints positions and counts acks while the batches go out.
    let batches = rows.len().div_ceil(args.batch as usize);
    let reader = tokio::spawn(async move {
        let mut out = std::io::stdout();
        let _ = writeln!(out, "t\tnorth\teast\tdown\tlat\tlon\tstationary\tsteps");
        let (mut acks, mut positions) = (0usize, 0usize);
        loop {
            let v = match tokio::time::timeout(ANSWER, next_json(&mut rx)).await {
                Ok(Ok(v)) => v,
                Ok(Err(e)) => return Err(e),
                Err(_) => bail!("no answer from the server for {} s", ANSWER.as_secs()),
            };
            match v["type"].as_str() {
                Some("ack") => acks += 1,
                Some("position") => {
                    positions += 1;
                    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
                    let _ = writeln!(
                        out,
                        "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}",
                        f("t"),
                        f("north"),
                        f("east"),
                        f("down"),
                        f("lat"),
                        f("lon"),
                        v["stationary"],
                        v["steps"]
                    );
                }
                Some("ended") => return Ok((acks, positions)),
                Some("error") => bail!("the server refused the walk: {}", v["detail"]),
                _ => {}
            }
        }
    });

    let t0 = rows[0][0];
    let wall0 = Instant::now();
    for (i, chunk) in rows.chunks(args.batch as usize).enumerate() {
        if args.speed > 0.0 {
            // A device sends a batch once its last sample has been measured.
            let due =
                Duration::from_secs_f64((chunk[chunk.len() - 1][0] - t0).max(0.0) / args.speed);
            if let Some(wait) = due.checked_sub(wall0.elapsed()) {
                tokio::time::sleep(wait).await;
            }
        }
        let msg = json!({"type": "samples", "seq": i + 1, "samples": chunk});
        if tx
            .send(Message::Text(msg.to_string().into()))
            .await
            .is_err()
        {
            break;
        }
    }
    tx.send(Message::Text(json!({"type": "end"}).to_string().into()))
        .await
        .context("sending end")?;
    let (acks, positions) = reader.await??;
    eprintln!(
        "session {id}: {} samples in {batches} batches, {acks} acknowledged, {positions} \
         positions, {:.1} s",
        rows.len(),
        wall0.elapsed().as_secs_f64()
    );
    if acks != batches {
        bail!(
            "{} of {batches} batches were not acknowledged",
            batches - acks
        );
    }
    Ok(())
}

/// The server answered the handshake with an HTTP error: its problem's `detail` says why. A
/// refused key is the caller's to fix (exit 2), anything else is the server's.
fn refused(url: &str, resp: &http::Response<Option<Vec<u8>>>) -> anyhow::Error {
    let status = resp.status();
    let detail = resp
        .body()
        .as_deref()
        .and_then(|b| serde_json::from_slice::<Value>(b).ok())
        .and_then(|v| v["detail"].as_str().map(str::to_string))
        .unwrap_or_else(|| {
            status
                .canonical_reason()
                .unwrap_or("no reason given")
                .into()
        });
    let said = format!("{url} answered {}: {detail}", status.as_u16());
    if status == http::StatusCode::UNAUTHORIZED || status == http::StatusCode::FORBIDDEN {
        bad(format!("--key: {said}"))
    } else {
        anyhow::anyhow!("{said}")
    }
}

/// The next JSON text message (pings and pongs skipped).
async fn next_json<S>(rx: &mut S) -> Result<Value>
where
    S: futures_util::Stream<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    loop {
        match rx.next().await {
            Some(Ok(Message::Text(t))) => return Ok(serde_json::from_str(&t)?),
            Some(Ok(Message::Close(frame))) => bail!(
                "the server closed the connection{}",
                frame
                    .map(|f| format!(" ({}: {})", u16::from(f.code), f.reason))
                    .unwrap_or_default()
            ),
            Some(Ok(_)) => continue,
            Some(Err(e)) => return Err(e.into()),
            None => bail!("the connection ended"),
        }
    }
}
