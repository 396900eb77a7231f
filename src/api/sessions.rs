//! `/v1/sessions`: upload a walk, read, list, reprocess and delete sessions.

use super::AppState;
use super::auth::Owner;
use super::dto::{Session, SessionList};
use super::error::{ApiError, ApiResult};
use super::upload::{self, Upload};
use crate::settings::Source;
use crate::store::{
    Batches, Created, Idempotency, NewSession, Raw, Reprocess, SessionFilter, SessionRecord,
    SessionStatus, StoreError, UploadBody, parse_rfc3339, write_live_csv,
};
use axum::Json;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

/// Page size of the list: the default and the most one page can be.
const DEFAULT_LIMIT: u32 = 50;
const MAX_LIMIT: u32 = 200;

type Params = Vec<(String, String)>;

fn query_error(e: QueryRejection) -> ApiError {
    ApiError::bad_request(format!(
        "the query string cannot be read: {}",
        e.body_text()
    ))
}

fn not_found(id: &str) -> impl Fn(StoreError) -> ApiError + '_ {
    move |e| match e {
        StoreError::NotFound => ApiError::no_session(id),
        e => e.into(),
    }
}

/// `202 Accepted` with `Location` and the session.
fn accepted(row: SessionRecord, replayed: bool) -> ApiResult<Response> {
    let location = format!("/v1/sessions/{}", row.id);
    let session = Session::try_from(row)?;
    let mut resp = (
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(session),
    )
        .into_response();
    if replayed {
        resp.headers_mut()
            .insert("idempotent-replayed", HeaderValue::from_static("true"));
    }
    Ok(resp)
}

/// The most of an upload's body read and dropped before a 401: the sockets' buffers and a
/// walk of several minutes, so that a client with a bad key hears why.
const UNKNOWN_DRAIN: usize = 16 << 20;
/// The longest a 401's body is read for (nginx's `lingering_time` is 30 s).
pub const UNKNOWN_LINGER: std::time::Duration = std::time::Duration::from_secs(10);

/// `POST /v1/sessions`: the body is the walk file and the query its settings, or a
/// `multipart/form-data` body carries both (and perhaps a reference track). The upload is
/// committed before the answer.
pub async fn create(
    State(state): State<AppState>,
    owner: Result<Owner, ApiError>,
    query: Result<Query<Params>, QueryRejection>,
    req: Request,
) -> ApiResult<Response> {
    let owner = match owner {
        Ok(Owner(id)) => id,
        Err(e) => {
            // A device whose key was revoked hears 401, not a reset while it sends: up to
            // `UNKNOWN_DRAIN` of the body, for up to `UNKNOWN_LINGER`, is read and dropped
            // first (less than a known key's body may take, as the sender is nobody the
            // server knows: a trickle must not hold the connection for hours).
            let (parts, body) = req.into_parts();
            if !upload::expects_continue(&parts.headers) {
                let limit = state.body_limit.min(UNKNOWN_DRAIN);
                let reader = upload::BodyReader::new(body, upload::Encoding::Identity, limit);
                let _ = tokio::time::timeout(UNKNOWN_LINGER, reader.drain()).await;
            }
            return Err(e);
        }
    };
    // The headers and the query are checked before the body is stored; when they are
    // refused, the body is still read (and dropped) first, whatever else is wrong: an answer
    // sent while the client is still sending breaks its connection, and it would never see
    // why. Only a declared length over the limit is refused before, and an encoding not
    // taken when the client waits for `100 Continue` (it hears why without sending the file).
    let (parts, body) = req.into_parts();
    upload::check_declared_length(&parts.headers, state.body_limit)?;
    let encoding = match upload::content_encoding(&parts.headers) {
        Ok(e) => e,
        Err(e) => {
            if !upload::expects_continue(&parts.headers) {
                // Undecodable, but its bytes can be read and dropped within the limit.
                let raw =
                    upload::BodyReader::new(body, upload::Encoding::Identity, state.body_limit);
                let _ = raw.drain().await;
            }
            return Err(e);
        }
    };
    let reader = upload::BodyReader::new(body, encoding, state.body_limit);
    let checked = (|| -> ApiResult<_> {
        let Query(pairs) = query.map_err(query_error)?;
        let idempotency_key = upload::idempotency_key(&parts.headers)?;
        let query = upload::query_params(pairs)?;
        let settings = if upload::is_multipart(&parts.headers)? {
            if query.contains_key("fit_heading") {
                // Refused by name, as for a raw upload.
                upload::query_settings(&query)?;
            }
            None
        } else {
            Some(upload::query_settings(&query)?)
        };
        Ok((idempotency_key, query, settings))
    })();
    let (idempotency_key, query, settings) = match checked {
        Ok(v) => v,
        Err(e) => {
            reader.drain().await?;
            return Err(e);
        }
    };
    // The walk streams into chunks in the store as it arrives.
    let hashed = idempotency_key.is_some();
    let upload = match settings {
        None => {
            upload::read_multipart(parts, reader, &state.store, state.body_limit, query, hashed)
                .await?
        }
        Some(parsed) => Upload {
            parsed,
            body: upload::stage(&state.store, reader, hashed).await?,
            reference: None,
        },
    };
    let limit = state.body_limit;
    let upload =
        tokio::task::spawn_blocking(move || upload::check_files(&upload, limit).map(|()| upload))
            .await
            .map_err(ApiError::internal)??;
    let idempotency = idempotency_key.map(|key| Idempotency {
        key,
        request_hash: upload.request_hash(),
    });
    let p = upload.parsed;
    let created = state
        .store
        .create_session(
            NewSession {
                owner_key_id: owner,
                settings: serde_json::to_string(&p.settings).map_err(ApiError::internal)?,
                params: serde_json::to_string(&p.given).map_err(ApiError::internal)?,
                latitude_deg: p.settings.latitude_deg,
                longitude_deg: p.settings.longitude_deg,
                height_m: p.settings.height_m,
                name: p.labels.name,
                device: p.labels.device,
                reference: upload.reference,
                idempotency: idempotency.clone(),
            },
            UploadBody::Staged(Box::new(upload.body)),
        )
        .await?;
    match created {
        Created::New(row) => {
            state.queue.notify();
            accepted(row, false)
        }
        Created::Replayed(row) => accepted(row, true),
        Created::KeyReused { id } => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!(
                "Idempotency-Key {:?} was used for session {id} with a different upload; send \
                 a new key with a new upload",
                idempotency.map(|i| i.key).unwrap_or_default()
            ),
        )),
    }
}

