//! The upload's other forms and what follows it: multipart with a reference track, retries
//! with an `Idempotency-Key`, reprocessing with new settings, the time-range filter, and
//! `/metrics`. All through the real server on a real port with a real HTTP client.

use crate::common;

use common::{SHORT_WALK, Server, accepted, cli_json, problem, short_walk};
use reqwest::StatusCode;
use reqwest::multipart::{Form, Part};
use serde_json::{Value, json};

const PYSHOE: &str = "tests/data/pyshoe-vicon/2017-11-22-11-22-03.csv";
const PYSHOE_VICON: &str = "tests/data/pyshoe-vicon/2017-11-22-11-22-03_vicon.csv";

fn read(path: &str) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn form(metadata: Option<Value>, imu: Option<Vec<u8>>, reference: Option<Vec<u8>>) -> Form {
    let mut f = Form::new();
    if let Some(m) = metadata {
        f = f.part(
            "metadata",
            Part::text(m.to_string())
                .mime_str("application/json")
                .unwrap(),
        );
    }
    if let Some(b) = imu {
        f = f.part("imu", Part::bytes(b).file_name("walk.csv"));
    }
    if let Some(r) = reference {
        f = f.part("reference", Part::bytes(r).file_name("reference.csv"));
    }
    f
}

async fn post_form(server: &Server, key: &str, query: &str, f: Form) -> reqwest::Response {
    server
        .client
        .post(server.url(&format!("/v1/sessions{query}")))
        .bearer_auth(key)
        .multipart(f)
        .send()
        .await
        .expect("multipart upload")
}

