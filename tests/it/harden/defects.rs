//! Smaller defects of issue 14, each against the real server.

use crate::common::{Server, problem};
use reqwest::StatusCode;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_empty_or_malformed_cursor_is_400_naming_it() {
    let server = Server::start().await;
    let key = server.key("alice");
    for cursor in ["", "not%20a%20cursor", "%FF", "0123'--"] {
        let resp = server
            .get(&format!("/v1/sessions?cursor={cursor}"), Some(&key))
            .await
            .unwrap();
        let body = problem(resp, StatusCode::BAD_REQUEST).await;
        assert!(
            body["detail"].as_str().unwrap().contains("cursor"),
            "{cursor}: {body}"
        );
    }
    // The cursor a page gives still works.
    let page = server
        .get_json("/v1/sessions?cursor=0123456789abcdef", &key, StatusCode::OK)
        .await;
    assert!(page["sessions"].is_array());
    server.stop().await;
}
