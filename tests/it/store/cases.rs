//! The cases of the store suite: each takes a fresh store and uses only the interface, so
//! that it says the same of both backends.

use pednav::store::{
    Created, Idempotency, JobState, NOT_HELD, NewBatch, NewLive, NewSession, Node, Raw, Reprocess,
    RetryPolicy, SessionFilter, SessionStatus, Store, StoreError, Upload, UploadBody,
};
use std::collections::HashSet;
use std::time::Duration;

const LEASE: Duration = Duration::from_secs(30);

fn new_session(owner: i64) -> NewSession {
    NewSession {
        owner_key_id: owner,
        name: Some("walk".into()),
        device: Some("boot-1".into()),
        settings: "{}".into(),
        params: "{}".into(),
        latitude_deg: 45.0,
        longitude_deg: 7.5,
        height_m: 200.0,
        reference: None,
        idempotency: None,
    }
}

async fn owner(store: &Store) -> i64 {
    store.create_key("alice").await.expect("key").0.id
}

async fn upload(store: &Store, new: NewSession, body: &[u8]) -> pednav::store::SessionRecord {
    match store
        .create_session(new, UploadBody::Bytes(body.to_vec()))
        .await
        .expect("create")
    {
        Created::New(row) => row,
        other => panic!("not new: {other:?}"),
    }
}

/// The suite's clock (every case runs on a manual one), to move it.
pub fn clock(store: &Store) -> &pednav::clock::ManualClock {
    store
        .clock()
        .manual()
        .expect("the store suite runs on a manual clock")
}

/// A live walk's lease in these cases: long enough never to run out unless the clock is
/// moved past it.
const LIVE_LEASE: Duration = Duration::from_secs(15);

/// Node `name`, as a lease names it.
fn node(name: &str) -> Node {
    Node {
        id: format!("node-{name}"),
        url: format!("http://{name}.example:8080"),
    }
}

/// Batch `seq` of walk `id`, taken under lease epoch `epoch`.
fn batch(id: &str, seq: i64, samples: Vec<u8>, epoch: i64) -> NewBatch {
    NewBatch {
        session_id: id.to_string(),
        seq,
        samples,
        epoch,
    }
}

/// Claim a job that is due (its lease made to run out, or queued at the clock's time): the
/// clock is moved past it first, as the next poll of a worker would find it.
async fn claim(store: &Store, lease: Duration) -> pednav::store::ClaimedJob {
    clock(store).advance(Duration::from_millis(1));
    store
        .claim_job(lease)
        .await
        .expect("claim")
        .expect("no job was claimable")
}

pub async fn keys(store: Store) {
    let (a, secret) = store.create_key("alice").await.expect("key");
    let (b, _) = store.create_key("bob").await.expect("key");
    assert!(secret.starts_with(pednav::store::KEY_PREFIX));
    assert_eq!(store.authenticate(&secret).await.expect("auth"), Some(a.id));
    assert_eq!(store.authenticate("pednav_nope").await.expect("auth"), None);
    let names: Vec<_> = store
        .list_keys()
        .await
        .expect("list")
        .into_iter()
        .map(|k| k.name)
        .collect();
    assert_eq!(names, ["alice", "bob"]);
    assert!(store.key_is_live(a.id).await.expect("live"));
    store.revoke_key(a.id).await.expect("revoke");
    assert!(!store.key_is_live(a.id).await.expect("live"));
    assert_eq!(store.authenticate(&secret).await.expect("auth"), None);
    assert!(matches!(
        store.revoke_key(a.id).await,
        Err(StoreError::Conflict(_))
    ));
    assert!(matches!(
        store.revoke_key(b.id + 100).await,
        Err(StoreError::NotFound)
    ));
    assert_eq!(store.revoked_keys().await.expect("revoked"), [a.id]);
    // Two revokes racing: exactly one wins.
    let (s1, s2) = (store.clone(), store.clone());
    let (r1, r2) = tokio::join!(s1.revoke_key(b.id), s2.revoke_key(b.id));
    assert_eq!(
        [r1.is_ok(), r2.is_ok()].iter().filter(|ok| **ok).count(),
        1,
        "{r1:?} {r2:?}"
    );
}