/// The PyShoe VICON trial with its reference, as multipart: the metrics are the CLI's with
/// `--reference --fit-heading`, position errors against VICON included; the raw upload is the
/// imu part byte for byte.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn multipart_with_a_reference_gives_the_clis_metrics_against_it() {
    let server = Server::start().await;
    let key = server.key("alice");
    // Settings in the metadata part, and in the query beside it: the metadata's name wins.
    let metadata = json!({"fit_heading": true, "name": "vicon trial", "device": "vn100"});
    let resp = post_form(
        &server,
        &key,
        "?latitude_deg=40&name=overridden",
        form(Some(metadata), Some(read(PYSHOE)), Some(read(PYSHOE_VICON))),
    )
    .await;
    let (id, created) = accepted(resp).await;
    assert_eq!(created["status"], "queued");
    assert_eq!(created["name"], "vicon trial");
    assert_eq!(created["settings"]["fit_heading"], true);
    let done = server.wait(&key, &id).await;
    assert_eq!(done["status"], "done", "{done}");
    let cli = cli_json(
        PYSHOE,
        &[
            "--reference",
            PYSHOE_VICON,
            "--fit-heading",
            "--latitude-deg",
            "40",
        ],
    );
    assert_eq!(done["metrics"], cli, "service and CLI disagree");
    assert_eq!(done["metrics"]["heading_fitted"], true);
    assert!(
        done["metrics"]["mean_hpe_m"]
            .as_f64()
            .is_some_and(|m| m < 0.04)
    );
    let raw = server
        .get(&format!("/v1/sessions/{id}/raw"), Some(&key))
        .await
        .expect("raw");
    assert_eq!(
        raw.bytes().await.expect("bytes").as_ref(),
        &read(PYSHOE)[..]
    );

    // Without metadata: every default, as a bare raw upload has.
    let (id2, _) =
        accepted(post_form(&server, &key, "", form(None, Some(short_walk()), None)).await).await;
    let done2 = server.wait(&key, &id2).await;
    assert_eq!(done2["metrics"], cli_json(SHORT_WALK, &[]));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_multipart_uploads_are_refused_naming_the_part() {
    let server = Server::start_with(|c| c.body_limit = 2 << 20).await;
    let key = server.key("alice");
    let cases: Vec<(&str, Form, StatusCode, &str)> = vec![
        (
            "",
            form(Some(json!({})), None, None),
            StatusCode::BAD_REQUEST,
            "no imu part",
        ),
        (
            "",
            form(None, Some(short_walk()), None).part("extra", Part::text("x")),
            StatusCode::BAD_REQUEST,
            "\"extra\": unknown",
        ),
        (
            "",
            form(None, Some(short_walk()), None).part("imu", Part::text("x")),
            StatusCode::BAD_REQUEST,
            "\"imu\": given twice",
        ),
        (
            "?fit_heading=true",
            form(None, Some(short_walk()), Some(read(PYSHOE_VICON))),
            StatusCode::BAD_REQUEST,
            "query parameter fit_heading: it needs a reference track",
        ),
        (
            "",
            Form::new()
                .part("metadata", Part::text("{\"rotation\": "))
                .part("imu", Part::bytes(short_walk())),
            StatusCode::BAD_REQUEST,
            "metadata part is not JSON",
        ),
        (
            "",
            form(Some(json!(["rotation"])), Some(short_walk()), None),
            StatusCode::BAD_REQUEST,
            "must be a JSON object",
        ),
        (
            "",
            form(
                Some(json!({"rotation": "sideways"})),
                Some(short_walk()),
                None,
            ),
            StatusCode::BAD_REQUEST,
            "setting rotation",
        ),
        (
            "",
            form(
                Some(json!({"rotation": {"a": 1}})),
                Some(short_walk()),
                None,
            ),
            StatusCode::BAD_REQUEST,
            "setting rotation: expected a string",
        ),
        (
            "",
            form(Some(json!({"colour": "red"})), Some(short_walk()), None),
            StatusCode::BAD_REQUEST,
            "setting colour: unknown",
        ),
        (
            "",
            form(Some(json!({"fit_heading": true})), Some(short_walk()), None),
            StatusCode::BAD_REQUEST,
            "setting fit_heading: it needs a reference track",
        ),
        (
            "",
            form(
                None,
                Some(short_walk()),
                Some(b"t,north,east\n0.0,1.0,x\n".to_vec()),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "the reference track cannot be read: line 2",
        ),
        (
            "",
            form(None, Some(b"hello\nworld\n".to_vec()), None),
            StatusCode::UNPROCESSABLE_ENTITY,
            "the walk file cannot be read",
        ),
    ];
    for (query, f, status, says) in cases {
        let resp = post_form(&server, &key, query, f).await;
        let p = problem(resp, status).await;
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains(says), "expected {says:?} in {detail:?}");
    }
    // Too large: refused from the declared length, before the body. Sent by hand, headers only,
    // as a client waiting for `100 Continue` would: a client that pushes the body regardless
    // may see its write fail before it reads the 413.
    let addr = server.base.trim_start_matches("http://").to_string();
    let mut tcp = tokio::net::TcpStream::connect(&addr)
        .await
        .expect("connect");
    let head = format!(
        "POST /v1/sessions HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {key}\r\n\
         Content-Type: multipart/form-data; boundary=x\r\nContent-Length: {}\r\n\r\n",
        3 << 20
    );
    tokio::io::AsyncWriteExt::write_all(&mut tcp, head.as_bytes())
        .await
        .unwrap();
    let mut answer = Vec::new();
    let _ = tokio::io::AsyncReadExt::read_to_end(&mut tcp, &mut answer).await;
    let answer = String::from_utf8_lossy(&answer);
    assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
    assert!(
        answer.contains("larger than this server's limit"),
        "{answer}"
    );
    // None of them left a session behind.
    let list = server.get_json("/v1/sessions", &key, StatusCode::OK).await;
    assert_eq!(list["sessions"], json!([]));
    server.stop().await;
}

async fn upload_with_key(
    server: &Server,
    key: &str,
    idem: &str,
    query: &str,
    body: Vec<u8>,
) -> reqwest::Response {
    server
        .client
        .post(server.url(&format!("/v1/sessions?{query}")))
        .bearer_auth(key)
        .header("content-type", "text/csv")
        .header("idempotency-key", idem)
        .body(body)
        .send()
        .await
        .expect("upload")
}

