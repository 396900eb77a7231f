//! What an upload carries, read from either form `POST /v1/sessions` takes: the walk file as
//! the body with the settings as query parameters, or `multipart/form-data` with a `metadata`
//! part (JSON of the same fields), the `imu` part and an optional `reference` track. Both end
//! in one [`Upload`], checked the same way.

use super::error::{ApiError, ApiResult};
use crate::settings::{self, Labels, SettingError, Settings, Source};
use crate::store::{Staged, Store, hex};
use axum::body::{Body, Bytes};
use axum::extract::Multipart;
use axum::extract::multipart::MultipartError;
use axum::http::{HeaderMap, StatusCode, header};
use ingest::{Caller, SampleReader, read_reference};
use serde_json::{Map, Value};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::io::Write;
use std::sync::{Arc, Mutex};

/// Longest `Idempotency-Key` accepted.
const MAX_IDEMPOTENCY_KEY: usize = 255;

/// The body forms of a raw upload; `multipart/form-data` is the other form.
const RAW_TYPES: [&str; 5] = [
    "application/octet-stream",
    "application/zip",
    "text/csv",
    "text/plain",
    "",
];
const MULTIPART: &str = "multipart/form-data";

/// An upload's settings, parsed and checked.
#[derive(Debug, Clone)]
pub struct Parsed {
    pub settings: Settings,
    pub labels: Labels,
    /// What the caller gave (labels included; `null`s left out), typed as the JSON of
    /// settings: the session's `params`, for a reprocess to lay its changes over.
    pub given: Map<String, Value>,
}

fn refused(e: SettingError) -> ApiError {
    ApiError::bad_request(e.to_string())
}

/// Parse and check the settings `given` by `from`.
pub fn parse_settings(from: Source, mut given: Map<String, Value>) -> ApiResult<Parsed> {
    let (settings, labels) = settings::parse(from, &given).map_err(refused)?;
    given.retain(|_, v| !v.is_null());
    Ok(Parsed {
        settings,
        labels,
        given,
    })
}

/// The settings of a raw upload: its query parameters (name, value as sent). `fit_heading`
/// is refused by name: only a multipart upload carries a reference track.
pub fn query_settings(params: &BTreeMap<String, String>) -> ApiResult<Parsed> {
    if params.contains_key("fit_heading") {
        return Err(no_reference(
            "query parameter fit_heading",
            "only a multipart upload carries one: give fit_heading in its metadata part beside \
             the reference part",
        ));
    }
    parse_settings(
        Source::Query,
        settings::from_query(params).map_err(refused)?,
    )
}

/// The settings of a reprocess: the stored `params` with `changes` laid over them (a `null`
/// removes a setting, so it takes its default; for a label, removes the label).
pub fn reprocess_settings(stored: &str, changes: &Map<String, Value>) -> ApiResult<Parsed> {
    let mut given = settings::stored_given(stored).map_err(ApiError::internal)?;
    for (k, v) in changes {
        match v {
            Value::Null => given.remove(k),
            v => given.insert(k.clone(), v.clone()),
        };
    }
    parse_settings(Source::Reprocess, given)
}

/// A JSON object of settings, as the `metadata` part and the reprocess body hold.
pub fn settings_object(from: Source, bytes: &[u8]) -> ApiResult<serde_json::Map<String, Value>> {
    let what = match from {
        Source::Metadata => "the metadata part",
        _ => "the body",
    };
    match serde_json::from_slice::<Value>(bytes) {
        Ok(Value::Object(m)) => Ok(m),
        Ok(_) => Err(ApiError::bad_request(format!(
            "{what} must be a JSON object of settings, e.g. {{\"rotation\": \"auto\"}}"
        ))),
        Err(e) => Err(ApiError::bad_request(format!(
            "{what} is not JSON: {e} (line {}, column {})",
            e.line(),
            e.column()
        ))),
    }
}

/// A whole upload, read and checked, ready to store: the walk file already in chunks.
#[derive(Debug)]
pub struct Upload {
    pub parsed: Parsed,
    pub body: Staged,
    pub reference: Option<Vec<u8>>,
}