pub async fn sessions_and_uploads(store: Store) {
    let me = owner(&store).await;
    let other = store.create_key("mallory").await.expect("key").0.id;
    let body: Vec<u8> = (0..(pednav::store::CHUNK * 2 + 17))
        .map(|i| (i % 251) as u8)
        .collect();
    let mut new = new_session(me);
    new.reference = Some(b"t,north,east\n0,0,0\n".to_vec());
    let row = upload(&store, new, &body).await;
    assert_eq!(row.status, SessionStatus::Queued);
    assert_eq!((row.runs, row.name.as_deref()), (1, Some("walk")));
    assert_eq!(
        (row.latitude_deg, row.longitude_deg, row.height_m),
        (45.0, 7.5, 200.0)
    );
    assert_eq!(store.session(me, &row.id).await.expect("own"), row);
    assert!(matches!(
        store.session(other, &row.id).await,
        Err(StoreError::NotFound)
    ));
    let (got, reference) = store
        .upload(&row.id)
        .await
        .expect("upload")
        .file()
        .expect("a file");
    assert_eq!(got, body, "the upload, byte for byte");
    assert_eq!(reference.as_deref(), Some(&b"t,north,east\n0,0,0\n"[..]));
    assert!(store.has_reference(&row.id).await.expect("reference"));
    assert_eq!(
        store.session_settings(&row.id).await.expect("settings"),
        "{}"
    );
    // `/raw`'s path: the chunks, read one at a time.
    let Raw::Chunks { blob, size } = store.owned_upload(me, &row.id).await.expect("raw") else {
        panic!("an upload in chunks");
    };
    assert_eq!(size, body.len() as u64);
    let mut again = Vec::new();
    let mut n = 0;
    while let Some(c) = store.blob_chunk(blob, n).await.expect("chunk") {
        again.extend_from_slice(&c);
        n += 1;
    }
    assert_eq!((n, again == body), (3, true));
    assert!(matches!(
        store.owned_upload(other, &row.id).await,
        Err(StoreError::NotFound)
    ));
    assert!(matches!(
        store.results(me, &row.id).await,
        Err(StoreError::NotFound)
    ));
}

pub async fn idempotency(store: Store) {
    let me = owner(&store).await;
    let key = |hash: &str| Idempotency {
        key: "k-1".into(),
        request_hash: hash.into(),
    };
    let mut first = new_session(me);
    first.idempotency = Some(key("h1"));
    let row = upload(&store, first, b"one").await;
    let mut same = new_session(me);
    same.idempotency = Some(key("h1"));
    match store
        .create_session(same, UploadBody::Bytes(b"one".to_vec()))
        .await
        .expect("replay")
    {
        Created::Replayed(r) => assert_eq!(r.id, row.id),
        other => panic!("not replayed: {other:?}"),
    }
    let mut changed = new_session(me);
    changed.idempotency = Some(key("h2"));
    match store
        .create_session(changed, UploadBody::Bytes(b"two".to_vec()))
        .await
        .expect("reuse")
    {
        Created::KeyReused { id } => assert_eq!(id, row.id),
        other => panic!("not refused: {other:?}"),
    }
    // Racing uploads with one key: one session, the others replay it.
    let mut tasks = Vec::new();
    for _ in 0..8 {
        let store = store.clone();
        tasks.push(tokio::spawn(async move {
            let mut new = new_session(me);
            new.idempotency = Some(Idempotency {
                key: "race".into(),
                request_hash: "h".into(),
            });
            match store
                .create_session(new, UploadBody::Bytes(b"race".to_vec()))
                .await
                .expect("create")
            {
                Created::New(r) | Created::Replayed(r) => r.id,
                other => panic!("{other:?}"),
            }
        }));
    }
    let mut ids = HashSet::new();
    for t in tasks {
        ids.insert(t.await.expect("task"));
    }
    assert_eq!(ids.len(), 1, "{ids:?}");
    // Three sessions in all: the first, the race's one.
    let all = store
        .sessions(
            me,
            &SessionFilter {
                limit: 100,
                ..SessionFilter::default()
            },
        )
        .await
        .expect("list");
    assert_eq!(all.len(), 2);
}

pub async fn listing(store: Store) {
    let me = owner(&store).await;
    let mut ids = Vec::new();
    for i in 0..5 {
        let mut new = new_session(me);
        new.device = Some(format!("dev-{}", i % 2));
        ids.push(upload(&store, new, b"x").await.id);
    }
    let page = |before: Option<String>, limit| SessionFilter {
        before,
        limit,
        ..SessionFilter::default()
    };
    // Newest first: by id, which is time-ordered (within one millisecond, by its random
    // part).
    ids.sort_unstable_by(|a, b| b.cmp(a));
    let first = store.sessions(me, &page(None, 3)).await.expect("page 1");
    let got: Vec<_> = first.iter().map(|r| r.id.clone()).collect();
    assert_eq!(got, ids[..3], "newest first");
    let second = store
        .sessions(me, &page(got.last().cloned(), 3))
        .await
        .expect("page 2");
    let got2: Vec<_> = second.iter().map(|r| r.id.clone()).collect();
    assert_eq!(got2, ids[3..]);
    let dev0 = store
        .sessions(
            me,
            &SessionFilter {
                device: Some("dev-0".into()),
                limit: 10,
                ..SessionFilter::default()
            },
        )
        .await
        .expect("by device");
    assert_eq!(dev0.len(), 3);
    // One running: the status filter sees it.
    claim(&store, LEASE).await;
    for (status, n) in [
        (SessionStatus::Running, 1),
        (SessionStatus::Queued, 4),
        (SessionStatus::Done, 0),
    ] {
        let rows = store
            .sessions(
                me,
                &SessionFilter {
                    status: Some(status),
                    limit: 10,
                    ..SessionFilter::default()
                },
            )
            .await
            .expect("by status");
        assert_eq!(rows.len(), n, "{status:?}");
    }
    // A time range is an id range: everything is after the epoch, nothing before it.
    let after = |ms| SessionFilter {
        created_after_ms: Some(ms),
        limit: 10,
        ..SessionFilter::default()
    };
    assert_eq!(store.sessions(me, &after(0)).await.expect("all").len(), 5);
    let before_epoch = SessionFilter {
        created_before_ms: Some(0),
        limit: 10,
        ..SessionFilter::default()
    };
    assert!(
        store
            .sessions(me, &before_epoch)
            .await
            .expect("none")
            .is_empty()
    );
}