/// A retried upload with the same key returns the first one's session, even when the retries
/// race each other; a different upload under the key is refused; keys are per owner.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idempotency_key_makes_a_retried_upload_return_the_same_session() {
    let server = Server::start().await;
    let alice = server.key("alice");
    let bob = server.key("bob");
    let first = upload_with_key(&server, &alice, "walk-1", "name=a", short_walk()).await;
    assert!(first.headers().get("idempotent-replayed").is_none());
    let (id, _) = accepted(first).await;
    server.wait(&alice, &id).await;
    let again = upload_with_key(&server, &alice, "walk-1", "name=a", short_walk()).await;
    assert_eq!(
        again
            .headers()
            .get("idempotent-replayed")
            .map(|v| v.to_str().unwrap()),
        Some("true")
    );
    let (id_again, body) = accepted(again).await;
    assert_eq!(id_again, id);
    // The replay shows the session as it is now: done, with its metrics.
    assert_eq!(body["status"], "done");
    assert!(body["metrics"].is_object());

    for (query, walk) in [
        ("name=b", short_walk()),
        ("name=a", short_walk()[..500_000].to_vec()),
    ] {
        let p = problem(
            upload_with_key(&server, &alice, "walk-1", query, walk).await,
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        assert!(p["detail"].as_str().unwrap().contains(&id), "{p}");
    }
    // Bob's "walk-1" is his own.
    let (bobs, _) =
        accepted(upload_with_key(&server, &bob, "walk-1", "name=a", short_walk()).await).await;
    assert_ne!(bobs, id);

    // Eight retries at once of one new upload: one session.
    let tries: Vec<_> = (0..8)
        .map(|_| {
            let req = server
                .client
                .post(server.url("/v1/sessions"))
                .bearer_auth(&alice)
                .header("content-type", "text/csv")
                .header("idempotency-key", "walk-2")
                .body(short_walk());
            tokio::spawn(async move { req.send().await.expect("upload") })
        })
        .collect();
    let mut ids = Vec::new();
    for t in tries {
        ids.push(accepted(t.await.expect("task")).await.0);
    }
    ids.dedup();
    assert_eq!(ids.len(), 1, "{ids:?}");
    let list = server
        .get_json("/v1/sessions", &alice, StatusCode::OK)
        .await;
    assert_eq!(list["sessions"].as_array().unwrap().len(), 2);

    for bad in ["", " ", "two words", &"x".repeat(256)] {
        let resp = server
            .client
            .post(server.url("/v1/sessions"))
            .bearer_auth(&alice)
            .header("idempotency-key", bad)
            .body(short_walk())
            .send()
            .await
            .expect("upload");
        problem(resp, StatusCode::BAD_REQUEST).await;
    }
    server.stop().await;
}

async fn reprocess(server: &Server, key: &str, id: &str, body: Option<Value>) -> reqwest::Response {
    let mut req = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/reprocess")))
        .bearer_auth(key);
    if let Some(b) = body {
        req = req.json(&b);
    }
    req.send().await.expect("reprocess")
}