impl Upload {
    /// SHA-256 of everything that decides the session: the settings as given, the walk and
    /// the reference. Two requests with one `Idempotency-Key` must agree on it. The walk
    /// enters by its length and its own SHA-256, taken as it streamed in. (Hashes stored
    /// before uploads were streamed hashed the walk itself, and those stored before the
    /// settings had one type hashed them as query text: a retry across either upgrade with
    /// the same key is refused as a different upload, 422.)
    pub fn request_hash(&self) -> String {
        let mut h = Sha256::new();
        let params = serde_json::to_vec(&self.parsed.given).unwrap_or_default();
        h.update((params.len() as u64).to_le_bytes());
        h.update(&params);
        h.update(self.body.size.to_le_bytes());
        // Taken whenever an `Idempotency-Key` is given (`stage`'s `hashed`), the only time
        // this hash is asked for; as it always entered, so that stored hashes still match.
        if let Some(d) = &self.body.digest {
            h.update(d);
        }
        match &self.reference {
            None => h.update([0]),
            Some(r) => {
                h.update([1]);
                h.update((r.len() as u64).to_le_bytes());
                h.update(r);
            }
        }
        hex(&h.finalize())
    }
}

/// The `Idempotency-Key` header, if sent: 1 to 255 visible ASCII characters.
pub fn idempotency_key(headers: &HeaderMap) -> ApiResult<Option<String>> {
    let Some(v) = headers.get("idempotency-key") else {
        return Ok(None);
    };
    let bad = || {
        ApiError::bad_request(format!(
            "the Idempotency-Key header must be 1 to {MAX_IDEMPOTENCY_KEY} visible ASCII \
             characters (a UUID, say)"
        ))
    };
    let s = v.to_str().map_err(|_| bad())?.trim();
    if s.is_empty() || s.len() > MAX_IDEMPOTENCY_KEY || !s.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(bad());
    }
    Ok(Some(s.to_string()))
}

/// The `Content-Type` as given, and its essence in lower case: `multipart/form-data` of
/// `multipart/form-data; boundary=x`.
pub fn media_type(headers: &HeaderMap) -> (String, String) {
    let given = headers
        .get(header::CONTENT_TYPE)
        .map(|v| v.to_str().unwrap_or("?"))
        .unwrap_or("")
        .to_string();
    let e = given
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    (given, e)
}

/// Is the body `multipart/form-data`? Refuses any media type neither form takes (415).
pub fn is_multipart(headers: &HeaderMap) -> ApiResult<bool> {
    let (given, e) = media_type(headers);
    if e == MULTIPART {
        return Ok(true);
    }
    if RAW_TYPES.contains(&e.as_str()) {
        return Ok(false);
    }
    Err(ApiError::new(
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
        format!(
            "Content-Type {given:?} is not accepted: send the walk file itself as the body \
             (application/octet-stream, application/zip, text/csv or text/plain) with the \
             settings as query \
             parameters, or multipart/form-data with parts metadata, imu and reference"
        ),
    ))
}

/// Whether the client sent `Expect: 100-continue` (RFC 9110 §10.1.1): it holds the body back
/// until the server reads it, so an answer before that reaches it without a body in flight.
pub fn expects_continue(headers: &HeaderMap) -> bool {
    headers.get_all(header::EXPECT).iter().any(|v| {
        v.to_str()
            .is_ok_and(|v| v.trim().eq_ignore_ascii_case("100-continue"))
    })
}

/// The `Content-Encoding` of an upload's body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Identity,
    Gzip,
}

/// The body's `Content-Encoding`: none or `identity`, or `gzip` (decoded as it arrives);
/// anything else is refused, 415 (RFC 9110 §8.4.1): the upload's handler reads and drops the
/// body first unless the client waits for `100 Continue` ([`expects_continue`]).
pub fn content_encoding(headers: &HeaderMap) -> ApiResult<Encoding> {
    let mut coding = Encoding::Identity;
    for v in headers.get_all(header::CONTENT_ENCODING) {
        for c in v.to_str().unwrap_or("?").split(',') {
            match c.trim().to_ascii_lowercase().as_str() {
                "" | "identity" => {}
                "gzip" | "x-gzip" if coding == Encoding::Identity => coding = Encoding::Gzip,
                other => {
                    return Err(ApiError::new(
                        StatusCode::UNSUPPORTED_MEDIA_TYPE,
                        format!(
                            "Content-Encoding {other:?} is not accepted: send the body as is, \
                             or compressed once with gzip (Content-Encoding: gzip)"
                        ),
                    )
                    .closing());
                }
            }
        }
    }
    Ok(coding)
}