pub async fn queue_states(store: Store) {
    let me = owner(&store).await;
    let policy = RetryPolicy {
        max_attempts: 2,
        base_backoff: Duration::from_millis(1),
    };
    let row = upload(&store, new_session(me), b"walk").await;
    let counts = |store: Store| async move {
        store
            .job_counts()
            .await
            .expect("counts")
            .into_iter()
            .filter(|(_, n)| *n > 0)
            .collect::<Vec<_>>()
    };
    assert_eq!(counts(store.clone()).await, [(JobState::Queued, 1)]);
    let job = claim(&store, LEASE).await;
    assert_eq!(
        (job.session_id.as_str(), job.attempts),
        (row.id.as_str(), 1)
    );
    assert!(store.claim_job(LEASE).await.expect("claim").is_none());
    let status =
        |store: Store, id: String| async move { store.session(me, &id).await.expect("row").status };
    assert_eq!(
        status(store.clone(), row.id.clone()).await,
        SessionStatus::Running
    );
    store.heartbeat_job(&job, LEASE).await.expect("beat");
    // Handed back: queued, the attempt not counted.
    store.release_job(&job).await.expect("release");
    assert_eq!(
        status(store.clone(), row.id.clone()).await,
        SessionStatus::Queued
    );
    let job = claim(&store, LEASE).await;
    assert_eq!(job.attempts, 1);
    // A failure that may be retried waits its backoff, then is claimed again.
    assert!(
        !store
            .fail_job(&job, "busy", false, &policy)
            .await
            .expect("fail")
    );
    assert_eq!(
        status(store.clone(), row.id.clone()).await,
        SessionStatus::Queued
    );
    let job = claim(&store, LEASE).await;
    assert_eq!(job.attempts, 2);
    // The last attempt fails the session.
    assert!(
        store
            .fail_job(&job, "still busy", false, &policy)
            .await
            .expect("fail")
    );
    let failed = store.session(me, &row.id).await.expect("row");
    assert_eq!(
        (failed.status, failed.error.as_deref()),
        (SessionStatus::Failed, Some("still busy"))
    );
    assert_eq!(counts(store.clone()).await, [(JobState::Failed, 1)]);
    // Reprocessed, run and completed.
    store
        .reprocess(
            me,
            &row.id,
            Reprocess {
                name: None,
                device: None,
                settings: "{\"again\":1}".into(),
                params: "{}".into(),
                latitude_deg: 1.0,
                longitude_deg: 2.0,
                height_m: 3.0,
            },
        )
        .await
        .expect("reprocess");
    let job = claim(&store, LEASE).await;
    assert_eq!(job.attempts, 1, "a reprocess starts with no attempts used");
    store
        .complete_job(&job, "{\"m\":1}", vec![1, 2, 3], "[]", "{\"b\":[]}")
        .await
        .expect("complete");
    let done = store.session(me, &row.id).await.expect("row");
    assert_eq!(
        (done.status, done.metrics.as_deref(), done.runs),
        (SessionStatus::Done, Some("{\"m\":1}"), 2)
    );
    assert_eq!(
        store.results(me, &row.id).await.expect("results"),
        (vec![1, 2, 3], "[]".to_string())
    );
    assert_eq!(
        store.biases(me, &row.id).await.expect("biases").as_deref(),
        Some("{\"b\":[]}")
    );
    assert_eq!(counts(store.clone()).await, [(JobState::Done, 1)]);
}

pub async fn queue_no_double_claims(store: Store) {
    let me = owner(&store).await;
    const JOBS: usize = 60;
    for _ in 0..JOBS {
        upload(&store, new_session(me), b"w").await;
    }
    // Eight workers claim (and complete) until the queue is empty: every job exactly once.
    let mut workers = Vec::new();
    for _ in 0..8 {
        let store = store.clone();
        workers.push(tokio::spawn(async move {
            let mut mine = Vec::new();
            while let Some(job) = store.claim_job(LEASE).await.expect("claim") {
                store
                    .complete_job(&job, "{}", Vec::new(), "[]", "{}")
                    .await
                    .expect("complete");
                mine.push(job.id);
            }
            mine
        }));
    }
    let mut all = Vec::new();
    for w in workers {
        all.extend(w.await.expect("worker"));
    }
    let distinct: HashSet<_> = all.iter().collect();
    assert_eq!((all.len(), distinct.len()), (JOBS, JOBS));
}

pub async fn lease_expiry(store: Store) {
    let me = owner(&store).await;
    let row = upload(&store, new_session(me), b"w").await;
    // A worker that died: its lease (none at all here) runs out, and the job is claimed
    // again with the attempt counted.
    let dead = claim(&store, Duration::ZERO).await;
    let again = claim(&store, LEASE).await;
    assert_eq!(
        (again.id, again.session_id.as_str()),
        (dead.id, row.id.as_str())
    );
    assert_eq!(again.attempts, 2);
    assert!(store.claim_job(LEASE).await.expect("claim").is_none());
}

