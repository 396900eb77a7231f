//! The web page at `/`: its HTML, script, style and the vendored Leaflet and uPlot, embedded
//! in the binary so that `serve` needs no CDN and no internet (an incident network has none).
//!
//! Each file is answered with a strong `ETag` (its SHA-256) and `If-None-Match` gives 304; the
//! vendored libraries sit under versioned folders, so they are cached for a year as
//! `immutable`, while the page's own files are revalidated each load (`no-cache`), so a new
//! binary's page is seen at once. Text files are gzip-compressed once, at first request.
//! `--assets-dir` serves the same names from a folder instead, read at each request and never
//! cached, for working on the page without rebuilding.

use axum::Router;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use sha2::{Digest, Sha256};
use std::path::{Component, PathBuf};
use std::sync::{Arc, OnceLock};

/// How the page is served: `pednav serve --assets-dir`, `--tiles-url`.
#[derive(Debug, Clone, Default)]
pub struct WebConfig {
    /// Serve the page's files from this folder instead of the embedded copies.
    pub assets_dir: Option<PathBuf>,
    /// A slippy-map tile URL template (`https://…/{z}/{x}/{y}.png`); without one the page
    /// draws every walk in local metres on a grid.
    pub tiles_url: Option<String>,
}

macro_rules! embed {
    ($($name:literal),* $(,)?) => {
        &[$(($name, include_bytes!(concat!("../../assets/", $name)) as &[u8])),*]
    };
}

/// Every embedded file, by its name under `assets/`.
const FILES: &[(&str, &[u8])] = embed![
    "index.html",
    "app.js",
    "map.js",
    "sessions.js",
    "session.js",
    "live.js",
    "style.css",
    "vendor/leaflet-1.9.4/leaflet.js",
    "vendor/leaflet-1.9.4/leaflet.css",
    "vendor/leaflet-1.9.4/LICENSE",
    "vendor/leaflet-1.9.4/images/layers.png",
    "vendor/leaflet-1.9.4/images/layers-2x.png",
    "vendor/leaflet-1.9.4/images/marker-icon.png",
    "vendor/leaflet-1.9.4/images/marker-icon-2x.png",
    "vendor/leaflet-1.9.4/images/marker-shadow.png",
    "vendor/uplot-1.6.32/uPlot.iife.min.js",
    "vendor/uplot-1.6.32/uPlot.min.css",
    "vendor/uplot-1.6.32/LICENSE",
];

/// One file ready to send: the bytes, their gzip (for text), the ETag.
struct Prepared {
    body: Bytes,
    gzip: Option<Bytes>,
    etag: HeaderValue,
}

fn prepared() -> &'static Vec<(&'static str, Prepared)> {
    static CELL: OnceLock<Vec<(&'static str, Prepared)>> = OnceLock::new();
    CELL.get_or_init(|| {
        FILES
            .iter()
            .map(|(name, bytes)| (*name, prepare(name, Bytes::from_static(bytes))))
            .collect()
    })
}

fn prepare(name: &str, body: Bytes) -> Prepared {
    let hash = Sha256::digest(&body);
    let etag = format!("\"{}\"", crate::store::hex(&hash[..16]));
    Prepared {
        gzip: is_text(name).then(|| crate::api::trajectory::gzip(&body)),
        etag: HeaderValue::from_str(&etag).unwrap_or(HeaderValue::from_static("\"\"")),
        body,
    }
}

fn is_text(name: &str) -> bool {
    !name.ends_with(".png")
}

fn content_type(name: &str) -> &'static str {
    match name.rsplit('.').next() {
        Some("html") => "text/html; charset=utf-8",
        Some("js") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("png") => "image/png",
        Some("json") => "application/json",
        _ => "text/plain; charset=utf-8",
    }
}

/// The page's routes, merged beside the API's.
pub fn router(config: WebConfig) -> Router {
    let config = Arc::new(config);
    Router::new()
        .route("/", get(index))
        .route("/assets/{*path}", get(asset))
        .route("/web/config.json", get(web_config))
        .with_state(config)
}

async fn index(State(c): State<Arc<WebConfig>>, headers: HeaderMap) -> Response {
    serve_file(&c, "index.html", &headers).await
}

async fn asset(
    State(c): State<Arc<WebConfig>>,
    Path(path): Path<String>,
    headers: HeaderMap,
) -> Response {
    serve_file(&c, &path, &headers).await
}

/// What the page needs to know of the server: the tile URL, if any.
async fn web_config(State(c): State<Arc<WebConfig>>) -> Response {
    let body = serde_json::json!({ "tiles_url": c.tiles_url });
    (
        [(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"))],
        axum::Json(body),
    )
        .into_response()
}

async fn serve_file(c: &WebConfig, name: &str, headers: &HeaderMap) -> Response {
    if let Some(dir) = &c.assets_dir {
        return from_dir(dir, name).await;
    }
    let Some((_, file)) = prepared().iter().find(|(n, _)| *n == name) else {
        return missing(name);
    };
    let cache = if name.starts_with("vendor/") {
        "public, max-age=31536000, immutable"
    } else {
        "no-cache"
    };
    let mut h = HeaderMap::new();
    h.insert(header::ETAG, file.etag.clone());
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static(cache));
    h.insert(header::VARY, HeaderValue::from_static("accept-encoding"));
    let matched = headers
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|t| {
            let t = t.trim();
            t == "*" || t.trim_start_matches("W/") == file.etag.to_str().unwrap_or("")
        });
    if matched {
        return (StatusCode::NOT_MODIFIED, h).into_response();
    }
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(content_type(name)),
    );
    match &file.gzip {
        Some(z) if crate::api::trajectory::accepts_gzip(headers) => {
            h.insert(header::CONTENT_ENCODING, HeaderValue::from_static("gzip"));
            (h, z.clone()).into_response()
        }
        _ => (h, file.body.clone()).into_response(),
    }
}

/// `--assets-dir`: the file under the folder, if `name` stays inside it.
async fn from_dir(dir: &std::path::Path, name: &str) -> Response {
    let rel = std::path::Path::new(name);
    if !rel.components().all(|c| matches!(c, Component::Normal(_))) {
        return missing(name);
    }
    match tokio::fs::read(dir.join(rel)).await {
        Ok(bytes) => (
            [
                (
                    header::CONTENT_TYPE,
                    HeaderValue::from_static(content_type(name)),
                ),
                (header::CACHE_CONTROL, HeaderValue::from_static("no-store")),
            ],
            bytes,
        )
            .into_response(),
        Err(_) => missing(name),
    }
}

fn missing(name: &str) -> Response {
    crate::api::error::ApiError::not_found(format!("no page file {name:?}")).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_embedded_file_has_a_type_and_text_is_compressed() {
        for (name, p) in prepared() {
            assert!(!p.body.is_empty(), "{name} is empty");
            if is_text(name) {
                let z = p.gzip.as_ref().expect("gzip of text");
                assert!(z.len() < p.body.len(), "{name}: gzip is no smaller");
            }
        }
        assert_eq!(content_type("app.js"), "text/javascript; charset=utf-8");
    }
}