/// Compressed bytes handed to the gzip decoder at a time. Deflate expands at most about
/// 1032:1, so one slice decodes to about 1 MiB at most, and a bomb is stopped at the limit
/// with no more than that in memory.
const GZ_SLICE: usize = 1024;

/// The request body as it arrives, decoded if it is gzip, counted against the upload limit
/// (the decoded size is what counts): a few frames in memory at a time, never the whole.
pub struct BodyReader {
    body: Body,
    gz: Option<flate2::write::GzDecoder<Vec<u8>>>,
    /// A compressed frame being fed to the decoder, and how far.
    pending: Bytes,
    fed: usize,
    total: usize,
    /// Bytes as they came, before decoding.
    raw: usize,
    limit: usize,
    gzip: bool,
    done: bool,
}

impl BodyReader {
    pub fn new(body: Body, encoding: Encoding, limit: usize) -> Self {
        Self {
            body,
            gz: (encoding == Encoding::Gzip).then(|| flate2::write::GzDecoder::new(Vec::new())),
            pending: Bytes::new(),
            fed: 0,
            total: 0,
            raw: 0,
            limit,
            gzip: encoding == Encoding::Gzip,
            done: false,
        }
    }

    /// The next bytes of the (decoded) body; `None` at its end.
    pub async fn next(&mut self) -> ApiResult<Option<Bytes>> {
        use http_body_util::BodyExt;
        loop {
            if self.done {
                return Ok(None);
            }
            if let Some(gz) = &mut self.gz
                && self.fed < self.pending.len()
            {
                let end = (self.fed + GZ_SLICE).min(self.pending.len());
                let slice = &self.pending[self.fed..end];
                self.fed = end;
                if let Err(e) = gz.write_all(slice) {
                    self.done = true;
                    self.discard_rest().await;
                    return Err(not_gzip(&e));
                }
                let out = std::mem::take(gz.get_mut());
                if out.is_empty() {
                    continue;
                }
                let counted = self.count(out.into());
                if counted.is_err() {
                    self.discard_rest().await;
                }
                return counted.map(Some);
            }
            match self.body.frame().await {
                None => {
                    self.done = true;
                    return match self.gz.take() {
                        None => Ok(None),
                        Some(mut gz) => {
                            // A stream cut short is not a body: `try_finish` refuses one
                            // whose trailer (CRC and length) has not come, or does not match.
                            if let Err(e) = gz.try_finish() {
                                return Err(not_gzip(&e));
                            }
                            let out = std::mem::take(gz.get_mut());
                            if out.is_empty() {
                                Ok(None)
                            } else {
                                self.count(out.into()).map(Some)
                            }
                        }
                    };
                }
                Some(Err(e)) => {
                    self.done = true;
                    return Err(read_error(&e, self.limit));
                }
                Some(Ok(frame)) => {
                    let Ok(data) = frame.into_data() else {
                        continue;
                    };
                    self.raw += data.len();
                    if self.gz.is_some() {
                        self.pending = data;
                        self.fed = 0;
                    } else if !data.is_empty() {
                        return self.count(data).map(Some);
                    }
                }
            }
        }
    }

    fn count(&mut self, data: Bytes) -> ApiResult<Bytes> {
        self.total += data.len();
        if self.total > self.limit {
            self.done = true;
            return Err(if self.gzip {
                too_large_decoded(self.limit)
            } else {
                too_large(self.limit).closing()
            });
        }
        Ok(data)
    }