pub async fn delete_and_reprocess(store: Store) {
    let me = owner(&store).await;
    let first = upload(&store, new_session(me), b"a").await;
    let second = upload(&store, new_session(me), b"b").await;
    // One is being processed (a), the other queued (b).
    let job = claim(&store, LEASE).await;
    let (a, b, a_body) = if job.session_id == first.id {
        (first, second, b"a")
    } else {
        (second, first, b"b")
    };
    let again = Reprocess {
        name: Some("renamed".into()),
        device: None,
        settings: "{}".into(),
        params: "{}".into(),
        latitude_deg: 0.0,
        longitude_deg: 0.0,
        height_m: 0.0,
    };
    assert!(matches!(
        store.delete_session(me, &a.id).await,
        Err(StoreError::Conflict(_))
    ));
    assert!(matches!(
        store.reprocess(me, &a.id, again.clone()).await,
        Err(StoreError::Conflict(_))
    ));
    // A queued one takes new settings; then it is deleted with everything of it.
    let b2 = store.reprocess(me, &b.id, again).await.expect("reprocess");
    assert_eq!((b2.name.as_deref(), b2.runs), (Some("renamed"), 2));
    store.delete_session(me, &b.id).await.expect("delete");
    assert!(matches!(
        store.session(me, &b.id).await,
        Err(StoreError::NotFound)
    ));
    assert!(matches!(
        store.delete_session(me, &b.id).await,
        Err(StoreError::NotFound)
    ));
    // Its blob went with it: a sweep finds nothing to do for it, and the running one's
    // upload stays.
    store.sweep_blobs().await.expect("sweep");
    assert_eq!(
        store
            .upload(&a.id)
            .await
            .expect("upload")
            .file()
            .expect("a file")
            .0,
        a_body
    );
    assert!(store.claim_job(LEASE).await.expect("claim").is_none());
}

pub async fn live_walks(store: Store) {
    let me = owner(&store).await;
    let row = store
        .create_live(NewLive {
            owner_key_id: me,
            name: Some("live".into()),
            device: Some("boot".into()),
            settings: "{}".into(),
            params: "{}".into(),
            latitude_deg: 1.0,
            longitude_deg: 2.0,
            height_m: 3.0,
            holder: node("a"),
            lease: LIVE_LEASE,
        })
        .await
        .expect("live");
    assert_eq!(row.status, SessionStatus::Live);
    assert_eq!(store.open_live(me, &row.id).await.expect("open").id, row.id);
    assert_eq!(
        store.live_under_way().await.expect("under way"),
        [(me, row.id.clone())]
    );
    // No job while it streams.
    assert!(store.claim_job(LEASE).await.expect("claim").is_none());
    let rows = |t0: f64| -> Vec<[f64; 7]> {
        (0..3)
            .map(|i| [t0 + f64::from(i) * 0.01, 0.0, 0.0, 9.81, 0.1, 0.2, 0.3])
            .collect()
    };
    assert_eq!(store.last_batch(&row.id).await.expect("last"), 0);
    let mut sink = store.batch_sink().await.expect("sink");
    let batches = vec![
        batch(&row.id, 1, pednav::store::encode_batch(&rows(0.0)), 1),
        batch(&row.id, 2, pednav::store::encode_batch(&rows(0.03)), 1),
    ];
    assert!(sink.append(&batches).await.iter().all(Result::is_ok));
    assert_eq!(store.last_batch(&row.id).await.expect("last"), 2);
    let (two, one) = store.batch_and_before(&row.id, 2).await.expect("pair");
    assert_eq!(two.as_deref(), Some(batches[1].samples.as_slice()));
    assert_eq!(one.as_deref(), Some(batches[0].samples.as_slice()));
    assert_eq!(store.batches(&row.id).await.expect("batches").len(), 2);
    // A reprocess or delete of a walk under way is refused... a delete is the caller's to
    // close first: here the walk ends.
    store.end_live(&row.id, 1).await.expect("end");
    assert!(matches!(
        store.open_live(me, &row.id).await,
        Err(StoreError::NotFound)
    ));
    assert_eq!(
        store.session(me, &row.id).await.expect("row").status,
        SessionStatus::Queued
    );
    assert!(store.live_under_way().await.expect("under way").is_empty());
    // Its upload is its batches, as stored; `/raw` renders them as CSV.
    let Upload::Live(stored) = store.upload(&row.id).await.expect("upload") else {
        panic!("a live walk's upload is its batches");
    };
    let sent: Vec<(i64, Vec<u8>)> = batches.iter().map(|b| (b.seq, b.samples.clone())).collect();
    assert_eq!(stored, sent);
    let text = String::from_utf8(pednav::store::live_csv(&stored)).expect("text");
    assert_eq!(text.lines().count(), 7, "{text}");
    assert!(
        text.starts_with("t,ax,ay,az,gx,gy,gz\n0,0,0,9.81,0.1,0.2,0.3\n"),
        "{text}"
    );
    let Raw::Live(raw) = store.owned_upload(me, &row.id).await.expect("raw") else {
        panic!("a live walk's raw upload is its batches");
    };
    assert_eq!(raw, stored);
    let job = claim(&store, LEASE).await;
    assert_eq!(job.session_id, row.id);
    // A second walk fails while it streams: its batches stay.
    let failing = store
        .create_live(NewLive {
            owner_key_id: me,
            name: None,
            device: None,
            settings: "{}".into(),
            params: "{}".into(),
            latitude_deg: 0.0,
            longitude_deg: 0.0,
            height_m: 0.0,
            holder: node("a"),
            lease: LIVE_LEASE,
        })
        .await
        .expect("live");
    store
        .fail_live(&failing.id, 1, "the filter gave up")
        .await
        .expect("fail");
    let f = store.session(me, &failing.id).await.expect("row");
    assert_eq!(
        (f.status, f.error.as_deref()),
        (SessionStatus::Failed, Some("the filter gave up"))
    );
    // It stopped before its first batch: nothing to reprocess.
    assert!(matches!(
        store
            .reprocess(
                me,
                &failing.id,
                Reprocess {
                    name: None,
                    device: None,
                    settings: "{}".into(),
                    params: "{}".into(),
                    latitude_deg: 0.0,
                    longitude_deg: 0.0,
                    height_m: 0.0,
                },
            )
            .await,
        Err(StoreError::Conflict(_))
    ));
}

