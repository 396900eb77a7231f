//! `/metrics` labels come from a closed set, whatever methods and paths clients invent.

use crate::common::Server;
use reqwest::{Method, StatusCode};

/// Series of the request counter and duration histogram in one scrape.
async fn series(server: &Server) -> (usize, String) {
    let text = server
        .get("/metrics", None)
        .await
        .expect("scrape")
        .text()
        .await
        .expect("text");
    let n = text
        .lines()
        .filter(|l| {
            l.starts_with("pednav_http_requests_total{")
                || l.starts_with("pednav_http_request_duration_seconds_count{")
        })
        .count();
    (n, text)
}

async fn invent(server: &Server, from: usize, to: usize) {
    for i in from..to {
        let method = Method::from_bytes(format!("X{i}").as_bytes()).unwrap();
        let resp = server
            .client
            .request(method, server.url(&format!("/healthz/{i}")))
            .send()
            .await
            .expect("request");
        assert_eq!(resp.status(), StatusCode::NOT_FOUND);
        let method = Method::from_bytes(format!("Y{i}").as_bytes()).unwrap();
        let resp = server
            .client
            .request(method, server.url("/healthz"))
            .send()
            .await
            .expect("request");
        assert_eq!(resp.status(), StatusCode::METHOD_NOT_ALLOWED);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invented_methods_and_paths_add_no_series() {
    let server = Server::start().await;
    invent(&server, 0, 2).await;
    // A scrape is counted once it is answered: the first one's series are in the second.
    series(&server).await;
    let (before, _) = series(&server).await;
    // 2 × 300 more requests, each with a method and path never seen before: on main each
    // one added two series of its own (a counter and a histogram).
    invent(&server, 2, 302).await;
    let (after, text) = series(&server).await;
    // /healthz's 200s from `start` and the scrapes' are already among `before`.
    assert_eq!(before, after, "series grew from invented methods");
    assert!(
        !text.contains("method=\"X") && !text.contains("method=\"Y"),
        "an invented method is a label"
    );
    assert!(text.contains("method=\"other\""), "{text}");
    server.stop().await;
}