    /// After a gzip body is refused (not gzip, or too large decoded): read the compressed
    /// bytes still coming and drop them, while they stay within the limit, so the client
    /// hears why rather than a reset while it sends (a bomb is refused from its decoded size
    /// long before its compressed end). Past the limit, or on an error, it stops: the answer
    /// closes the connection then.
    async fn discard_rest(&mut self) {
        use http_body_util::BodyExt;
        while self.raw <= self.limit {
            match self.body.frame().await {
                Some(Ok(frame)) => {
                    if let Ok(data) = frame.into_data() {
                        self.raw += data.len();
                    }
                }
                None | Some(Err(_)) => return,
            }
        }
    }

    /// Read to the end and drop it all: a request refused before its body was read still
    /// has its body read, so that the client hears why (an answer sent while it is still
    /// sending breaks its connection). An error of the body itself (too large, stalled)
    /// comes first.
    pub async fn drain(mut self) -> ApiResult<()> {
        while self.next().await?.is_some() {}
        Ok(())
    }

    /// The body as a stream for the multipart reader; its first error is kept in `fault`,
    /// for [`multipart_error`] to answer with.
    fn into_stream(
        self,
        fault: Arc<Mutex<Option<ApiError>>>,
    ) -> impl futures_util::Stream<Item = Result<Bytes, BodyFault>> + Send {
        futures_util::stream::unfold(self, move |mut r| {
            let fault = fault.clone();
            async move {
                match r.next().await {
                    Ok(Some(b)) => Some((Ok(b), r)),
                    Ok(None) => None,
                    Err(e) => {
                        if let Ok(mut f) = fault.lock() {
                            f.get_or_insert(e);
                        }
                        Some((Err(BodyFault), r))
                    }
                }
            }
        })
    }
}

/// The body could not be read; what was wrong is in the reader's `fault`.
#[derive(Debug, thiserror::Error)]
#[error("the body could not be read")]
pub struct BodyFault;

/// 422, as for any body that is not a readable walk (`check_files`): the request is
/// well-formed HTTP and its header is one the server takes; the content is what cannot be read.
fn not_gzip(e: &std::io::Error) -> ApiError {
    ApiError::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        format!(
            "the walk file cannot be read: the body is labelled Content-Encoding: gzip but is \
             not a gzip stream ({e}); send it compressed with gzip, or without the \
             Content-Encoding header"
        ),
    )
}

/// 413 for a gzip body whose decoded bytes pass the limit.
fn too_large_decoded(limit: usize) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        format!(
            "the upload, decoded from gzip, is larger than this server's limit of {limit} bytes \
             (serve --max-upload-mib); the decoded size is what counts"
        ),
    )
    .closing()
}

/// What an error reading the body means to the client.
fn read_error(e: &(dyn std::error::Error + 'static), limit: usize) -> ApiError {
    let mut source: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(err) = source {
        if err.is::<http_body_util::LengthLimitError>() {
            return too_large(limit).closing();
        }
        if let Some(stalled) = err.downcast_ref::<crate::limits::BodyStalled>() {
            return ApiError::new(StatusCode::REQUEST_TIMEOUT, stalled.to_string()).closing();
        }
        source = err.source();
    }
    ApiError::bad_request(format!("the body could not be read: {e}"))
}

/// Stream the walk file from `reader` into chunks in `store`, its SHA-256 taken if `hashed`
/// (for an `Idempotency-Key`).
pub async fn stage(store: &Store, mut reader: BodyReader, hashed: bool) -> ApiResult<Staged> {
    let mut w = store.blob_writer(hashed).await?;
    while let Some(data) = reader.next().await? {
        if let Err(e) = w.write(&data).await {
            // A full disk (507) or a failing one: what was written goes (the writer's drop
            // deletes it), and the rest of the body is read and dropped within the limit
            // before the answer, as for every refusal, so the client hears why rather than a
            // broken pipe (the full-disk test lost that race about one run in six).
            drop(w);
            let _ = reader.drain().await;
            return Err(e.into());
        }
    }
    Ok(w.finish().await?)
}

pub fn too_large(limit: usize) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        format!(
            "the upload is larger than this server's limit of {limit} bytes (serve \
             --max-upload-mib)"
        ),
    )
}