pub async fn batch_group_commit(store: Store) {
    let me = owner(&store).await;
    let mut ids = Vec::new();
    for _ in 0..3 {
        let row = store
            .create_live(NewLive {
                owner_key_id: me,
                name: None,
                device: None,
                settings: "{}".into(),
                params: "{}".into(),
                latitude_deg: 0.0,
                longitude_deg: 0.0,
                height_m: 0.0,
                holder: node("a"),
                lease: LIVE_LEASE,
            })
            .await
            .expect("live");
        ids.push(row.id);
    }
    let mut sink = store.batch_sink().await.expect("sink");
    let sample = pednav::store::encode_batch(&[[0.0; 7]]);
    // One group of many sessions' batches: one statement, every one stored.
    let one = &sample;
    let group: Vec<NewBatch> = (1..=100)
        .flat_map(|seq| ids.iter().map(move |id| batch(id, seq, one.clone(), 1)))
        .collect();
    let results = sink.append(&group).await;
    assert_eq!(results.len(), 300);
    assert!(results.iter().all(Result::is_ok));
    // A group with a bad batch (a seq stored already; a session that is gone): only the bad
    // ones fail, the others are stored.
    store.delete_session(me, &ids[2]).await.expect("delete");
    let mixed = vec![
        batch(&ids[0], 101, sample.clone(), 1),
        batch(&ids[0], 100, sample.clone(), 1),
        batch(&ids[1], 101, sample.clone(), 1),
        batch(&ids[2], 101, sample.clone(), 1),
    ];
    let results = sink.append(&mixed).await;
    let ok: Vec<bool> = results.iter().map(Result::is_ok).collect();
    assert_eq!(ok, [true, false, true, false], "{results:?}");
    assert!(matches!(results[1], Err(StoreError::Conflict(_))));
    assert_eq!(store.batches(&ids[0]).await.expect("batches").len(), 101);
    assert_eq!(store.batches(&ids[1]).await.expect("batches").len(), 101);
    // The writer's housekeeping runs on either backend.
    store.checkpoint().await.expect("checkpoint");
}

/// A refusal of a batch stored already: a conflict, and not the lost lease's.
fn is_repeat(r: &pednav::store::Result<()>) -> bool {
    matches!(r, Err(StoreError::Conflict(m)) if m != NOT_HELD)
}

