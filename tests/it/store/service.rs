//! The service through HTTP and WebSocket on either backend: the same scenarios as the
//! service tests (an upload processed, read back, reprocessed and deleted; a live walk that
//! outlives its server), on a SQLite file and on a Postgres database. And, Postgres only, a
//! live walk resumed on another server of the same database once its first server is gone.

use super::{Db, Kind};
use crate::common::{SHORT_WALK, Server, accepted, cli_json, short_walk};
use crate::live::{BATCH, batch, connect, expect, send, start, until_ended, walk};
use pednav::store::Location;
use reqwest::StatusCode;
use serde_json::{Value, json};

/// A SQLite test and a Postgres test of the scenario `$name(db)`.
macro_rules! on_both {
    ($($name:ident),* $(,)?) => {$(
        mod $name {
            use super::super::Kind;
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                super::run(Kind::Sqlite, stringify!($name), super::$name).await
            }
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                super::run(Kind::Postgres, stringify!($name), super::$name).await
            }
        }
    )*};
}

async fn run<F, Fut>(kind: Kind, name: &str, scenario: F)
where
    F: FnOnce(Location) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    let Some(db) = Db::fresh(kind, name).await else {
        return;
    };
    scenario(db.location.clone()).await;
    db.finish().await;
}

on_both!(
    an_upload_is_processed_read_reprocessed_and_deleted,
    a_live_walk_outlives_its_server
);

/// Upload → done with the CLI's metrics; the trajectory and the raw bytes read back; a
/// reprocess gives a new track; a delete removes it.
async fn an_upload_is_processed_read_reprocessed_and_deleted(db: Location) {
    let server = Server::start_at(db, |_| {}).await;
    let key = server.key("alice");
    let body = short_walk();
    let (id, _) = accepted(server.upload(&key, "latitude_deg=51.5", body.clone()).await).await;
    let done = server.wait(&key, &id).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(
        done["metrics"],
        cli_json(SHORT_WALK, &["--latitude-deg", "51.5"]),
        "service and CLI disagree"
    );
    let track = server
        .get_json(
            &format!("/v1/sessions/{id}/trajectory"),
            &key,
            StatusCode::OK,
        )
        .await;
    assert_eq!(
        track["points"].as_array().map(Vec::len),
        done["metrics"]["samples"].as_u64().map(|n| n as usize)
    );
    let raw = server
        .get(&format!("/v1/sessions/{id}/raw"), Some(&key))
        .await
        .expect("raw");
    assert_eq!(raw.status(), StatusCode::OK);
    assert_eq!(raw.bytes().await.expect("raw body"), body);
    let resp = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/reprocess")))
        .bearer_auth(&key)
        .json(&json!({"no_smoothing": true}))
        .send()
        .await
        .expect("reprocess");
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    server.wait(&key, &id).await;
    let again = server
        .get_json(
            &format!("/v1/sessions/{id}/trajectory"),
            &key,
            StatusCode::OK,
        )
        .await;
    assert_ne!(
        again, track,
        "the reprocess without smoothing gave the same track"
    );
    let gone = server
        .delete(&format!("/v1/sessions/{id}"), &key)
        .await
        .expect("delete");
    assert_eq!(gone.status(), StatusCode::NO_CONTENT);
    let missing = server
        .get(&format!("/v1/sessions/{id}"), Some(&key))
        .await
        .expect("get");
    assert_eq!(missing.status(), StatusCode::NOT_FOUND);
    server.stop().await;
}

/// Half a live walk, its server stopped, a server started on the same database: the device
/// resumes there, a watcher of the rebuilt walk sees every position once, and the walk's job
/// has every sample.
async fn a_live_walk_outlives_its_server(db: Location) {
    let first = Server::start_at(db, |_| {}).await;
    let key = first.key("alice");
    let second = resumed_elsewhere(first, &key, |_| None).await;
    second.stop().await;
}

/// Postgres: the walk's first server is still running when the second one starts on the same
/// database (two nodes); the device, cut off from the first, resumes on the second once the
/// first is gone.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_live_walk_resumes_on_another_node() {
    let name = "a_live_walk_resumes_on_another_node";
    let Some(db) = Db::fresh(Kind::Postgres, name).await else {
        return;
    };
    let first = Server::start_at(db.location.clone(), |_| {}).await;
    let key = first.key("alice");
    let location = db.location.clone();
    let second = resumed_elsewhere(first, &key, move |_| Some(location)).await;
    second.stop().await;
    db.finish().await;
}

/// Stream half the x-io walk to `first`, drop the device, move to a second server (started
/// before `first` stops if `early` gives its location, after otherwise), resume there and
/// finish; checks the positions and the job. Returns the second server.
async fn resumed_elsewhere(
    first: Server,
    key: &str,
    early: impl FnOnce(&Server) -> Option<Location>,
) -> Server {
    let rows = walk();
    let chunks: Vec<&[[f64; 7]]> = rows.chunks(BATCH).collect();
    let cut = chunks.len() / 2;
    let (mut dev, id) = start(&first, key).await;
    let mut before = Vec::new();
    for (i, chunk) in chunks.iter().enumerate().take(cut) {
        batch(&mut dev, i + 1, chunk, &mut before).await;
    }
    drop(dev);
    let location = first.location.clone();
    let second = match early(&first) {
        Some(l) => {
            let second = Server::start_at(l, |_| {}).await;
            first.stop().await;
            second
        }
        None => {
            first.stop().await;
            Server::start_at(location, |_| {}).await
        }
    };
    let mut watcher = connect(&second, &format!("/v1/sessions/{id}/live"), Some(key)).await;
    let mut dev = connect(&second, "/v1/live", Some(key)).await;
    let heard = before.last().expect("positions before the cut")["t"].clone();
    send(
        &mut dev,
        json!({"type": "resume", "session_id": id, "after_t": heard}),
    )
    .await;
    assert_eq!(expect(&mut dev, "resumed").await["last_seq"], cut);
    let mut after = Vec::new();
    for (i, chunk) in chunks.iter().enumerate().skip(cut) {
        batch(&mut dev, i + 1, chunk, &mut after).await;
    }
    send(&mut dev, json!({"type": "end"})).await;
    until_ended(&mut dev, &mut after).await;
    let mut seen = Vec::new();
    until_ended(&mut watcher, &mut seen).await;
    let all: Vec<Value> = before.iter().chain(&after).cloned().collect();
    assert_eq!(seen, all, "the rebuilt walk's history or its sequel differ");
    let done = second.wait(key, &id).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["metrics"]["samples"], rows.len());
    second
}