/// Read a small body whole (a reprocess's settings), refusing one over the limit. A declared
/// `Content-Length` over it is refused before a byte is read, so a client that sent
/// `Expect: 100-continue` (curl does for large files) hears 413 without sending the file.
pub async fn read_body(headers: &HeaderMap, body: Body, limit: usize) -> ApiResult<Vec<u8>> {
    check_declared_length(headers, limit)?;
    match axum::body::to_bytes(body, limit).await {
        Ok(b) => Ok(b.to_vec()),
        Err(e) => Err(read_error(&e, limit)),
    }
}

pub fn check_declared_length(headers: &HeaderMap, limit: usize) -> ApiResult<()> {
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > limit as u64) {
        return Err(too_large(limit).closing());
    }
    Ok(())
}

fn multipart_error(e: MultipartError, limit: usize, fault: &Mutex<Option<ApiError>>) -> ApiError {
    if let Some(f) = fault.lock().ok().and_then(|mut f| f.take()) {
        return f;
    }
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        return too_large(limit);
    }
    ApiError::bad_request(format!(
        "the multipart body cannot be read: {}",
        e.body_text()
    ))
}

/// Read a `multipart/form-data` upload from `reader` (the request's headers in `parts`):
/// parts `metadata` (optional JSON object of settings), `imu` (the walk file) and `reference`
/// (optional track), each at most once, in any order. The `imu` part streams into chunks in
/// `store`; the other two are read whole (the reference track is parsed whole to be checked).
/// Settings may also come as query parameters (`query`); where both give one, the metadata's
/// wins.
pub async fn read_multipart(
    parts: axum::http::request::Parts,
    reader: BodyReader,
    store: &Store,
    limit: usize,
    query: BTreeMap<String, String>,
    hashed: bool,
) -> ApiResult<Upload> {
    use axum::extract::FromRequest;
    let fault = Arc::new(Mutex::new(None));
    let req = axum::extract::Request::from_parts(
        parts,
        Body::from_stream(reader.into_stream(fault.clone())),
    );
    let mut form = Multipart::from_request(req, &())
        .await
        .map_err(|e| ApiError::bad_request(format!("multipart body: {}", e.body_text())))?;
    let parts = match read_parts(&mut form, store, limit, hashed, &fault).await {
        Ok(parts) => parts,
        Err(e) => {
            // A part refused (or the disk full under it), the body itself sound: the rest is
            // read and dropped within the limit first, as for every refusal, so the client
            // hears why. An error of the body (too large, stalled) cannot be read past.
            if fault.lock().is_ok_and(|f| f.is_none()) {
                while let Ok(Some(mut field)) = form.next_field().await {
                    while let Ok(Some(_)) = field.chunk().await {}
                }
            }
            return Err(e);
        }
    };
    let (metadata, imu, reference) = parts;
    let Some(body) = imu else {
        return Err(ApiError::bad_request(
            "the multipart body has no imu part: it carries the walk file",
        ));
    };
    let mut given = settings::from_query(&query).map_err(refused)?;
    if let Some(m) = metadata {
        // The metadata's value wins over the query's; its `null` is "not given here".
        for (k, v) in settings_object(Source::Metadata, &m)? {
            if !v.is_null() {
                given.insert(k, v);
            }
        }
    }
    Ok(Upload {
        parsed: parse_settings(Source::Metadata, given)?,
        body,
        reference,
    })
}

/// The parts of a multipart upload, as [`read_multipart`] reads them: the metadata, the walk
/// (streamed into the store) and the reference track.
type Parts = (Option<Vec<u8>>, Option<Staged>, Option<Vec<u8>>);

