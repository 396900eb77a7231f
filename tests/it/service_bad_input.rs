//! Each bad input gets its status code and a problem+json detail a user can act on.

use crate::common;

use common::{Server, problem, short_walk};
use reqwest::StatusCode;

/// The body limit of the server that tests refusals: above the small bodies sent, below what
/// fits in one socket read (so the server reads a chunked body whole before it answers).
const LIMIT: usize = 1024;

/// Send `request` as is on a new connection and read the answer until the server closes.
async fn raw_exchange(base: &str, request: &str) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let addr = base.trim_start_matches("http://");
    let mut conn = tokio::net::TcpStream::connect(addr).await.expect("connect");
    conn.write_all(request.as_bytes()).await.expect("write");
    let mut answer = Vec::new();
    conn.read_to_end(&mut answer).await.expect("read");
    String::from_utf8_lossy(&answer).into_owned()
}

/// The x-io walk with one number broken on `line` (1-based, the header is line 1).
fn walk_broken_at(line: usize) -> Vec<u8> {
    let text = String::from_utf8(short_walk()).expect("UTF-8");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[line - 1] = lines[line - 1].replacen(',', ",x1.5", 1);
    (lines.join("\n") + "\n").into_bytes()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_line_fails_the_session_naming_the_line() {
    let server = Server::start().await;
    let key = server.key("alice");
    let resp = server.upload(&key, "", walk_broken_at(1500)).await;
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    let id = resp.json::<serde_json::Value>().await.expect("JSON")["id"]
        .as_str()
        .expect("id")
        .to_string();
    let s = server.wait(&key, &id).await;
    assert_eq!(s["status"], "failed");
    let error = s["error"].as_str().expect("error");
    assert!(error.contains("line 1500"), "{error}");
    assert!(error.contains("x1.5"), "{error}");
    assert!(s["metrics"].is_null());
    // No trajectory for it, and the answer says why.
    let p = problem(
        server
            .get(&format!("/v1/sessions/{id}/trajectory"), Some(&key))
            .await
            .expect("request"),
        StatusCode::CONFLICT,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("line 1500"), "{p}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refused_at_upload() {
    let server = Server::start_with(|c| c.body_limit = LIMIT).await;
    let key = server.key("alice");
    let small = b"t,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,0\n".to_vec();

    // A file of no known layout: 422, quoting the header.
    let p = problem(
        server.upload(&key, "", b"time;x;y\n1;2;3\n".to_vec()).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("time;x;y"), "{p}");

    // Settings: an unknown name, a bad value, a value the core refuses.
    for (query, names) in [
        ("colour=red", "colour"),
        ("format=fancy", "format"),
        ("rotation_rate_deg_s=fast", "rotation_rate_deg_s"),
        ("longitude_deg=200", "longitude_deg"),
        ("no_smoothing=perhaps", "no_smoothing"),
        ("format=csv&format=xio", "format"),
    ] {
        let p = problem(
            server.upload(&key, query, small.clone()).await,
            StatusCode::BAD_REQUEST,
        )
        .await;
        assert!(
            p["detail"].as_str().unwrap().contains(names),
            "{query}: {p}"
        );
    }

    // Too large: 413 naming the limit, before the body is sent when its length is declared
    // (`Expect: 100-continue` waits for the answer), and for a chunked body once it passes
    // the limit.
    let head = |extra: &str| {
        format!(
            "POST /v1/sessions HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {key}\r\n\
             Content-Type: text/csv\r\nConnection: close\r\n{extra}\r\n"
        )
    };
    let declared = head("Content-Length: 10000000\r\nExpect: 100-continue\r\n");
    let chunk = "1".repeat(2 * LIMIT);
    let chunked = format!(
        "{}{:x}\r\n{chunk}\r\n0\r\n\r\n",
        head("Transfer-Encoding: chunked\r\n"),
        chunk.len()
    );
    for request in [declared, chunked] {
        let answer = raw_exchange(&server.base, &request).await;
        assert!(answer.starts_with("HTTP/1.1 413 "), "{answer}");
        assert!(answer.contains("application/problem+json"), "{answer}");
        assert!(answer.contains(&LIMIT.to_string()), "{answer}");
    }

    // Not a walk file's media type: 415.
    let resp = server
        .client
        .post(server.url("/v1/sessions"))
        .bearer_auth(&key)
        .header("content-type", "application/json")
        .body("{}")
        .send()
        .await
        .expect("request");
    problem(resp, StatusCode::UNSUPPORTED_MEDIA_TYPE).await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keys_routes_and_methods() {
    let server = Server::start().await;
    let key = server.key("alice");

    // No key, a malformed header, an unknown key: 401 with a Bearer challenge.
    let resp = server.get("/v1/sessions", None).await.expect("request");
    assert_eq!(resp.headers()["www-authenticate"], "Bearer");
    problem(resp, StatusCode::UNAUTHORIZED).await;
    let resp = server
        .client
        .get(server.url("/v1/sessions"))
        .header("authorization", format!("Basic {key}"))
        .send()
        .await
        .expect("request");
    problem(resp, StatusCode::UNAUTHORIZED).await;
    let resp = server
        .get("/v1/sessions", Some("pednav_0000"))
        .await
        .expect("request");
    problem(resp, StatusCode::UNAUTHORIZED).await;

    // Unknown route, with and without a key.
    for k in [None, Some(key.as_str())] {
        let p = problem(
            server.get("/v2/sessions", k).await.expect("request"),
            StatusCode::NOT_FOUND,
        )
        .await;
        assert!(
            p["detail"].as_str().unwrap().contains("/v2/sessions"),
            "{p}"
        );
    }

    // Wrong method: 405 with Allow, and the detail lists what is allowed.
    let resp = server
        .client
        .delete(server.url("/v1/sessions"))
        .bearer_auth(&key)
        .send()
        .await
        .expect("request");
    let allow = resp.headers()["allow"]
        .to_str()
        .unwrap_or_default()
        .to_string();
    assert!(allow.contains("GET") && allow.contains("POST"), "{allow}");
    let p = problem(resp, StatusCode::METHOD_NOT_ALLOWED).await;
    assert!(p["detail"].as_str().unwrap().contains("POST, GET"), "{p}");

    // every=0 is refused before the session is looked up.
    let p = problem(
        server
            .get("/v1/sessions/x/trajectory?every=0", Some(&key))
            .await
            .expect("request"),
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("every"), "{p}");
    server.stop().await;
}
