//! The durable queue: a job whose worker died (its lease ran out) runs again after a restart;
//! failures wait their backoff and give up at the limit; a job handed back at shutdown keeps
//! its attempt.

use crate::common;

use common::{Server, short_walk};
use pednav::clock::ManualClock;
use pednav::store::{ApiKey, Created, NewSession, RetryPolicy, SessionRecord, Store, UploadBody};
use std::time::Duration;

fn new_session(owner: i64, body: Vec<u8>) -> (NewSession, UploadBody) {
    let new = NewSession {
        owner_key_id: owner,
        name: None,
        device: None,
        // The defaults, as an upload without parameters stores them.
        settings: serde_json::to_string(&pednav::settings::Settings::default()).expect("JSON"),
        params: "{}".into(),
        latitude_deg: 45.0,
        longitude_deg: 0.0,
        height_m: 0.0,
        reference: None,
        idempotency: None,
    };
    (new, body.into())
}

async fn create(store: &Store, (new, body): (NewSession, UploadBody)) -> SessionRecord {
    match store.create_session(new, body).await.expect("session") {
        Created::New(row) => row,
        other => panic!("not a new session: {other:?}"),
    }
}

/// What [`store_with_session`] makes: the database's directory, the store on it, its clock,
/// one key (and its secret) and one queued session of the short walk.
struct Fixture {
    dir: tempfile::TempDir,
    store: Store,
    clock: ManualClock,
    key: ApiKey,
    secret: String,
    session: SessionRecord,
}

/// A fresh database, on a clock that moves only when the test moves it, with one key and one
/// queued session of the short walk.
async fn store_with_session() -> Fixture {
    let dir = tempfile::tempdir().expect("temporary directory");
    let clock = ManualClock::new();
    let store = Store::open_with(&dir.path().join("pednav.db"), None, clock.clock())
        .await
        .expect("open");
    let (key, secret) = store.create_key("alice").await.expect("key");
    let session = create(&store, new_session(key.id, short_walk())).await;
    Fixture {
        dir,
        store,
        clock,
        key,
        secret,
        session,
    }
}

/// A lease that has already run out: the claim looks like a worker that died at once.
const EXPIRED: Duration = Duration::ZERO;
/// Long enough that a lease in a test cannot run out.
const HELD: Duration = Duration::from_secs(600);

