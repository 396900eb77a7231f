//! The HTTP API: one module per resource, the error type, the DTOs and the route table.
//!
//! [`route_table`] is the one list of what this layer serves; the router is built from it and
//! the routes other layers give it (the live layer's), and a test compares the whole table
//! (`crate::server::route_table`) with `openapi.yaml`, so the two cannot drift apart. This
//! layer names no other of the service's layers but the store: the live layer uses its
//! extractors and errors, and is known here only as [`LiveWalks`].

pub mod auth;
pub mod biases;
pub mod dto;
pub mod error;
pub mod export;
pub mod sessions;
pub mod track;
pub mod trajectory;
pub mod upload;

use crate::jobs::Queue;
use crate::store::Store;
use crate::telemetry::{self, Telemetry};
use axum::extract::{MatchedPath, Request, State};
use axum::handler::Handler;
use axum::http::{Method, StatusCode, Uri};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{self, MethodRouter};
use axum::{Json, Router};
use error::{ApiError, ApiResult};
use serde_json::{Value, json};
use std::sync::Arc;
use std::time::Instant;

/// What every handler shares.
#[derive(Debug, Clone)]
pub struct AppState {
    pub store: Store,
    pub queue: Queue,
    /// Largest request body [bytes].
    pub body_limit: usize,
    pub telemetry: Arc<Telemetry>,
    /// Rendered trajectory bodies of done sessions.
    pub trajectories: Arc<trajectory::BodyCache>,
    /// Live walks under way (the live layer's).
    pub live: Arc<dyn LiveWalks>,
    /// Keys seen revoked: their open sockets close.
    pub revocations: Arc<crate::revocation::Revocations>,
    /// The WebSockets each key has open.
    pub sockets: Arc<crate::limits::Sockets>,
    /// Whether the database takes a write, as last probed.
    pub readiness: Arc<crate::readiness::Readiness>,
}

/// What the HTTP layer needs of the live walks: a session deleted over HTTP stops its walk.
pub trait LiveWalks: Send + Sync + std::fmt::Debug {
    /// Delete `owner`'s session `id`, stopping its live walk if one is under way here.
    fn delete<'a>(&'a self, owner: i64, id: &'a str) -> crate::store::Fut<'a, ()>;
}

/// One route: its method and path (axum's `{param}` syntax, as OpenAPI writes it) next to
/// its handler, so a route table is the only place a route is declared.
pub struct Route {
    method: Method,
    path: &'static str,
    handler: MethodRouter<AppState>,
}

impl Route {
    /// Its method and path.
    pub fn entry(&self) -> (Method, &'static str) {
        (self.method.clone(), self.path)
    }
}

pub fn get<H: Handler<T, AppState>, T: 'static>(path: &'static str, h: H) -> Route {
    Route {
        method: Method::GET,
        path,
        handler: routing::get(h),
    }
}

pub fn post<H: Handler<T, AppState>, T: 'static>(path: &'static str, h: H) -> Route {
    Route {
        method: Method::POST,
        path,
        handler: routing::post(h),
    }
}

fn delete<H: Handler<T, AppState>, T: 'static>(path: &'static str, h: H) -> Route {
    Route {
        method: Method::DELETE,
        path,
        handler: routing::delete(h),
    }
}

fn routes() -> Vec<Route> {
    vec![
        get("/healthz", healthz),
        get("/metrics", metrics),
        post("/v1/sessions", sessions::create),
        get("/v1/sessions", sessions::list),
        get("/v1/sessions/{id}", sessions::get),
        delete("/v1/sessions/{id}", sessions::delete),
        get("/v1/sessions/{id}/raw", sessions::raw),
        post("/v1/sessions/{id}/reprocess", sessions::reprocess),
        get("/v1/sessions/{id}/trajectory", trajectory::points),
        get("/v1/sessions/{id}/trajectory.geojson", trajectory::geojson),
        get("/v1/sessions/{id}/biases", biases::series),
    ]
    .into_iter()
    .chain(export::routes())
    .collect()
}

/// Every route this layer serves, as (method, path).
pub fn route_table() -> Vec<(Method, &'static str)> {
    routes().iter().map(Route::entry).collect()
}

/// Every route of a router, as (method, path).
type Table = Arc<[(Method, &'static str)]>;

/// The whole API: this layer's routes and `more` (the live layer's).
pub fn router(state: AppState, more: Vec<Route>) -> Router {
    let all: Vec<Route> = routes().into_iter().chain(more).collect();
    let table: Table = all.iter().map(Route::entry).collect();
    let allowed = table.clone();
    let observed = (state.clone(), table);
    all.into_iter()
        .fold(Router::new(), |r, route| r.route(route.path, route.handler))
        .fallback(not_found)
        .method_not_allowed_fallback(move |method: Method, uri: Uri| {
            method_not_allowed(allowed.clone(), method, uri)
        })
        // The multipart reader keeps to this limit (axum's default is 2 MB); the raw body is
        // read with the same limit by hand, to answer 413 before reading.
        .layer(axum::extract::DefaultBodyLimit::max(state.body_limit))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            query_text,
        ))
        .layer(axum::middleware::from_fn_with_state(observed, observe))
        .with_state(state)
}