/// `POST /v1/sessions/{id}/reprocess`: run the stored upload again. The body (optional) is a
/// JSON object of settings (and labels) laid over the session's (`null` takes a setting
/// back to its default); `202` with the session, queued again.
pub async fn reprocess(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
    req: Request,
) -> ApiResult<Response> {
    let headers = req.headers().clone();
    let (given, essence) = upload::media_type(&headers);
    let body = upload::read_body(&headers, req.into_body(), state.body_limit).await?;
    let changes = if body.is_empty() {
        serde_json::Map::new()
    } else if essence == "application/json" || essence.is_empty() {
        upload::settings_object(Source::Reprocess, &body)?
    } else {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            format!(
                "Content-Type {given:?} is not accepted: send the new settings as \
                 application/json, or no body to run with the same settings"
            ),
        ));
    };
    let row = state
        .store
        .session(owner, &id)
        .await
        .map_err(not_found(&id))?;
    let parsed = upload::reprocess_settings(&row.params, &changes)?;
    if parsed.settings.fit_heading && !state.store.has_reference(&id).await? {
        return Err(upload::no_reference(
            "reprocess field fit_heading",
            &format!("session {id} was uploaded without one"),
        ));
    }
    let row = state
        .store
        .reprocess(
            owner,
            &id,
            Reprocess {
                name: parsed.labels.name,
                device: parsed.labels.device,
                settings: serde_json::to_string(&parsed.settings).map_err(ApiError::internal)?,
                params: serde_json::to_string(&parsed.given).map_err(ApiError::internal)?,
                latitude_deg: parsed.settings.latitude_deg,
                longitude_deg: parsed.settings.longitude_deg,
                height_m: parsed.settings.height_m,
            },
        )
        .await
        .map_err(not_found(&id))?;
    state.queue.notify();
    accepted(row, false)
}

/// `GET /v1/sessions/{id}`.
pub async fn get(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
) -> ApiResult<Json<Session>> {
    let row = state.store.session(owner, &id).await.map_err(|e| match e {
        crate::store::StoreError::NotFound => ApiError::no_session(&id),
        e => e.into(),
    })?;
    Ok(Json(row.try_into()?))
}

/// `GET /v1/sessions/{id}/raw`: the upload, byte for byte; a live walk's samples rendered as
/// CSV (below), which is what they were taken as. An upload in chunks streams a
/// chunk at a time, each read on a connection taken for that statement alone: the response
/// holds a chunk or two in memory, and a small request waits for one chunk's read at most.
pub async fn raw(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    let raw = state
        .store
        .owned_upload(owner, &id)
        .await
        .map_err(not_found(&id))?;
    let octets = [(header::CONTENT_TYPE, "application/octet-stream")];
    Ok(match raw {
        Raw::Whole(body) => (octets, body).into_response(),
        Raw::Live(batches) => {
            (octets, axum::body::Body::from_stream(live_csv(batches))).into_response()
        }
        Raw::Chunks { blob, size } => {
            let store = state.store.clone();
            let chunks = futures_util::stream::unfold(Some(0i64), move |n| {
                let store = store.clone();
                async move {
                    let n = n?;
                    match store.blob_chunk(blob, n).await {
                        Ok(Some(c)) => Some((Ok(axum::body::Bytes::from(c)), Some(n + 1))),
                        Ok(None) => None,
                        // The status is sent: cutting the body short (its length was
                        // declared) is how the client learns of it.
                        Err(e) => {
                            tracing::error!("reading the upload of session {blob}: {e}");
                            Some((Err(e), None))
                        }
                    }
                }
            });
            (
                octets,
                [(header::CONTENT_LENGTH, size.to_string())],
                axum::body::Body::from_stream(chunks),
            )
                .into_response()
        }
    })
}

