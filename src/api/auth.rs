//! `Authorization: Bearer KEY`: the extractor that turns a request into its key's owner id.

use super::AppState;
use super::error::ApiError;
use axum::extract::FromRequestParts;
use axum::http::request::Parts;
use axum::http::{HeaderMap, header};

/// The id of the API key that made the request; every session belongs to one.
#[derive(Debug, Clone, Copy)]
pub struct Owner(pub i64);

impl FromRequestParts<AppState> for Owner {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        owner_of(&parts.headers, state).await.map(Owner)
    }
}

/// The owner of the key in the `Authorization: Bearer KEY` header.
pub async fn owner_of(headers: &HeaderMap, state: &AppState) -> Result<i64, ApiError> {
    {
        let value = headers
            .get(header::AUTHORIZATION)
            .ok_or_else(|| {
                ApiError::unauthorized(
                    "missing Authorization header: send `Authorization: Bearer KEY` with a key \
                     from `pednav keys create`",
                )
            })?
            .to_str()
            .map_err(|_| ApiError::unauthorized("the Authorization header is not ASCII text"))?;
        let key = value
            .split_once(' ')
            .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
            .map(|(_, k)| k.trim())
            .filter(|k| !k.is_empty())
            .ok_or_else(|| {
                ApiError::unauthorized("the Authorization header must be `Bearer KEY`")
            })?;
        match state.store.authenticate(key).await? {
            Some(id) => Ok(id),
            None => Err(ApiError::unauthorized(
                "unknown or revoked API key; create one with `pednav keys create`",
            )),
        }
    }
}
