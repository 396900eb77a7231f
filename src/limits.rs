//! What one outsider may hold of the server: how long a connection may take over its headers
//! and its body, how many connections there are at once, and how many WebSockets one key has
//! open. Without these a client that sends half its headers, a body at a byte a second, or
//! nothing at all held its socket for ever, and a few hundred of them used up the process's
//! file descriptors (issue 14).
//!
//! [`serve`] is the accept loop: axum's own has no timeouts, so connections are served here
//! with hyper's HTTP/1 server, as axum's loop does, with its header timer and a count.

use crate::api::error::ApiError;
use axum::Router;
use axum::body::Body;
use axum::http::StatusCode;
use hyper::body::{Frame, Incoming, SizeHint};
use hyper_util::rt::{TokioIo, TokioTimer};
use std::collections::HashMap;
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, ready};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, watch};

/// A request body must bring this many bytes (or its end) every `body_timeout`: a slow link
/// does (16 KiB in 30 s is half a kilobyte a second), a client trickling a byte a second does
/// not.
pub const BODY_PROGRESS: usize = 16 << 10;

/// The limits, as `pednav serve` takes them.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Time for a request's headers, from the connection's opening or the end of the answer
    /// before: so it is also how long an idle keep-alive connection is kept.
    pub header_timeout: Duration,
    /// Time a request body may take to bring [`BODY_PROGRESS`] more bytes; past it the request
    /// is cut off (408), and nothing of it is stored.
    pub body_timeout: Duration,
    /// Connections at once, WebSockets included; one more is answered 503 and closed.
    pub max_connections: usize,
    /// WebSockets (devices and watchers) one key has open at once; one more is answered 429.
    pub sockets_per_key: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            // Headers come in one packet; 20 s allows for a bad mobile link, and a phone
            // between requests reconnects at no cost.
            header_timeout: Duration::from_secs(20),
            body_timeout: Duration::from_secs(30),
            // Within the usual soft limit of 1024 open files, with room for the database.
            max_connections: 960,
            // The README's live load runs 200 devices on one key.
            sockets_per_key: 256,
        }
    }
}

/// The answer to a connection over `max_connections`, written before the request is read.
const BUSY: &[u8] = b"HTTP/1.1 503 Service Unavailable\r\n\
content-type: application/problem+json\r\n\
retry-after: 1\r\n\
connection: close\r\n\
content-length: 151\r\n\r\n\
{\"type\":\"about:blank\",\"title\":\"Service Unavailable\",\"status\":503,\"detail\":\"the server holds as many connections as it takes (serve --max-connections)\"}";

/// Serve `app` on `listener` until `shutdown` completes, then let each connection finish its
/// request and wait for them (WebSockets, handed over at their upgrade, are not waited for).
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: Limits,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let (stop_tx, stop_rx) = watch::channel(false);
    // Every connection task holds a receiver of this; all dropped = all finished.
    let (done_tx, done_rx) = watch::channel(());
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let (tcp, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of file descriptors, mostly: wait rather than spin.
                    tracing::warn!("accepting a connection: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            tokio::spawn(refuse(tcp));
            continue;
        };
        // Without TCP_NODELAY a small message written while the previous one is still
        // unacked (a live ack after a position) may wait for the peer's delayed ACK, 40 ms or
        // more on Linux.
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::debug!("TCP_NODELAY on an incoming connection: {e}");
        }
        let io = TokioIo::new(Counted {
            tcp,
            _slot: slot,
            rewrite: None,
        });
        let app = app.clone();
        let body_timeout = limits.body_timeout;
        let service = hyper::service::service_fn(move |req: hyper::Request<Incoming>| {
            let req = req.map(|b| Body::new(Progress::new(b, body_timeout)));
            tower::ServiceExt::oneshot(app.clone(), req)
        });
        let mut stop = stop_rx.clone();
        let done = done_rx.clone();
        let header_timeout = limits.header_timeout;
        tokio::spawn(async move {
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(header_timeout)
                .serve_connection(io, service)
                .with_upgrades();
            let mut conn = std::pin::pin!(conn);
            tokio::select! {
                r = conn.as_mut() => {
                    if let Err(e) = r {
                        tracing::debug!("connection from {peer}: {e}");
                    }
                }
                // (The guard `wait_for` returns is not `Send`: dropped in here.)
                () = async { drop(stop.wait_for(|s| *s).await) } => {
                    conn.as_mut().graceful_shutdown();
                    if let Err(e) = conn.await {
                        tracing::debug!("connection from {peer}: {e}");
                    }
                }
            }
            drop(done);
        });
    }
    drop(listener);
    let _ = stop_tx.send(true);
    drop(done_rx);
    done_tx.closed().await;
    Ok(())
}

