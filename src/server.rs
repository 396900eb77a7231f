//! The service assembled: store, queue workers and router on a listener. `pednav serve` and
//! the tests both call [`serve`] (the tests on port 0).

use crate::api::{self, AppState};
use crate::jobs::Queue;
use crate::store::{Location, RetryPolicy, Store, StoreError};
use crate::telemetry::Telemetry;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::watch;

/// Everything the service is started with.
#[derive(Debug, Clone)]
pub struct Config {
    /// The database: a SQLite file (created, with its schema, if missing) or a Postgres
    /// database (its schema applied at start).
    pub db: Location,
    /// Jobs processed at once.
    pub workers: u32,
    /// Largest request body [bytes]; above it, 413.
    pub body_limit: usize,
    pub retry: RetryPolicy,
    /// How long a running job is its worker's without a heartbeat; after a crash, the job
    /// runs again this long after the last one.
    pub lease: Duration,
    /// Bytes of rendered trajectories kept in memory; 0 streams every one.
    pub trajectory_cache_bytes: usize,
    /// How long a live walk whose device has gone waits for a resume before it is ended as
    /// if the device had sent `end`.
    pub live_abandon: Duration,
    /// How the web page is served.
    pub web: crate::web::WebConfig,
    /// Timeouts and caps on what clients may hold.
    pub limits: crate::limits::Limits,
    /// Largest the database may grow to [bytes] (`serve --max-db-mib`); `None`: the disk's
    /// room.
    pub max_db_bytes: Option<u64>,
    /// What time it is: the system's, or a test's [`crate::clock::ManualClock`] (used when
    /// [`serve`] opens the store; [`serve_store`] takes the store's own).
    pub clock: crate::clock::Clock,
    /// The URL other nodes' clients reach this node at (`serve --public-url`): a live walk
    /// this node holds names it in its lease, and a watch ticket asked of another node points
    /// here. `None`: `http://` and the address the listener is bound to.
    pub public_url: Option<String>,
    /// How long this node's lease of a live walk lasts without a heartbeat.
    pub live_lease: Duration,
}

impl Config {
    /// The defaults `pednav serve` has, on database `db`.
    pub fn new(db: impl Into<Location>) -> Self {
        Self {
            db: db.into(),
            workers: 2,
            body_limit: 256 << 20,
            retry: RetryPolicy::default(),
            lease: crate::jobs::LEASE,
            trajectory_cache_bytes: api::trajectory::CACHE_BYTES,
            live_abandon: crate::live::ABANDON,
            web: crate::web::WebConfig::default(),
            limits: crate::limits::Limits::default(),
            max_db_bytes: None,
            clock: crate::clock::Clock::system(),
            public_url: None,
            live_lease: crate::live::LEASE,
        }
    }
}

/// Every route the service's API serves (the HTTP layer's and the live layer's), as
/// (method, path): what `openapi.yaml` must describe.
pub fn route_table() -> Vec<(axum::http::Method, &'static str)> {
    api::route_table()
        .into_iter()
        .chain(crate::live::routes().iter().map(api::Route::entry))
        .collect()
}

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("{db}: {source}")]
    Store {
        db: Location,
        #[source]
        source: StoreError,
    },
    #[error("serving: {0}")]
    Io(#[from] std::io::Error),
}

/// Serve the API on `listener` until `shutdown` completes; then stop taking connections,
/// let in-flight requests finish, hand running jobs back to the queue and close the database.
pub async fn serve(
    config: Config,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let store = Store::open_with(config.db.clone(), config.max_db_bytes, config.clock.clone())
        .await
        .map_err(|source| ServeError::Store {
            db: config.db.clone(),
            source,
        })?;
    serve_store(config, store, listener, shutdown).await
}

/// [`serve`] on a store already opened (`pednav serve` opens it first, so that a database it
/// cannot open is an error before it says it is listening).
pub async fn serve_store(
    config: Config,
    store: Store,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    // Uploads cut off when the last run ended (before their sessions were stored).
    match store.sweep_blobs().await {
        Ok(0) => {}
        Ok(n) => tracing::info!("deleted {n} partial uploads left by the last run"),
        Err(e) => tracing::warn!("deleting partial uploads: {e}"),
    }
    let telemetry = Arc::new(Telemetry::new());
    let queue = Queue::new(store.clone(), config.retry, config.lease, telemetry.clone())
        .with_upload_limit(config.body_limit);
    let writer = crate::live::writer::Writer::start(&store, telemetry.clone())
        .await
        .map_err(|source| ServeError::Store {
            db: config.db.clone(),
            source,
        })?;
    let node = crate::store::Node {
        id: crate::store::hex(&crate::store::random_bytes::<8>().map_err(|source| {
            ServeError::Store {
                db: config.db.clone(),
                source,
            }
        })?),
        url: match &config.public_url {
            Some(url) => url.trim_end_matches('/').to_string(),
            None => format!("http://{}", listener.local_addr()?),
        },
    };
    tracing::info!(node = %node.id, url = %node.url, "this node");
    let hub = crate::live::Hub::new(
        writer,
        store.clone(),
        config.live_abandon,
        node,
        config.live_lease,
    );
    let (stop_tx, stop_rx) = watch::channel(false);
    let workers = queue.spawn_workers(config.workers, stop_rx.clone());
    let state = AppState {
        store: store.clone(),
        queue,
        body_limit: config.body_limit,
        telemetry,
        trajectories: Arc::new(api::trajectory::BodyCache::new(
            config.trajectory_cache_bytes,
        )),
        live: hub.clone(),
        revocations: Arc::default(),
        sockets: Arc::new(crate::limits::Sockets::new(config.limits.sockets_per_key)),
        readiness: Arc::new(crate::readiness::Readiness::new(&store).await),
    };
    tokio::spawn(
        state
            .readiness
            .clone()
            .watch(store.clone(), stop_rx.clone()),
    );
    tokio::spawn(
        state
            .revocations
            .clone()
            .watch(store.clone(), stop_rx.clone()),
    );
    // Walks left under way by the last run wait for their devices as dropped ones do.
    tokio::spawn(crate::live::device::abandon_all(state.clone(), hub.clone()));
    let app = api::router(state, crate::live::routes())
        .layer(axum::Extension(hub.clone()))
        .merge(crate::web::router(config.web.clone()));
    let result = crate::limits::serve(listener, app, config.limits, shutdown).await;
    let _ = stop_tx.send(true);
    hub.release_all().await;
    for w in workers {
        let _ = w.await;
    }
    store.close().await;
    Ok(result?)
}
