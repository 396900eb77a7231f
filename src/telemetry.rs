//! What `GET /metrics` shows, in the OpenMetrics text format that Prometheus scrapes: requests
//! by route and status with their durations, job durations by outcome, and the queue's depth
//! by state (read from the database at each scrape, so it is right across restarts and
//! across several servers on one database).

use crate::store::{Store, StoreError};
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;
use std::time::Duration;

/// The media type of the exposition (OpenMetrics 1.0, which Prometheus negotiates and reads).
pub const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

// Every label comes from a closed set, whatever a client sends: a label series is never
// freed, so one made from request text (an invented method, a path) would let anyone grow the
// scrape and the server's memory without bound (issue 14: 20,000 invented methods made
// `/metrics` 415 MB). The method is one of HTTP's own or `other`; the route is a pattern from
// the route table or `unmatched`; the status is one the service itself answers.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RequestLabels {
    method: &'static str,
    /// The route pattern (`/v1/sessions/{id}`), not the path, so ids do not explode the
    /// label set; `unmatched` for a path no route serves.
    route: &'static str,
    status: u16,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RouteLabels {
    method: &'static str,
    route: &'static str,
}

/// The method as a label: the RFC 9110 methods by name, anything else `other`.
pub fn method_label(method: &axum::http::Method) -> &'static str {
    use axum::http::Method;
    const KNOWN: [(Method, &str); 9] = [
        (Method::GET, "GET"),
        (Method::HEAD, "HEAD"),
        (Method::POST, "POST"),
        (Method::PUT, "PUT"),
        (Method::DELETE, "DELETE"),
        (Method::PATCH, "PATCH"),
        (Method::OPTIONS, "OPTIONS"),
        (Method::CONNECT, "CONNECT"),
        (Method::TRACE, "TRACE"),
    ];
    KNOWN
        .iter()
        .find(|(m, _)| m == method)
        .map_or("other", |(_, name)| name)
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct OutcomeLabels {
    /// `done`, `failed` (for good) or `retried`.
    outcome: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct StateLabels {
    state: String,
}

/// 0.5 ms to about 8 s: a trajectory GET to a large upload.
fn request_histogram() -> Histogram {
    Histogram::new(exponential_buckets(0.0005, 2.0, 15))
}

/// 10 ms to about 3 min: the x-io walk to an hour-long one.
/// 0.1 ms to 3.3 s: a live ack is meant to take a few milliseconds.
fn live_histogram() -> Histogram {
    Histogram::new(exponential_buckets(0.0001, 2.0, 16))
}

fn job_histogram() -> Histogram {
    Histogram::new(exponential_buckets(0.01, 2.0, 15))
}

/// The service's metrics; one per server, shared by the API and the workers.
#[derive(Debug)]
pub struct Telemetry {
    registry: Registry,
    requests: Family<RequestLabels, Counter>,
    request_seconds: Family<RouteLabels, Histogram, fn() -> Histogram>,
    job_seconds: Family<OutcomeLabels, Histogram, fn() -> Histogram>,
    queue: Family<StateLabels, Gauge>,
    live_ack_seconds: Histogram,
    live_commit_seconds: Histogram,
}

impl Default for Telemetry {
    fn default() -> Self {
        Self::new()
    }
}

impl Telemetry {
    pub fn new() -> Self {
        let mut registry = Registry::with_prefix("pednav");
        let requests = Family::<RequestLabels, Counter>::default();
        registry.register(
            "http_requests",
            "HTTP requests answered, by method, route and status",
            requests.clone(),
        );
        let request_seconds =
            Family::<RouteLabels, Histogram, fn() -> Histogram>::new_with_constructor(
                request_histogram,
            );
        registry.register(
            "http_request_duration_seconds",
            "Time to answer an HTTP request (headers sent), by method and route",
            request_seconds.clone(),
        );
        let job_seconds =
            Family::<OutcomeLabels, Histogram, fn() -> Histogram>::new_with_constructor(
                job_histogram,
            );
        registry.register(
            "job_duration_seconds",
            "Time one job attempt took, from claim to stored result, by outcome",
            job_seconds.clone(),
        );
        let queue = Family::<StateLabels, Gauge>::default();
        registry.register(
            "queue_jobs",
            "Jobs in the queue by state (queued, running, done, failed)",
            queue.clone(),
        );
        let live_ack_seconds = live_histogram();
        registry.register(
            "live_ack_seconds",
            "Time from reading a live batch to writing its ack (stored and synced in between)",
            live_ack_seconds.clone(),
        );
        let live_commit_seconds = live_histogram();
        registry.register(
            "live_commit_seconds",
            "Time one group commit of live batches took, waiting for the write lock included",
            live_commit_seconds.clone(),
        );
        Self {
            registry,
            requests,
            request_seconds,
            job_seconds,
            queue,
            live_ack_seconds,
            live_commit_seconds,
        }
    }

    /// Count one answered request: `route` is a pattern of the route table (or `unmatched`),
    /// `status` one the service answered.
    pub fn request(
        &self,
        method: &axum::http::Method,
        route: &'static str,
        status: u16,
        took: Duration,
    ) {
        let method = method_label(method);
        self.requests
            .get_or_create(&RequestLabels {
                method,
                route,
                status,
            })
            .inc();
        self.request_seconds
            .get_or_create(&RouteLabels { method, route })
            .observe(took.as_secs_f64());
    }

    /// Record one job attempt: `done`, `failed` or `retried`.
    pub fn job(&self, outcome: &str, took: Duration) {
        self.job_seconds
            .get_or_create(&OutcomeLabels {
                outcome: outcome.to_string(),
            })
            .observe(took.as_secs_f64());
    }

    /// Record one live batch's time from being read to its ack being written.
    pub fn live_ack(&self, took: Duration) {
        self.live_ack_seconds.observe(took.as_secs_f64());
    }

    /// Record one group commit of live batches.
    pub fn live_commit(&self, took: Duration) {
        self.live_commit_seconds.observe(took.as_secs_f64());
    }

    /// The exposition, with the queue depth read from `store` now.
    pub async fn render(&self, store: &Store) -> Result<String, StoreError> {
        for (state, n) in store.job_counts().await? {
            self.queue
                .get_or_create(&StateLabels {
                    state: state.as_str().to_string(),
                })
                .set(n);
        }
        let mut out = String::new();
        encode(&mut out, &self.registry).map_err(|e| StoreError::Other(e.to_string().into()))?;
        Ok(out)
    }
}