/// Answer a connection over the cap 503, briefly, and close it.
async fn refuse(mut tcp: TcpStream) {
    let _ = tokio::time::timeout(Duration::from_secs(1), tcp.write_all(BUSY)).await;
    let _ = tcp.shutdown().await;
}

/// A connection and its slot among `max_connections`: the slot is given back when the socket
/// is dropped, so a WebSocket (which keeps the socket after its upgrade) holds one too.
struct Counted {
    tcp: TcpStream,
    _slot: OwnedSemaphorePermit,
    /// hyper's own answer to a request it could not parse, being written in its place as
    /// problem+json: the bytes, how many are written, and how long hyper's answer was.
    rewrite: Option<(Vec<u8>, usize, usize)>,
}

/// The answers hyper writes itself, before any request reaches the app, to a request it
/// cannot parse (`role::Server::on_error`): a status line, `connection: close`,
/// `content-length: 0` and `date`, and no body. The contract says every error is
/// problem+json, and hyper has no hook for these, so the connection writes its own answer in
/// their place (the app's answers always have a content type, so cannot match).
const HYPER_ANSWERS: [(&str, &str); 3] = [
    (
        "HTTP/1.1 400 Bad Request\r\n",
        "the request line or a header is not valid HTTP/1.1",
    ),
    (
        "HTTP/1.1 414 URI Too Long\r\n",
        "the request target is longer than the server reads (64 KiB)",
    ),
    (
        "HTTP/1.1 431 Request Header Fields Too Large\r\n",
        "the request's headers are more than the server reads (100 headers, about 400 KiB \
         with the request line)",
    ),
];

/// `head`, if it is one of hyper's own bodiless error answers, as problem+json.
fn problem_for(head: &[u8]) -> Option<Vec<u8>> {
    let text = std::str::from_utf8(head).ok()?;
    let (line, detail) = HYPER_ANSWERS
        .iter()
        .find(|(line, _)| text.starts_with(line))?;
    let lower = text.to_ascii_lowercase();
    if !text.ends_with("\r\n\r\n")
        || !lower.contains("\r\ncontent-length: 0\r\n")
        || lower.contains("\r\ncontent-type:")
    {
        return None;
    }
    let status: u16 = line[9..12].parse().ok()?;
    let title = line[13..line.len() - 2].to_string();
    let body = serde_json::json!({
        "type": "about:blank",
        "title": title,
        "status": status,
        "detail": detail,
    })
    .to_string();
    Some(
        format!(
            "{}content-type: {}\r\nconnection: close\r\ncontent-length: {}\r\n\r\n{body}",
            line,
            crate::api::error::PROBLEM_JSON,
            body.len()
        )
        .into_bytes(),
    )
}

impl Counted {
    /// Write what is left of the answer put in place of hyper's; then report hyper's `len`
    /// bytes as written.
    fn poll_rewrite(&mut self, cx: &mut Context<'_>) -> Poll<std::io::Result<usize>> {
        while let Some((bytes, done, len)) = &mut self.rewrite {
            if *done == bytes.len() {
                let len = *len;
                self.rewrite = None;
                return Poll::Ready(Ok(len));
            }
            let n = ready!(Pin::new(&mut self.tcp).poll_write(cx, &bytes[*done..]))?;
            if n == 0 {
                return Poll::Ready(Err(std::io::ErrorKind::WriteZero.into()));
            }
            *done += n;
        }
        Poll::Ready(Ok(0))
    }
}

impl AsyncRead for Counted {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().tcp).poll_read(cx, buf)
    }
}