/// Batches read the same before and after the writer's housekeeping (SQLite indexes its
/// newest batches by walk in passes, and reads the rest from the unindexed tail): each walk's
/// in order, a repeat refused on either side of a pass, a deleted walk's gone from both, and
/// a second sink on the same database (a restarted writer; another process) loses nothing.
pub async fn batch_index_passes(store: Store) {
    let me = owner(&store).await;
    let mut ids = Vec::new();
    for _ in 0..3 {
        ids.push(live_walk(&store, me, "a").await);
    }
    // Each batch's samples name its walk and seq, so that a mix-up shows.
    let samples = |w: usize, seq: i64| -> Vec<u8> {
        pednav::store::encode_batch(&[[seq as f64, w as f64, 0.0, 9.81, 0.0, 0.0, 0.0]])
    };
    let want = |w: usize, seqs: std::ops::RangeInclusive<i64>| -> Vec<(i64, Vec<u8>)> {
        seqs.map(|seq| (seq, samples(w, seq))).collect()
    };
    let mut sink = store.batch_sink().await.expect("sink");
    for seq in 1..=5 {
        let group: Vec<NewBatch> = (0..3)
            .map(|w| batch(&ids[w], seq, samples(w, seq), 1))
            .collect();
        assert!(sink.append(&group).await.iter().all(Result::is_ok));
    }
    for (w, id) in ids.iter().enumerate() {
        assert_eq!(store.batches(id).await.expect("batches"), want(w, 1..=5));
        assert_eq!(store.last_batch(id).await.expect("last"), 5);
    }
    let (three, two) = store.batch_and_before(&ids[0], 3).await.expect("pair");
    assert_eq!((three, two), (Some(samples(0, 3)), Some(samples(0, 2))));
    // Walk 0's batches as stored, and batch `seq` of walk 0 through `sink`.
    let walk_0 = async || store.batches(&ids[0]).await.expect("batches");
    let one = async |sink: &mut dyn pednav::store::BatchSink, seq: i64| {
        sink.append(&[batch(&ids[0], seq, samples(0, seq), 1)])
            .await
            .remove(0)
    };
    // Repeats before a pass: of a stored batch, and of a batch in the same group.
    let results = sink
        .append(&[
            batch(&ids[0], 3, samples(0, 3), 1),
            batch(&ids[0], 6, samples(0, 6), 1),
            batch(&ids[0], 6, samples(0, 6), 1),
        ])
        .await;
    assert!(is_repeat(&results[0]), "{results:?}");
    assert!(results[1].is_ok(), "{results:?}");
    assert!(is_repeat(&results[2]), "{results:?}");
    sink.settle(true).await.expect("settle");
    assert_eq!(walk_0().await, want(0, 1..=6));
    assert_eq!(store.last_batch(&ids[0]).await.expect("last"), 6);
    // A repeat after the pass.
    let result = one(&mut *sink, 2).await;
    assert!(is_repeat(&result), "{result:?}");
    // A walk deleted with batches on both sides of a pass, another with indexed ones only.
    let results = sink
        .append(&[
            batch(&ids[1], 6, samples(1, 6), 1),
            batch(&ids[0], 7, samples(0, 7), 1),
        ])
        .await;
    assert!(results.iter().all(Result::is_ok), "{results:?}");
    store.delete_session(me, &ids[1]).await.expect("delete");
    store.delete_session(me, &ids[2]).await.expect("delete");
    for gone in &ids[1..] {
        assert!(store.batches(gone).await.expect("batches").is_empty());
        assert_eq!(store.last_batch(gone).await.expect("last"), 0);
    }
    // A second sink while the first holds batch 7 unindexed: it finds batch 7, and each
    // sink refuses the other's repeats and keeps its own batches through the other's.
    let mut other = store.batch_sink().await.expect("second sink");
    let result = one(&mut *other, 7).await;
    assert!(is_repeat(&result), "{result:?}");
    let result = one(&mut *other, 8).await;
    assert!(result.is_ok(), "{result:?}");
    let result = one(&mut *sink, 9).await;
    assert!(result.is_ok(), "{result:?}");
    assert_eq!(walk_0().await, want(0, 1..=9));
    sink.settle(true).await.expect("settle");
    assert_eq!(walk_0().await, want(0, 1..=9));
    let result = one(&mut *other, 9).await;
    assert!(is_repeat(&result), "{result:?}");
    other.settle(true).await.expect("settle");
    assert_eq!(walk_0().await, want(0, 1..=9));
    assert_eq!(store.last_batch(&ids[0]).await.expect("last"), 9);
    // Nothing is left of the deleted walks for a pass to index.
    for gone in &ids[1..] {
        assert!(store.batches(gone).await.expect("batches").is_empty());
    }
}

/// A walk to hold in the lease cases: `holder`'s, epoch 1.
async fn live_walk(store: &Store, me: i64, holder: &str) -> String {
    store
        .create_live(NewLive {
            owner_key_id: me,
            name: None,
            device: None,
            settings: "{}".into(),
            params: "{}".into(),
            latitude_deg: 0.0,
            longitude_deg: 0.0,
            height_m: 0.0,
            holder: node(holder),
            lease: LIVE_LEASE,
        })
        .await
        .expect("live")
        .id
}