/// Count and log each request. A `Router::layer` middleware runs after routing, so it sees
/// the matched route pattern, which is what the counters are labelled with.
async fn observe(
    State((state, table)): State<(AppState, Table)>,
    req: Request,
    next: Next,
) -> Response {
    let method = req.method().clone();
    let path = req.uri().path().to_string();
    // The pattern as the route table holds it (`&'static`), so the label set is that table.
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .and_then(|m| table.iter().map(|(_, p)| *p).find(|p| *p == m.as_str()))
        .unwrap_or("unmatched");
    let started = Instant::now();
    let resp = next.run(req).await;
    let took = started.elapsed();
    let status = resp.status().as_u16();
    state.telemetry.request(&method, route, status, took);
    tracing::info!(
        %method,
        path,
        status,
        // Three decimals (a microsecond): the f64's seventeen digits say nothing more.
        ms = %format_args!("{:.3}", took.as_secs_f64() * 1e3),
        "request"
    );
    resp
}

/// Refuse a query whose names or values are not UTF-8 once percent-decoded (`%FF`): axum's
/// decoder (as every `application/x-www-form-urlencoded` one) replaces such bytes with
/// U+FFFD, and a name would be stored as something the caller never sent.
async fn query_text(State(state): State<AppState>, req: Request, next: Next) -> Response {
    match req.uri().query().and_then(query_problem) {
        Some(e) => {
            // Read the body first (within the upload limit), as `sessions::create` does: an
            // answer sent while the client is still sending breaks its connection, and it
            // would never see why. No key has been checked yet, so for no longer than a
            // 401's body is read.
            let body = axum::body::to_bytes(req.into_body(), state.body_limit);
            let _ = tokio::time::timeout(sessions::UNKNOWN_LINGER, body).await;
            e.closing().into_response()
        }
        None => next.run(req).await,
    }
}

/// The first query parameter of `query` that is not UTF-8 text, as a 400 naming it.
fn query_problem(query: &str) -> Option<ApiError> {
    let decode = |s: &str| {
        let s = s.replace('+', " ");
        percent_encoding::percent_decode_str(&s)
            .decode_utf8()
            .map(|c| c.into_owned())
    };
    query.split('&').find_map(|pair| {
        let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
        let bad = |what: &str| {
            let name = String::from_utf8_lossy(
                &percent_encoding::percent_decode_str(k).collect::<Vec<u8>>(),
            )
            .into_owned();
            ApiError::bad_request(format!(
                "query parameter {name}: its {what} is not UTF-8 once percent-decoded \
                 (a byte such as %FF is no character); send text as UTF-8, percent-encoded"
            ))
        };
        match (decode(k), decode(v)) {
            (Err(_), _) => Some(bad("name")),
            (_, Err(_)) => Some(bad("value")),
            _ => None,
        }
    })
}

async fn not_found(uri: Uri) -> ApiError {
    ApiError::not_found(format!(
        "no route {}; the API is under /v1 (see openapi.yaml)",
        uri.path()
    ))
}

async fn method_not_allowed(table: Table, method: Method, uri: Uri) -> ApiError {
    let allowed: Vec<String> = table
        .iter()
        .filter(|(_, p)| path_matches(p, uri.path()))
        .map(|(m, _)| m.to_string())
        .collect();
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!(
            "{method} is not allowed on {}; allowed: {}",
            uri.path(),
            allowed.join(", ")
        ),
    )
}

/// Does `path` match the route `pattern` (`{x}` matches one segment)?
fn path_matches(pattern: &str, path: &str) -> bool {
    let (p, q): (Vec<_>, Vec<_>) = (pattern.split('/').collect(), path.split('/').collect());
    p.len() == q.len()
        && p.iter()
            .zip(&q)
            .all(|(a, b)| a == b || (a.starts_with('{') && a.ends_with('}') && !b.is_empty()))
}

/// `GET /healthz`: a readiness answer. 200 when the service can accept work, which needs a
/// database that takes a write; 503 saying why when it cannot. The write is probed in the
/// background every second (`crate::readiness`), so this answers at once.
async fn healthz(State(state): State<AppState>) -> ApiResult<Json<Value>> {
    state.readiness.answer().map_err(|e| {
        ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            format!("the service cannot accept work: {e}"),
        )
    })?;
    Ok(Json(json!({"status": "ok"})))
}

/// `GET /metrics`: the OpenMetrics text Prometheus scrapes. Unauthenticated, as scrapers
/// expect; it shows counts and durations only, nothing of any owner's sessions.
async fn metrics(State(state): State<AppState>) -> ApiResult<Response> {
    let body = state.telemetry.render(&state.store).await?;
    Ok((
        [(axum::http::header::CONTENT_TYPE, telemetry::CONTENT_TYPE)],
        body,
    )
        .into_response())
}

#[cfg(test)]
mod tests {
    use super::path_matches;

    #[test]
    fn a_query_must_be_utf8_once_decoded() {
        assert!(super::query_problem("name=caf%C3%A9&device=a+b").is_none());
        assert!(super::query_problem("flag&x=").is_none());
        let e = super::query_problem("limit=2&name=%FF").unwrap();
        assert!(e.detail.contains("parameter name:"), "{}", e.detail);
        assert!(
            super::query_problem("%C3=1")
                .unwrap()
                .detail
                .contains("name is not")
        );
    }

    #[test]
    fn patterns() {
        assert!(path_matches("/v1/sessions/{id}", "/v1/sessions/abc"));
        assert!(!path_matches("/v1/sessions/{id}", "/v1/sessions/abc/x"));
        assert!(!path_matches("/v1/sessions/{id}", "/v1/sessions/"));
        assert!(path_matches("/v1/sessions", "/v1/sessions"));
    }
}