impl AsyncWrite for Counted {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let this = self.get_mut();
        if this.rewrite.is_none()
            && buf.starts_with(b"HTTP/1.1 4")
            && let Some(answer) = problem_for(buf)
        {
            this.rewrite = Some((answer, 0, buf.len()));
        }
        if this.rewrite.is_some() {
            return this.poll_rewrite(cx);
        }
        Pin::new(&mut this.tcp).poll_write(cx, buf)
    }
    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().tcp).poll_flush(cx)
    }
    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().tcp).poll_shutdown(cx)
    }
    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        let this = self.get_mut();
        // hyper's own answers are a head alone, small (slices of it may be empty).
        if this.rewrite.is_none()
            && let Some(first) = bufs.iter().find(|b| !b.is_empty())
            && first.starts_with(b"HTTP/1.1 4")
        {
            let head: Vec<u8> = bufs.iter().flat_map(|b| b.iter().copied()).collect();
            if let Some(answer) = problem_for(&head) {
                this.rewrite = Some((answer, 0, head.len()));
            }
        }
        if this.rewrite.is_some() {
            return this.poll_rewrite(cx);
        }
        Pin::new(&mut this.tcp).poll_write_vectored(cx, bufs)
    }
    fn is_write_vectored(&self) -> bool {
        self.tcp.is_write_vectored()
    }
}

/// A request body that fails when it stops making progress (see [`BODY_PROGRESS`]).
struct Progress {
    inner: Incoming,
    timeout: Duration,
    /// Started at the first read, so a handler that reads the body late is not blamed on
    /// the client.
    deadline: Option<Pin<Box<tokio::time::Sleep>>>,
    /// Bytes since the deadline was last moved.
    since: usize,
}

impl Progress {
    fn new(inner: Incoming, timeout: Duration) -> Self {
        Self {
            inner,
            timeout,
            deadline: None,
            since: 0,
        }
    }
}

/// The error a stalled body ends with; `api::upload` answers it 408.
#[derive(Debug, thiserror::Error)]
#[error(
    "the body stalled: less than {} KiB of it arrived in {} s (serve --body-timeout-s)",
    BODY_PROGRESS >> 10,
    .0.as_secs()
)]
pub struct BodyStalled(pub Duration);

impl hyper::body::Body for Progress {
    type Data = hyper::body::Bytes;
    type Error = Box<dyn std::error::Error + Send + Sync>;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Self::Data>, Self::Error>>> {
        let this = self.get_mut();
        let timeout = this.timeout;
        let deadline = this
            .deadline
            .get_or_insert_with(|| Box::pin(tokio::time::sleep(timeout)));
        match Pin::new(&mut this.inner).poll_frame(cx) {
            Poll::Ready(Some(Ok(frame))) => {
                if let Some(data) = frame.data_ref() {
                    this.since += data.len();
                    if this.since >= BODY_PROGRESS {
                        this.since = 0;
                        deadline
                            .as_mut()
                            .reset(tokio::time::Instant::now() + timeout);
                    }
                }
                Poll::Ready(Some(Ok(frame)))
            }
            Poll::Ready(Some(Err(e))) => Poll::Ready(Some(Err(e.into()))),
            Poll::Ready(None) => Poll::Ready(None),
            Poll::Pending => {
                ready!(deadline.as_mut().poll(cx));
                Poll::Ready(Some(Err(BodyStalled(timeout).into())))
            }
        }
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

/// The WebSockets each key has open, against `sockets_per_key`.
#[derive(Debug)]
pub struct Sockets {
    max: usize,
    open: Mutex<HashMap<i64, usize>>,
}

/// One open WebSocket of a key; dropping it gives the place back.
#[derive(Debug)]
pub struct SocketSlot {
    sockets: Arc<Sockets>,
    owner: i64,
}

impl Sockets {
    /// At most `max` WebSockets a key.
    pub fn new(max: usize) -> Self {
        Self {
            max,
            open: Mutex::default(),
        }
    }

    /// A place for one more WebSocket of `owner`, or 429 if it has its `max` open.
    pub fn claim(self: &Arc<Self>, owner: i64) -> Result<SocketSlot, ApiError> {
        let mut open = self.open.lock().unwrap_or_else(|p| p.into_inner());
        let n = open.entry(owner).or_default();
        if *n >= self.max {
            return Err(ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                format!(
                    "this key has {} WebSockets open, as many as the server takes a key \
                     (serve --max-sockets-per-key): close one first",
                    self.max
                ),
            ));
        }
        *n += 1;
        Ok(SocketSlot {
            sockets: self.clone(),
            owner,
        })
    }
}

impl Drop for SocketSlot {
    fn drop(&mut self) {
        let mut open = self.sockets.open.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(n) = open.get_mut(&self.owner) {
            *n -= 1;
            if *n == 0 {
                open.remove(&self.owner);
            }
        }
    }
}