async fn read_parts(
    form: &mut Multipart,
    store: &Store,
    limit: usize,
    hashed: bool,
    fault: &Mutex<Option<ApiError>>,
) -> ApiResult<Parts> {
    let (mut metadata, mut imu, mut reference) = (None, None::<Staged>, None);
    while let Some(mut field) = form
        .next_field()
        .await
        .map_err(|e| multipart_error(e, limit, fault))?
    {
        let name = field.name().unwrap_or("").to_string();
        let slot = match name.as_str() {
            "metadata" => &mut metadata,
            "imu" => {
                if imu.is_some() {
                    return Err(ApiError::bad_request("multipart part \"imu\": given twice"));
                }
                let mut w = store.blob_writer(hashed).await?;
                while let Some(chunk) = field
                    .chunk()
                    .await
                    .map_err(|e| multipart_error(e, limit, fault))?
                {
                    w.write(&chunk).await?;
                }
                imu = Some(w.finish().await?);
                continue;
            }
            "reference" => &mut reference,
            "" => {
                return Err(ApiError::bad_request(
                    "a multipart part has no name; the parts are metadata, imu and reference",
                ));
            }
            other => {
                return Err(ApiError::bad_request(format!(
                    "multipart part {other:?}: unknown; the parts are metadata, imu and \
                     reference"
                )));
            }
        };
        if slot.is_some() {
            return Err(ApiError::bad_request(format!(
                "multipart part {name:?}: given twice"
            )));
        }
        let bytes = field
            .bytes()
            .await
            .map_err(|e| multipart_error(e, limit, fault))?;
        *slot = Some(bytes.to_vec());
    }
    Ok((metadata, imu, reference))
}

/// Query parameters as settings, each name at most once.
pub fn query_params(pairs: Vec<(String, String)>) -> ApiResult<BTreeMap<String, String>> {
    let mut params = BTreeMap::new();
    for (k, v) in pairs {
        if params.contains_key(&k) {
            return Err(ApiError::bad_request(format!(
                "query parameter {k}: given twice"
            )));
        }
        params.insert(k, v);
    }
    Ok(params)
}

/// The one rule for `fit_heading` (as for `process --fit-heading`, which needs
/// `--reference`): it needs a reference track to fit against, and asked for without one it is
/// a bad parameter, 400, wherever it is given (query, metadata, reprocess, live `start`).
pub fn no_reference(what: &str, how: &str) -> ApiError {
    ApiError::bad_request(format!(
        "{what}: it needs a reference track to fit against; {how}"
    ))
}

/// The start of a stored walk to check its layout on: what is kept of it in memory
/// ([`crate::store::HEAD`] bytes), cut at its last line end if more follows, so the check
/// never sees a line cut short that the file does not have.
fn head(body: &Staged) -> &[u8] {
    let h = &body.head[..];
    if body.size > h.len() as u64
        && let Some(end) = h.iter().rposition(|&b| b == b'\n')
    {
        return &h[..=end];
    }
    h
}

/// Refuse now what the job would refuse at its first line: a walk of no known layout, or a
/// reference track that cannot be read. A bad line further into the walk fails the job,
/// naming the line; the reference is small and read whole. A zip (a multi-file export) is
/// checked whole when it is all in the head: its files found and their first rows read,
/// decoding at most `limit` bytes (a zip bomb is 413, as a gzip one is); a larger zip's
/// directory is at its end, beyond the head, and the job checks it. CPU-bound for a zip:
/// call it off the async threads.
pub fn check_files(upload: &Upload, limit: usize) -> ApiResult<()> {
    let opts = upload.parsed.settings.ingest_for(Caller::Http);
    let head = head(&upload.body);
    let zip_beyond_head = head.starts_with(b"PK\x03\x04") && upload.body.size > head.len() as u64;
    let checked = if zip_beyond_head {
        Ok(())
    } else {
        SampleReader::with_limit(head, &opts, limit as u64).map(drop)
    };
    if let Err(e) = checked {
        let status = match e.kind {
            ingest::IngestErrorKind::TooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            _ => StatusCode::UNPROCESSABLE_ENTITY,
        };
        return Err(ApiError::new(
            status,
            format!("the walk file cannot be read: {e}"),
        ));
    }
    if let Some(r) = &upload.reference {
        match read_reference(&r[..]) {
            Ok(points) if points.is_empty() => {
                return Err(ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "the reference track has no points",
                ));
            }
            Ok(_) => {}
            Err(e) => {
                return Err(ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    format!("the reference track cannot be read: {e}"),
                ));
            }
        }
    }
    if upload.parsed.settings.fit_heading && upload.reference.is_none() {
        return Err(no_reference(
            "setting fit_heading",
            "send it as the reference part of this multipart upload",
        ));
    }
    Ok(())
}