/// A live walk's lease: its holder and expiry, renewal, takeover (the epoch grows, the one
/// before learns it at its next renewal) and the fence: a batch, an end or a failure under an
/// epoch that is not the walk's any more is refused, and stores nothing.
pub async fn live_leases(store: Store) {
    let me = owner(&store).await;
    let id = live_walk(&store, me, "a").await;
    let now = store.clock().now_ms();
    let lease = store.live_lease(&id).await.expect("lease").expect("held");
    assert_eq!((lease.node.clone(), lease.epoch), (node("a"), 1));
    assert!(lease.live_at(now));
    // Expiry: it runs out unless renewed; a renewal starts it over from the clock's time.
    clock(&store).advance(LIVE_LEASE);
    assert!(!lease.live_at(store.clock().now_ms()));
    assert!(store.renew_live(&id, 1, LIVE_LEASE).await.expect("renew"));
    let renewed = store.live_lease(&id).await.expect("lease").expect("held");
    assert!(renewed.live_at(store.clock().now_ms()));
    assert!(renewed.expires_ms > lease.expires_ms);
    let sample = pednav::store::encode_batch(&[[0.0; 7]]);
    let mut sink = store.batch_sink().await.expect("sink");
    let ok = sink.append(&[batch(&id, 1, sample.clone(), 1)]).await;
    assert!(ok[0].is_ok(), "{ok:?}");
    // Node b takes it over while a's lease is live (its device resumed there).
    let taken = store
        .take_live(&id, &node("b"), LIVE_LEASE)
        .await
        .expect("take over");
    assert_eq!(taken.epoch, 2);
    assert_eq!(
        taken.before.map(|b| (b.node, b.epoch)),
        Some((node("a"), 1))
    );
    // a's batch under epoch 1 is not stored; b's under 2 is.
    let refused = sink.append(&[batch(&id, 2, sample.clone(), 1)]).await;
    assert!(
        matches!(&refused[0], Err(StoreError::Conflict(m)) if m == NOT_HELD),
        "{refused:?}"
    );
    let results = sink.append(&[batch(&id, 2, sample.clone(), 2)]).await;
    assert!(results[0].is_ok(), "{results:?}");
    let stored = store.batches(&id).await.expect("batches");
    assert_eq!(
        stored.iter().map(|(seq, _)| *seq).collect::<Vec<_>>(),
        [1, 2]
    );
    // a learns at its next heartbeat; b's renewals hold.
    assert!(!store.renew_live(&id, 1, LIVE_LEASE).await.expect("renew"));
    assert!(store.renew_live(&id, 2, LIVE_LEASE).await.expect("renew"));
    let held = store.live_lease(&id).await.expect("lease").expect("held");
    assert_eq!((held.node, held.epoch), (node("b"), 2));
    // Neither an end nor a failure under a's epoch goes through, and both leave the walk as
    // it was; b's end does, and the lease goes with it.
    assert!(matches!(
        store.end_live(&id, 1).await,
        Err(StoreError::Conflict(m)) if m == NOT_HELD
    ));
    assert!(matches!(
        store.fail_live(&id, 1, "a's filter").await,
        Err(StoreError::Conflict(m)) if m == NOT_HELD
    ));
    assert_eq!(
        store.session(me, &id).await.expect("row").status,
        SessionStatus::Live
    );
    store.end_live(&id, 2).await.expect("end");
    assert!(store.live_lease(&id).await.expect("lease").is_none());
    // An ended walk is taken over by no one, and takes no batch.
    assert!(matches!(
        store.take_live(&id, &node("a"), LIVE_LEASE).await,
        Err(StoreError::NotFound)
    ));
    let late = sink.append(&[batch(&id, 3, sample.clone(), 2)]).await;
    assert!(matches!(&late[0], Err(StoreError::Conflict(m)) if m == NOT_HELD));
    // A takeover always moves the epoch, even by the node that holds the walk (one that let
    // it go from memory and takes it up again): what it stored before is fenced off too.
    let other = live_walk(&store, me, "a").await;
    let t = store
        .take_live(&other, &node("a"), LIVE_LEASE)
        .await
        .expect("take");
    assert_eq!(
        t.epoch, 2,
        "a node taking its own walk again still moves the epoch"
    );
}

/// A node's heartbeat: every lease it names renewed in one call, each only under its own
/// epoch. A walk another node took over, one that ended and one never held answer false and
/// are left as they are; the others run from the clock's time again, and a lease of zero
/// (the node stopping) lets them all go at once.
pub async fn live_leases_renewed_together(store: Store) {
    let me = owner(&store).await;
    let walks = [
        live_walk(&store, me, "a").await,
        live_walk(&store, me, "a").await,
        live_walk(&store, me, "a").await,
        live_walk(&store, me, "a").await,
    ];
    let first = store
        .live_lease(&walks[0])
        .await
        .expect("lease")
        .expect("held");
    // Walk 1 is taken over by b (epoch 2); walk 2 ends.
    let taken = store
        .take_live(&walks[1], &node("b"), LIVE_LEASE)
        .await
        .expect("take over");
    assert_eq!(taken.epoch, 2);
    let b_before = store
        .live_lease(&walks[1])
        .await
        .expect("lease")
        .expect("held");
    let mut sink = store.batch_sink().await.expect("sink");
    let sample = pednav::store::encode_batch(&[[0.0; 7]]);
    let ok = sink.append(&[batch(&walks[2], 1, sample, 1)]).await;
    assert!(ok[0].is_ok(), "{ok:?}");
    store.end_live(&walks[2], 1).await.expect("end");
    clock(&store).advance(LIVE_LEASE);
    let held: Vec<(String, i64)> = vec![
        (walks[0].clone(), 1),
        (walks[1].clone(), 1),
        (walks[2].clone(), 1),
        (walks[3].clone(), 1),
        ("no-such-walk".into(), 1),
    ];
    let renewed = store.renew_lives(&held, LIVE_LEASE).await.expect("renew");
    assert_eq!(renewed, [true, false, false, true, false]);
    let now = store.clock().now_ms();
    for id in [&walks[0], &walks[3]] {
        let l = store.live_lease(id).await.expect("lease").expect("held");
        assert!(l.live_at(now), "{id} renewed");
        assert!(l.expires_ms > first.expires_ms);
        assert_eq!((l.node, l.epoch), (node("a"), 1));
    }
    // b's lease is b's still: a's renewal under epoch 1 did not touch it.
    let b = store
        .live_lease(&walks[1])
        .await
        .expect("lease")
        .expect("held");
    assert_eq!(b, b_before);
    assert_eq!((b.node, b.epoch), (node("b"), 2));
    assert!(store.live_lease(&walks[2]).await.expect("lease").is_none());
    // Nothing to renew is no statement and no error.
    assert!(
        store
            .renew_lives(&[], LIVE_LEASE)
            .await
            .expect("none")
            .is_empty()
    );
    // Stopping: a lease of zero runs out now.
    let renewed = store
        .renew_lives(&held[..1], std::time::Duration::ZERO)
        .await
        .expect("release");
    assert_eq!(renewed, [true]);
    let l = store
        .live_lease(&walks[0])
        .await
        .expect("lease")
        .expect("held");
    assert!(!l.live_at(store.clock().now_ms()));
}