/// Move `clock` past a lease of [`EXPIRED`] taken now (leases compare Unix milliseconds).
fn expire_lease(clock: &ManualClock) {
    clock.advance(Duration::from_millis(1));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_left_running_by_a_dead_process_runs_after_restart() {
    let Fixture {
        dir,
        store,
        clock,
        key,
        secret,
        session,
    } = store_with_session().await;
    // A worker takes the job and dies without a word: the session stays `running`.
    let job = store
        .claim_job(EXPIRED)
        .await
        .expect("claim")
        .expect("a job");
    assert_eq!(job.session_id, session.id);
    assert_eq!(
        store
            .session(key.id, &session.id)
            .await
            .expect("row")
            .status
            .as_str(),
        "running"
    );
    store.close().await;
    expire_lease(&clock);

    let server = Server::start_in(dir, |c| c.clock = clock.clock()).await;
    let s = server.wait(&secret, &session.id).await;
    assert_eq!(s["status"], "done", "{s}");
    assert!(
        s["metrics"]["samples"].as_u64().is_some_and(|n| n > 0),
        "{s}"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_whose_worker_keeps_dying_fails_at_the_limit() {
    let Fixture {
        dir,
        store,
        clock,
        secret,
        session,
        ..
    } = store_with_session().await;
    let limit = RetryPolicy::default().max_attempts;
    for attempt in 1..=limit {
        expire_lease(&clock);
        let job = store
            .claim_job(EXPIRED)
            .await
            .expect("claim")
            .expect("the job");
        assert_eq!(job.attempts, attempt);
    }
    store.close().await;
    expire_lease(&clock);

    let server = Server::start_in(dir, |c| c.clock = clock.clock()).await;
    let s = server.wait(&secret, &session.id).await;
    assert_eq!(s["status"], "failed", "{s}");
    let error = s["error"].as_str().expect("error");
    assert!(error.contains(&format!("stopped {limit} times")), "{error}");
    server.stop().await;
}

#[tokio::test]
async fn failures_back_off_then_give_up_and_a_handed_back_job_keeps_its_attempt() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let store = Store::open(&dir.path().join("pednav.db"))
        .await
        .expect("open");
    let (key, _) = store.create_key("alice").await.expect("key");
    let session = create(
        &store,
        new_session(key.id, b"t,ax,ay,az,gx,gy,gz\n".to_vec()),
    )
    .await;
    let status = |store: Store, id: String| async move {
        store
            .session(key.id, &id)
            .await
            .expect("row")
            .status
            .as_str()
    };

    // Handed back at shutdown: queued again, the attempt not counted.
    let job = store.claim_job(HELD).await.expect("claim").expect("a job");
    store.release_job(&job).await.expect("release");
    assert_eq!(status(store.clone(), session.id.clone()).await, "queued");
    let job = store
        .claim_job(HELD)
        .await
        .expect("claim")
        .expect("the job again");
    assert_eq!(job.attempts, 1);

    // A failure worth retrying waits its backoff: not claimable at once.
    let slow = RetryPolicy {
        max_attempts: 2,
        base_backoff: HELD,
    };
    let gave_up = store
        .fail_job(&job, "disk full", false, &slow)
        .await
        .expect("fail");
    assert!(!gave_up);
    assert_eq!(status(store.clone(), session.id.clone()).await, "queued");
    assert!(store.claim_job(HELD).await.expect("claim").is_none());

    // Without a backoff a failed job is claimed again at once, and the last allowed attempt
    // fails the session with the reason (on a second session: the first one is waiting).
    let quick = RetryPolicy {
        max_attempts: 2,
        base_backoff: Duration::ZERO,
    };
    let other = create(
        &store,
        new_session(key.id, b"t,ax,ay,az,gx,gy,gz\n".to_vec()),
    )
    .await;
    let first = store.claim_job(HELD).await.expect("claim").expect("job");
    assert_eq!(first.session_id, other.id);
    assert!(
        !store
            .fail_job(&first, "busy", false, &quick)
            .await
            .expect("fail")
    );
    let second = store.claim_job(HELD).await.expect("claim").expect("job");
    assert_eq!(
        (second.session_id.as_str(), second.attempts),
        (other.id.as_str(), 2)
    );
    assert!(
        store
            .fail_job(&second, "busy", false, &quick)
            .await
            .expect("fail")
    );
    let row = store.session(key.id, &other.id).await.expect("row");
    assert_eq!(
        (row.status.as_str(), row.error.as_deref()),
        ("failed", Some("busy"))
    );
    store.close().await;
}

/// A session being processed cannot be deleted (its worker would write results for nothing);
/// once it is done it can, and its upload, results and job go with it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_running_session_is_not_deleted_under_its_worker() {
    // `dir` bound, not dropped: the database is in it.
    let Fixture {
        dir: _dir,
        store,
        key,
        session,
        ..
    } = store_with_session().await;
    let job = store.claim_job(HELD).await.expect("claim").expect("a job");
    match store.delete_session(key.id, &session.id).await {
        Err(pednav::store::StoreError::Conflict(m)) => {
            assert!(m.contains("being processed"), "{m}")
        }
        other => panic!("expected a conflict, got {other:?}"),
    }
    store
        .complete_job(&job, "{}", vec![0; 32], "[]", "{}")
        .await
        .expect("complete");
    store
        .delete_session(key.id, &session.id)
        .await
        .expect("deleted once done");
    assert!(matches!(
        store.session(key.id, &session.id).await,
        Err(pednav::store::StoreError::NotFound)
    ));
    assert!(
        store.upload(&session.id).await.is_err(),
        "the upload went with it"
    );
    assert!(
        store.claim_job(HELD).await.expect("claim").is_none(),
        "and its job"
    );
}
