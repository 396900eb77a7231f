//! The page's files: embedded, with ETags, 304s, gzip and the cache rules; or from
//! `--assets-dir`, never outside it.

use crate::common::Server;
use reqwest::StatusCode;
use reqwest::header::{
    ACCEPT_ENCODING, CACHE_CONTROL, CONTENT_ENCODING, CONTENT_TYPE, ETAG, IF_NONE_MATCH,
};

fn header(resp: &reqwest::Response, name: reqwest::header::HeaderName) -> String {
    resp.headers()
        .get(name)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_is_embedded_with_etags_gzip_and_cache_rules() {
    let s = Server::start().await;
    let index = s.get("/", None).await.unwrap();
    assert_eq!(index.status(), StatusCode::OK);
    assert_eq!(header(&index, CONTENT_TYPE), "text/html; charset=utf-8");
    assert_eq!(header(&index, CACHE_CONTROL), "no-cache");
    let etag = header(&index, ETAG);
    assert!(etag.starts_with('"') && etag.len() > 10, "{etag}");
    let html = index.text().await.unwrap();
    assert!(html.contains("/assets/vendor/leaflet-1.9.4/leaflet.js"));
    assert_eq!(
        std::fs::read_to_string("assets/index.html").unwrap(),
        html,
        "the embedded page is the file"
    );

    let again = s
        .client
        .get(s.url("/"))
        .header(IF_NONE_MATCH, &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(again.status(), StatusCode::NOT_MODIFIED);
    assert!(again.bytes().await.unwrap().is_empty());

    let lib = "/assets/vendor/leaflet-1.9.4/leaflet.js";
    let zipped = s
        .client
        .get(s.url(lib))
        .header(ACCEPT_ENCODING, "gzip")
        .send()
        .await
        .unwrap();
    assert_eq!(zipped.status(), StatusCode::OK);
    assert_eq!(header(&zipped, CONTENT_ENCODING), "gzip");
    assert_eq!(
        header(&zipped, CACHE_CONTROL),
        "public, max-age=31536000, immutable"
    );
    let body = zipped.bytes().await.unwrap();
    let mut plain = Vec::new();
    std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&body[..]), &mut plain).unwrap();
    assert_eq!(
        plain,
        std::fs::read(format!("assets{}", &lib["/assets".len()..])).unwrap()
    );
    let unzipped = s.get(lib, None).await.unwrap();
    assert_eq!(header(&unzipped, CONTENT_ENCODING), "");

    let missing = s.get("/assets/nothing.js", None).await.unwrap();
    assert_eq!(missing.status(), StatusCode::NOT_FOUND);
    let config: serde_json::Value = s
        .get("/web/config.json", None)
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(config["tiles_url"], serde_json::Value::Null);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn assets_dir_serves_the_folder_and_nothing_outside_it() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("index.html"), "<p>dev copy</p>").unwrap();
    std::fs::write(dir.path().join("secret.txt"), "outside").unwrap();
    std::fs::create_dir(dir.path().join("www")).unwrap();
    std::fs::write(dir.path().join("www/index.html"), "<p>dev copy</p>").unwrap();
    let www = dir.path().join("www");
    let s = Server::start_with(|c| {
        c.web.assets_dir = Some(www.clone());
        c.web.tiles_url = Some("http://127.0.0.1:9/{z}/{x}/{y}.png".into());
    })
    .await;
    let index = s.get("/", None).await.unwrap();
    assert_eq!(header(&index, CACHE_CONTROL), "no-store");
    assert_eq!(index.text().await.unwrap(), "<p>dev copy</p>");
    // The path parameter arrives percent-decoded: `..%2F` is `../` by then, `%2F` a root.
    let secret = dir.path().join("secret.txt");
    let absolute = format!(
        "/assets/{}",
        secret.display().to_string().replace('/', "%2F")
    );
    for path in [
        "/assets/..%2Fsecret.txt",
        "/assets/www%2F..%2F..%2Fsecret.txt",
        &absolute,
    ] {
        let resp = s.get(path, None).await.unwrap();
        assert_eq!(resp.status(), StatusCode::NOT_FOUND, "{path}");
        assert!(!resp.text().await.unwrap().contains("outside"), "{path}");
    }
    let config: serde_json::Value = s
        .get("/web/config.json", None)
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(config["tiles_url"], "http://127.0.0.1:9/{z}/{x}/{y}.png");
}