/// Reprocessing runs the stored upload again with the changed settings laid over the old:
/// the metrics are then the CLI's with the new flags.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reprocess_runs_again_with_new_settings_over_the_old() {
    let server = Server::start().await;
    let key = server.key("alice");
    let resp = server
        .upload(
            &key,
            "latitude_deg=51.5&heading_deg=15&name=loop",
            short_walk(),
        )
        .await;
    let (id, _) = accepted(resp).await;
    let first = server.wait(&key, &id).await;
    assert_eq!(first["runs"], 1);
    assert_eq!(
        first["metrics"],
        cli_json(
            SHORT_WALK,
            &["--latitude-deg", "51.5", "--heading-deg", "15"]
        )
    );

    let (same, queued) = accepted(
        reprocess(
            &server,
            &key,
            &id,
            Some(json!({"no_smoothing": true, "heading_deg": null, "device": "left foot"})),
        )
        .await,
    )
    .await;
    assert_eq!(same, id);
    assert_eq!(queued["runs"], 2);
    assert_eq!(queued["status"], "queued");
    assert_eq!(queued["metrics"], Value::Null);
    assert_eq!(queued["name"], "loop");
    assert_eq!(queued["device"], "left foot");
    let second = server.wait(&key, &id).await;
    assert_eq!(second["status"], "done");
    // latitude kept, heading back to its default, smoothing off.
    assert_eq!(
        second["metrics"],
        cli_json(SHORT_WALK, &["--latitude-deg", "51.5", "--no-smoothing"])
    );
    assert_ne!(second["metrics"], first["metrics"]);
    // The trajectory is the new run's: the forward filter's.
    let traj = server
        .get_json(
            &format!("/v1/sessions/{id}/trajectory?every=1000000"),
            &key,
            StatusCode::OK,
        )
        .await;
    let last = traj["points"].as_array().unwrap().last().unwrap().clone();
    let end = &second["metrics"]["end_position_m"];
    assert!(
        (last["north"].as_f64().unwrap() - end[0].as_f64().unwrap()).abs() < 1e-9,
        "{last} {end}"
    );

    // No body: the same settings again.
    let (_, q) = accepted(reprocess(&server, &key, &id, None).await).await;
    assert_eq!(q["runs"], 3);
    assert_eq!(server.wait(&key, &id).await["metrics"], second["metrics"]);

    let bob = server.key("bob");
    problem(
        reprocess(&server, &bob, &id, None).await,
        StatusCode::NOT_FOUND,
    )
    .await;
    for (body, says) in [
        (json!({"rotation": "sideways"}), "reprocess field rotation"),
        (
            json!({"name": "x".repeat(201)}),
            "reprocess field name: longer than",
        ),
        (json!({"colour": 1}), "reprocess field colour: unknown"),
        (json!([1]), "must be a JSON object"),
    ] {
        let p = problem(
            reprocess(&server, &key, &id, Some(body)).await,
            StatusCode::BAD_REQUEST,
        )
        .await;
        assert!(p["detail"].as_str().unwrap().contains(says), "{p}");
    }
    let p = problem(
        reprocess(&server, &key, &id, Some(json!({"fit_heading": true}))).await,
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains("reprocess field fit_heading: it needs a reference track"),
        "{p}"
    );
    let resp = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/reprocess")))
        .bearer_auth(&key)
        .header("content-type", "text/csv")
        .body("rotation=none")
        .send()
        .await
        .unwrap();
    problem(resp, StatusCode::UNSUPPORTED_MEDIA_TYPE).await;
    // A refused reprocess changed nothing.
    let s = server
        .get_json(&format!("/v1/sessions/{id}"), &key, StatusCode::OK)
        .await;
    assert_eq!(
        (s["runs"].clone(), s["status"].clone()),
        (json!(3), json!("done"))
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn list_filters_by_creation_time() {
    // A clock that moves only when told: each upload a second after the one before, so that
    // their creation times (kept to the millisecond) are apart without waiting for them.
    let clock = pednav::clock::ManualClock::new();
    let server = Server::start_with(|c| c.clock = clock.clock()).await;
    let key = server.key("alice");
    let mut made = Vec::new();
    for name in ["a", "b", "c"] {
        let (_, s) = accepted(
            server
                .upload(
                    &key,
                    &format!("name={name}"),
                    b"t,ax,ay,az,gx,gy,gz\n".to_vec(),
                )
                .await,
        )
        .await;
        made.push(s);
        clock.advance(std::time::Duration::from_secs(1));
    }
    let names = |v: &Value| -> Vec<String> {
        v["sessions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["name"].as_str().unwrap().to_string())
            .collect()
    };
    let at = |i: usize| made[i]["created_at"].as_str().unwrap().to_string();
    let q = |s: &str| s.replace(':', "%3A").replace('+', "%2B");
    let after = server
        .get_json(
            &format!("/v1/sessions?created_after={}", q(&at(1))),
            &key,
            StatusCode::OK,
        )
        .await;
    assert_eq!(names(&after), ["c", "b"]);
    let before = server
        .get_json(
            &format!("/v1/sessions?created_before={}", q(&at(1))),
            &key,
            StatusCode::OK,
        )
        .await;
    assert_eq!(names(&before), ["a"]);
    let both = server
        .get_json(
            &format!(
                "/v1/sessions?created_after={}&created_before={}",
                q(&at(0)),
                q(&at(2))
            ),
            &key,
            StatusCode::OK,
        )
        .await;
    assert_eq!(names(&both), ["b", "a"]);
    // An offset is the same instant: 1 h east of UTC.
    let ms: i64 = pednav::store::parse_rfc3339(&at(1)).unwrap();
    let plus_one = pednav::store::rfc3339(ms + 3_600_000).replace('Z', "+01:00");
    let off = server
        .get_json(
            &format!("/v1/sessions?created_after={}", q(&plus_one)),
            &key,
            StatusCode::OK,
        )
        .await;
    assert_eq!(names(&off), ["c", "b"]);
    for bad in ["yesterday", "2026-12-12", "2026-02-30T00:00:00Z"] {
        let resp = server
            .get(&format!("/v1/sessions?created_after={bad}"), Some(&key))
            .await
            .unwrap();
        let p = problem(resp, StatusCode::BAD_REQUEST).await;
        assert!(
            p["detail"].as_str().unwrap().contains("created_after"),
            "{p}"
        );
    }
    server.stop().await;
}

/// One sample line of the exposition: its value, if the line is there.
fn sample(text: &str, name_and_labels: &str) -> Option<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(name_and_labels)?.strip_prefix(' '))
        .map(|v| v.trim().parse().expect("a number"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_count_requests_jobs_and_the_queue() {
    let server = Server::start().await;
    let key = server.key("alice");
    let (id, _) = accepted(server.upload(&key, "", short_walk()).await).await;
    server.wait(&key, &id).await;
    let (bad, _) = accepted(
        server
            .upload(&key, "", b"t,ax,ay,az,gx,gy,gz\n1,x\n".to_vec())
            .await,
    )
    .await;
    server.wait(&key, &bad).await;
    for _ in 0..3 {
        server
            .get(
                &format!("/v1/sessions/{id}/trajectory?every=100"),
                Some(&key),
            )
            .await
            .unwrap();
    }
    server.get("/nowhere", None).await.unwrap();
    let resp = server.get("/metrics", None).await.expect("metrics");
    assert_eq!(resp.status(), StatusCode::OK);
    assert!(
        resp.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("application/openmetrics-text")
    );
    let text = resp.text().await.unwrap();
    assert!(text.ends_with("# EOF\n"), "{text}");
    assert_eq!(
        sample(
            &text,
            r#"pednav_http_requests_total{method="GET",route="/v1/sessions/{id}/trajectory",status="200"}"#
        ),
        Some(3.0),
        "{text}"
    );
    assert_eq!(
        sample(
            &text,
            r#"pednav_http_requests_total{method="POST",route="/v1/sessions",status="202"}"#
        ),
        Some(2.0)
    );
    assert_eq!(
        sample(
            &text,
            r#"pednav_http_requests_total{method="GET",route="unmatched",status="404"}"#
        ),
        Some(1.0)
    );
    assert_eq!(
        sample(&text, r#"pednav_queue_jobs{state="done"}"#),
        Some(1.0),
        "{text}"
    );
    assert_eq!(
        sample(&text, r#"pednav_queue_jobs{state="failed"}"#),
        Some(1.0)
    );
    assert_eq!(
        sample(&text, r#"pednav_queue_jobs{state="queued"}"#),
        Some(0.0)
    );
    assert_eq!(
        sample(
            &text,
            r#"pednav_job_duration_seconds_count{outcome="done"}"#
        ),
        Some(1.0)
    );
    assert_eq!(
        sample(
            &text,
            r#"pednav_job_duration_seconds_count{outcome="failed"}"#
        ),
        Some(1.0)
    );
    assert!(
        sample(&text, r#"pednav_job_duration_seconds_sum{outcome="done"}"#)
            .is_some_and(|s| s > 0.0)
    );
    // Every line is a comment or `name{labels} value`.
    for line in text.lines() {
        assert!(
            line.starts_with('#')
                || line
                    .rsplit_once(' ')
                    .is_some_and(|(_, v)| v.parse::<f64>().is_ok()),
            "{line:?}"
        );
    }
    server.stop().await;
}
