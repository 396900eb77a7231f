//! Sessions stored before the settings had one type read back: their job runs, their
//! `start` still says whether the upload gave it, and a reprocess lays its changes over the
//! settings as they were given.

use crate::common;

use common::{SHORT_WALK, Server, accepted, cli_json, short_walk};
use pednav::store::{Created, NewSession, Store, UploadBody};
use serde_json::{Value, json};

/// A session's two settings columns as main at 4a650cf wrote them for
/// `?latitude_deg=51.5&longitude_deg=-0.12&heading_deg=15&no_smoothing=1&name=loop`: the
/// settings the job runs with, every one named, and the settings as given, each value its
/// query text.
const SETTINGS: &str = r#"{"format":"auto","accel_unit":null,"gyro_unit":null,"columns":null,"time_unit":null,"delimiter":null,"skip_rows":0,"rotation":"auto","rotation_rate_deg_s":6.0,"rotation_span_deg":360.0,"heading_deg":15.0,"latitude_deg":51.5,"height_m":0.0,"no_earth_rate":false,"detector":"shoe","detector_threshold":null,"detector_full_weight_below":null,"detector_window_s":null,"no_smoothing":true,"loop":false,"gyro_bias_start":"standstill","gyro_bias_sigma_deg_s":null,"fit_heading":false}"#;
const PARAMS: &str = r#"{"heading_deg":"15","latitude_deg":"51.5","longitude_deg":"-0.12","name":"loop","no_smoothing":"1"}"#;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_stored_by_main_runs_and_reprocesses() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let store = Store::open(&dir.path().join("pednav.db"))
        .await
        .expect("open");
    let (owner, key) = store.create_key("alice").await.expect("key");
    let created = store
        .create_session(
            NewSession {
                owner_key_id: owner.id,
                name: Some("loop".into()),
                device: None,
                settings: SETTINGS.into(),
                params: PARAMS.into(),
                latitude_deg: 51.5,
                longitude_deg: -0.12,
                height_m: 0.0,
                reference: None,
                idempotency: None,
            },
            UploadBody::Bytes(short_walk()),
        )
        .await
        .expect("session");
    let Created::New(row) = created else {
        panic!("not a new session: {created:?}")
    };
    store.close().await;
    let server = Server::start_in(dir, |_| {}).await;
    let id = row.id;

    // Queued as main left it: the job reads main's settings.
    let first = server.wait(&key, &id).await;
    assert_eq!(first["status"], "done", "{first}");
    let old_flags = [
        "--latitude-deg",
        "51.5",
        "--heading-deg",
        "15",
        "--no-smoothing",
    ];
    assert_eq!(first["metrics"], cli_json(SHORT_WALK, &old_flags));
    assert_eq!(first["start"]["given"], true, "{first}");

    // Reprocessed: the change over what was given, the rest (and the labels) kept.
    let resp = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/reprocess")))
        .bearer_auth(&key)
        .json(&json!({"heading_deg": null, "loop": true}))
        .send()
        .await
        .expect("reprocess");
    let (_, queued) = accepted(resp).await;
    assert_eq!(queued["name"], "loop");
    assert_eq!(queued["start"]["longitude_deg"], -0.12);
    let second = server.wait(&key, &id).await;
    assert_eq!(second["status"], "done", "{second}");
    assert_eq!(
        second["metrics"],
        cli_json(
            SHORT_WALK,
            &["--latitude-deg", "51.5", "--no-smoothing", "--loop"]
        )
    );
    assert_ne!(second["metrics"], first["metrics"]);
    let settings = &second["settings"];
    assert_eq!(
        (settings["heading_deg"].clone(), settings["loop"].clone()),
        (json!(0.0), json!(true)),
        "{settings}"
    );
    assert_eq!(settings["longitude_deg"], json!(-0.12), "{settings}");
    assert_eq!(second["start"]["given"], true, "{second}");

    // A reprocess with no body runs the same again.
    let resp = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/reprocess")))
        .bearer_auth(&key)
        .send()
        .await
        .expect("reprocess");
    accepted(resp).await;
    let third: Value = server.wait(&key, &id).await;
    assert_eq!(third["metrics"], second["metrics"]);
    server.stop().await;
}