/// Bytes of CSV text a live walk's `/raw` sends at a time, about.
const LIVE_CSV_CHUNK: usize = 64 * 1024;

/// A live walk's samples as its canonical CSV, rendered as the response goes out: the header,
/// then its batches' rows about [`LIVE_CSV_CHUNK`] bytes at a time. An hour's walk is some
/// 50 MB of text, never whole in memory, and each chunk is a few tens of microseconds of
/// formatting on the runtime's thread; each batch's samples are freed once written.
fn live_csv(
    batches: Batches,
) -> impl futures_util::Stream<Item = Result<axum::body::Bytes, std::convert::Infallible>> {
    let mut batches = batches.into_iter();
    let mut header = true;
    futures_util::stream::iter(std::iter::from_fn(move || {
        let mut out = Vec::with_capacity(LIVE_CSV_CHUNK + LIVE_CSV_CHUNK / 4);
        if std::mem::take(&mut header) {
            // Writing to a Vec cannot fail.
            let _ = ingest::write_canonical_csv_header(&mut out);
        }
        while out.len() < LIVE_CSV_CHUNK {
            let Some((_, blob)) = batches.next() else {
                break;
            };
            write_live_csv(&blob, &mut out);
        }
        (!out.is_empty()).then(|| Ok(axum::body::Bytes::from(out)))
    }))
}

/// `DELETE /v1/sessions/{id}`: the session and everything stored for it; `204`.
pub async fn delete(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
) -> ApiResult<axum::http::StatusCode> {
    state.live.delete(owner, &id).await.map_err(|e| match e {
        crate::store::StoreError::NotFound => ApiError::no_session(&id),
        e => e.into(),
    })?;
    state.trajectories.forget(&id);
    Ok(axum::http::StatusCode::NO_CONTENT)
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ListQuery {
    status: Option<String>,
    device: Option<String>,
    name: Option<String>,
    /// RFC 3339: sessions created at or after this instant, and before this one.
    created_after: Option<String>,
    created_before: Option<String>,
    cursor: Option<String>,
    limit: Option<u32>,
}

fn instant(name: &str, v: Option<&str>) -> ApiResult<Option<i64>> {
    v.map(|s| {
        parse_rfc3339(s).ok_or_else(|| {
            ApiError::bad_request(format!(
                "query parameter {name}: {s:?} is not an RFC 3339 date-time such as \
                 2026-12-12T09:30:00Z"
            ))
        })
    })
    .transpose()
}

/// `GET /v1/sessions`: the caller's sessions, newest first, a page at a time.
pub async fn list(
    State(state): State<AppState>,
    Owner(owner): Owner,
    query: Result<Query<ListQuery>, QueryRejection>,
) -> ApiResult<Json<SessionList>> {
    let Query(q) = query.map_err(query_error)?;
    let status = match q.status.as_deref() {
        None => None,
        Some(s) => Some(SessionStatus::parse(s).ok_or_else(|| {
            ApiError::bad_request(format!(
                "query parameter status: {s:?} is none of live, queued, running, done, failed"
            ))
        })?),
    };
    let limit = q.limit.unwrap_or(DEFAULT_LIMIT);
    if !(1..=MAX_LIMIT).contains(&limit) {
        return Err(ApiError::bad_request(format!(
            "query parameter limit: expected 1 to {MAX_LIMIT}, got {limit}"
        )));
    }
    // A cursor is a session id (hex, as `next_cursor` gives it); anything else would quietly
    // give a page from somewhere.
    if let Some(c) = q.cursor.as_deref()
        && (c.is_empty() || c.len() > 64 || !c.bytes().all(|b| b.is_ascii_hexdigit()))
    {
        return Err(ApiError::bad_request(format!(
            "query parameter cursor: {c:?} is not a cursor; pass the previous page's \
             next_cursor"
        )));
    }
    let rows = state
        .store
        .sessions(
            owner,
            &SessionFilter {
                status,
                device: q.device,
                name: q.name,
                before: q.cursor,
                created_after_ms: instant("created_after", q.created_after.as_deref())?,
                created_before_ms: instant("created_before", q.created_before.as_deref())?,
                limit,
            },
        )
        .await?;
    let next_cursor = (rows.len() == limit as usize)
        .then(|| rows.last().map(|r| r.id.clone()))
        .flatten();
    let sessions = rows
        .into_iter()
        .map(Session::try_from)
        .collect::<Result<_, _>>()?;
    Ok(Json(SessionList {
        sessions,
        next_cursor,
    }))
}