/// Watch tickets: one use, an expiry on the store's clock, for the session they were made
/// for, and at most `max` unused per owner (the owner's oldest go; another's stay).
pub async fn live_tickets(store: Store) {
    const TTL: Duration = Duration::from_secs(60);
    const MAX: usize = 3;
    let me = owner(&store).await;
    let (other, _) = store.create_key("bob").await.expect("key");
    let id = live_walk(&store, me, "a").await;
    let hash = |n: u32| pednav::store::ticket_hash(&format!("ticket-{n}"));
    store
        .create_ticket(&hash(0), me, &id, TTL, MAX)
        .await
        .expect("ticket");
    assert_eq!(
        store.redeem_ticket(&hash(0)).await.expect("redeem"),
        Some((me, id.clone()))
    );
    assert_eq!(store.redeem_ticket(&hash(0)).await.expect("redeem"), None);
    // Expired: gone, and not redeemable.
    store
        .create_ticket(&hash(1), me, &id, TTL, MAX)
        .await
        .expect("ticket");
    clock(&store).advance(TTL);
    assert_eq!(store.redeem_ticket(&hash(1)).await.expect("redeem"), None);
    // Bounded per owner: of five, the last three are kept; bob's is untouched.
    store
        .create_ticket(&hash(100), other.id, &id, TTL, MAX)
        .await
        .expect("ticket");
    for n in 10..15 {
        clock(&store).advance(Duration::from_millis(1));
        store
            .create_ticket(&hash(n), me, &id, TTL, MAX)
            .await
            .expect("ticket");
    }
    let kept: Vec<bool> = {
        let mut kept = Vec::new();
        for n in 10..15 {
            kept.push(
                store
                    .redeem_ticket(&hash(n))
                    .await
                    .expect("redeem")
                    .is_some(),
            );
        }
        kept
    };
    assert_eq!(kept, [false, false, true, true, true]);
    assert_eq!(
        store.redeem_ticket(&hash(100)).await.expect("redeem"),
        Some((other.id, id.clone()))
    );
}

pub async fn blobs_in_chunks(store: Store) {
    let body: Vec<u8> = (0..pednav::store::CHUNK + 5)
        .map(|i| (i % 7) as u8)
        .collect();
    let mut w = store.blob_writer(true).await.expect("writer");
    for part in body.chunks(100_000) {
        w.write(part).await.expect("write");
    }
    assert_eq!(w.size(), body.len() as u64);
    let staged = w.finish().await.expect("finish");
    assert_eq!(staged.size, body.len() as u64);
    assert_eq!(staged.head.len(), pednav::store::HEAD.min(body.len()));
    use sha2::Digest;
    let digest: [u8; 32] = sha2::Sha256::digest(&body).into();
    assert_eq!(staged.digest, Some(digest));
    // Kept by a session, it is that session's upload.
    let me = owner(&store).await;
    let row = match store
        .create_session(new_session(me), UploadBody::Staged(Box::new(staged)))
        .await
        .expect("create")
    {
        Created::New(r) => r,
        other => panic!("{other:?}"),
    };
    store.sweep_blobs().await.expect("sweep");
    assert_eq!(
        store
            .upload(&row.id)
            .await
            .expect("upload")
            .file()
            .expect("a file")
            .0,
        body
    );
    // A writer not asked for the digest (an upload without an `Idempotency-Key`) takes none,
    // and stores the same bytes.
    let mut w = store.blob_writer(false).await.expect("writer");
    w.write(&body).await.expect("write");
    let staged = w.finish().await.expect("finish");
    assert_eq!((staged.size, staged.digest), (body.len() as u64, None));
    let row = match store
        .create_session(new_session(me), UploadBody::Staged(Box::new(staged)))
        .await
        .expect("create")
    {
        Created::New(r) => r,
        other => panic!("{other:?}"),
    };
    assert_eq!(
        store
            .upload(&row.id)
            .await
            .expect("upload")
            .file()
            .expect("a file")
            .0,
        body
    );
}

pub async fn readiness(store: Store) {
    store
        .writable(Duration::from_secs(5))
        .await
        .expect("a fresh database takes a write");
}
