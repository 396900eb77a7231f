//! The declared layout (`--columns`, `--time-unit`, `--delimiter`, `--skip-rows`) on the CLI
//! and over HTTP, and unit mistakes refused in each caller's words: the x-io walk rewritten
//! into a layout no reader knows reads back as the x-io walk itself.

use crate::common;

use common::{BIN, SHORT_WALK, Server, accepted, problem};
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::process::Command;

/// The declared walk's figures agree with the x-io file's to this [m]: its times went
/// through milliseconds and back, which moves them by an ulp or so.
const SAME_WALK_M: f64 = 1e-6;

const MAPPING: &str = "t=time_ms,ax=AccX,ay=AccY,az=AccZ,gx=gyro x,gy=gyro y,gz=gyro z";

/// The x-io walk as an unknown logger might write it: two preamble lines, semicolons, the
/// columns in another order with an extra one, time in milliseconds (units still g and °/s).
fn declared_walk() -> Vec<u8> {
    let text = std::fs::read_to_string(SHORT_WALK).expect("the x-io walk");
    let mut out = String::from("# logger 0.3\n# unit: g, deg/s, ms\n");
    out.push_str("AccZ;AccY;AccX;time_ms;temp;gyro x;gyro y;gyro z\n");
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let t: f64 = f[0].parse().expect("time");
        out.push_str(&format!(
            "{};{};{};{};21.5;{};{};{}\n",
            f[6],
            f[5],
            f[4],
            t * 1e3,
            f[1],
            f[2],
            f[3]
        ));
    }
    out.into_bytes()
}

const DECLARED_ARGS: [&str; 12] = [
    "--columns",
    MAPPING,
    "--time-unit",
    "ms",
    "--delimiter",
    ";",
    "--skip-rows",
    "2",
    "--accel-unit",
    "g",
    "--gyro-unit",
    "deg",
];

fn assert_same_walk(got: &Value, want: &Value) {
    assert_eq!(got["samples"], want["samples"]);
    assert_eq!(
        got["ingest"]["duplicates_dropped"],
        want["ingest"]["duplicates_dropped"]
    );
    for k in ["rpe_m", "distance_m", "duration_s"] {
        let (a, b) = (got[k].as_f64().unwrap(), want[k].as_f64().unwrap());
        assert!((a - b).abs() < SAME_WALK_M, "{k}: {a} vs {b}");
    }
}

#[test]
fn a_declared_layout_reads_as_the_walk_it_was_written_from() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("logger.txt");
    std::fs::write(&path, declared_walk()).unwrap();
    let got = common::cli_json(path.to_str().unwrap(), &DECLARED_ARGS);
    let want = common::cli_json(SHORT_WALK, &[]);
    assert_eq!(got["ingest"]["format"], "columns");
    assert_same_walk(&got, &want);
    // A name the header lacks is refused at the header, quoting it.
    let out = Command::new(BIN)
        .arg("process")
        .arg(&path)
        .args(["--columns", "t=time,ax=AccX,ay=AccY,az=AccZ,gx=1,gy=2,gz=3"])
        .args(["--delimiter", ";", "--skip-rows", "2"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("line 3: --columns t=time: the header has no column \"time\""),
        "{err}"
    );
}

/// The x-io walk (°/s) read as rad/s: its still start's noise would be taken for motion by
/// the aligner ("no initial standstill"); it is refused as the unit mistake it is, with the
/// option each caller passes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gyro_in_degrees_read_as_radians_names_the_fix_in_the_caller_s_words() {
    let out = Command::new(BIN)
        .args(["process", SHORT_WALK, "--gyro-unit", "rad"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("look like °/s") && err.contains("pass --gyro-unit deg"),
        "{err}"
    );
    assert!(!err.contains("standstill"), "{err}");

    let server = Server::start().await;
    let key = server.key("alice");
    let resp = server
        .upload(&key, "gyro_unit=rad", common::short_walk())
        .await;
    let (id, _) = accepted(resp).await;
    let s = server.wait(&key, &id).await;
    assert_eq!(s["status"], "failed", "{s}");
    let e = s["error"].as_str().unwrap();
    assert!(e.contains("pass gyro_unit=deg"), "{e}");
    assert!(!e.contains("--"), "{e}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_declared_layout_is_kept_with_the_session() {
    let server = Server::start().await;
    let key = server.key("alice");
    let want = common::cli_json(SHORT_WALK, &[]);
    let query = format!(
        "columns={}&time_unit=ms&delimiter=%3B&skip_rows=2&accel_unit=g&gyro_unit=deg",
        MAPPING
            .replace(' ', "%20")
            .replace('=', "%3D")
            .replace(',', "%2C")
    );
    let (id, _) = accepted(server.upload(&key, &query, declared_walk()).await).await;
    let done = server.wait(&key, &id).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_same_walk(&done["metrics"], &want);
    // The file is kept as sent, and a reprocess reads it with the stored layout.
    let raw = server
        .get(&format!("/v1/sessions/{id}/raw"), Some(&key))
        .await
        .unwrap();
    assert_eq!(raw.bytes().await.unwrap().to_vec(), declared_walk());
    let resp = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/reprocess")))
        .bearer_auth(&key)
        .json(&json!({"no_smoothing": true}))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    let again = server.wait(&key, &id).await;
    assert_eq!(again["status"], "done", "{again}");
    assert_eq!(again["metrics"]["ingest"]["format"], "columns");

    // The same in a multipart upload's metadata.
    let metadata = json!({"columns": MAPPING, "time_unit": "ms", "delimiter": ";", "skip_rows": 2,
                          "accel_unit": "g", "gyro_unit": "deg"});
    let form = reqwest::multipart::Form::new()
        .part(
            "metadata",
            reqwest::multipart::Part::text(metadata.to_string())
                .mime_str("application/json")
                .unwrap(),
        )
        .part(
            "imu",
            reqwest::multipart::Part::bytes(declared_walk()).file_name("walk.txt"),
        );
    let resp = server.upload_form(&key, form).await;
    let (id, _) = accepted(resp).await;
    let done = server.wait(&key, &id).await;
    assert_same_walk(&done["metrics"], &want);

    // Options that do not go together are refused in HTTP terms.
    let resp = server.upload(&key, "delimiter=%3B", declared_walk()).await;
    let p = problem(resp, StatusCode::UNPROCESSABLE_ENTITY).await;
    let d = p["detail"].as_str().unwrap();
    assert!(
        d.contains("delimiter is for a layout declared with columns") && !d.contains("--"),
        "{d}"
    );
    let resp = server.upload(&key, "skip_rows=-1", declared_walk()).await;
    let p = problem(resp, StatusCode::BAD_REQUEST).await;
    assert!(p["detail"].as_str().unwrap().contains("skip_rows"), "{p}");
    server.stop().await;
}
