//! The API's one error type: every failure is an RFC 9457 `application/problem+json` body.
//! The cause of a 5xx is logged, never shown.

use crate::store::StoreError;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

pub const PROBLEM_JSON: &str = "application/problem+json";

#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub detail: String,
    /// Set for 401: the `WWW-Authenticate` challenge.
    challenge: bool,
    /// Answered before the request body was read: the connection cannot carry another
    /// request, so say `Connection: close` rather than let a client reuse it.
    close: bool,
}

/// RFC 9457 §3.1. With `type` left as `about:blank`, `title` is the status phrase (§4.2.1).
#[derive(Serialize)]
struct Problem<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    title: &'a str,
    status: u16,
    detail: &'a str,
}

impl ApiError {
    pub fn new(status: StatusCode, detail: impl Into<String>) -> Self {
        Self {
            status,
            detail: detail.into(),
            challenge: false,
            close: false,
        }
    }
    /// The same error, with `Connection: close` (see `close`).
    pub fn closing(self) -> Self {
        Self {
            close: true,
            ..self
        }
    }
    pub fn bad_request(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, detail)
    }
    pub fn not_found(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, detail)
    }
    pub fn unauthorized(detail: impl Into<String>) -> Self {
        Self {
            challenge: true,
            ..Self::new(StatusCode::UNAUTHORIZED, detail)
        }
    }
    /// A failure the user cannot act on: logged with its cause, shown as a bare 500.
    pub fn internal(cause: impl std::fmt::Display) -> Self {
        tracing::error!("internal error: {cause}");
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "the server failed to answer this request; it has been logged, try again later",
        )
    }

    /// The server's storage is full (507, RFC 4918 §11.5): not the request's fault, and
    /// nothing of it was kept. The cause is logged; the detail says what the caller can do.
    pub fn storage_full(cause: impl std::fmt::Display) -> Self {
        tracing::error!("storage is full: {cause}");
        Self::new(
            StatusCode::INSUFFICIENT_STORAGE,
            "the server's storage is full: nothing of this request was stored; try again once \
             its operator has made room",
        )
    }

    /// A session that is not there or not the caller's: the same answer for both.
    pub fn no_session(id: &str) -> Self {
        Self::not_found(format!("no session {id:?} for this API key"))
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NotFound => Self::not_found("not found"),
            StoreError::Conflict(m) => Self::new(StatusCode::CONFLICT, m),
            StoreError::Full(cause) => Self::storage_full(cause),
            e @ StoreError::Other(_) => Self::internal(e),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = Problem {
            kind: "about:blank",
            title: self.status.canonical_reason().unwrap_or("Error"),
            status: self.status.as_u16(),
            detail: &self.detail,
        };
        let json = serde_json::to_vec(&body).unwrap_or_default();
        let mut resp = (self.status, json).into_response();
        let h = resp.headers_mut();
        h.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        if self.challenge {
            h.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        if self.close {
            h.insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        resp
    }
}

pub type ApiResult<T> = Result<T, ApiError>;
