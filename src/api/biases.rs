//! `GET /v1/sessions/{id}/biases`: the gyro bias estimates over a done session's walk, with
//! their 1σ: the gyro columns of what `pednav process --out` writes to `biases.csv`, thinned
//! as [`crate::jobs::run::BiasSeries`] says. The page plots them.

use super::AppState;
use super::auth::Owner;
use super::error::{ApiError, ApiResult};
use super::track::done_session;
use super::trajectory::{accepts_gzip, gzip};
use crate::store::StoreError;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

pub async fn series(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    done_session(&state, owner, &id).await?;
    let stored = state.store.biases(owner, &id).await.map_err(|e| match e {
        StoreError::NotFound => ApiError::no_session(&id),
        e => e.into(),
    })?;
    let Some(json) = stored else {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!(
                "session {id} was processed before bias estimates were kept: reprocess it \
                 (POST /v1/sessions/{id}/reprocess) to have them"
            ),
        ));
    };
    let mut h = HeaderMap::new();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    h.insert(header::VARY, HeaderValue::from_static("accept-encoding"));
    if accepts_gzip(&headers) {
        h.insert(header::CONTENT_ENCODING, HeaderValue::from_static("gzip"));
        return Ok((h, gzip(json.as_bytes())).into_response());
    }
    Ok((h, json).into_response())
}
