//! The behaviour every [`JobStore`] must have, as test bodies that run
//! against each backend: `store_conformance!` in a backend's test module makes
//! one `#[tokio::test]` of each.

use std::collections::HashSet;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use super::{
    CancelOutcome, Expired, Idempotency, JobError, JobPage, JobStatus, JobStore, LEASE_EXPIRED,
    ListQuery, NewJob, QueueLimits, StoreError,
};
use crate::solver::IterationInfo;

/// A database for one test. `open` may be called more than once: each call
/// opens the same database again, as a restarted process would.
pub trait Backend {
    fn open(&self) -> impl Future<Output = Arc<dyn JobStore>>;
}

/// `#[tokio::test]`s of every conformance test, on the backend that
/// `$backend` (an async expression) gives; a test whose backend is `None`
/// (its server does not answer, and it said so) passes without running.
macro_rules! store_conformance {
    ($backend:expr) => {
        store_conformance!(@tests $backend;
            a_job_runs_to_success, a_job_fails, cancelling_a_queued_job_ends_it,
            cancelling_a_running_job_asks_its_worker, a_handed_back_job_runs_again,
            a_handed_back_job_with_a_cancel_request_ends_cancelled,
            running_jobs_go_back_to_the_queue_after_a_crash, the_queue_has_a_capacity,
            a_worker_that_lost_its_lease_writes_nothing, heartbeats_keep_a_lease,
            expired_leases_fail_a_job_after_its_attempts,
            the_list_pages_newest_first, delete_removes_jobs_and_their_data,
            counts_include_every_status, jobs_belong_to_their_tenant,
            each_tenant_has_a_queue_limit, an_idempotency_key_enqueues_once);
        store_conformance!(@concurrent $backend;
            concurrent_enqueues_respect_the_capacity, concurrent_claims_never_share_a_job);
    };
    (@tests $backend:expr; $($name:ident),*) => {$(
        #[tokio::test]
        async fn $name() {
            let Some(backend) = $backend.await else {
                return;
            };
            $crate::jobs::store::conformance::$name(&backend).await;
        }
    )*};
    (@concurrent $backend:expr; $($name:ident),*) => {$(
        #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
        async fn $name() {
            let Some(backend) = $backend.await else {
                return;
            };
            $crate::jobs::store::conformance::$name(&backend).await;
        }
    )*};
}
pub(crate) use store_conformance;

/// A lease no test outlives.
const LEASE: Duration = Duration::from_secs(600);

/// A job of tenant `a` whose spec and input name `n`.
pub(super) fn job(n: usize) -> NewJob {
    NewJob {
        tenant: "a".into(),
        spec: serde_json::json!({ "surface": "plane", "n": n }),
        input: format!("mesh {n}").into_bytes(),
        idempotency: None,
    }
}

fn info(iteration: usize) -> IterationInfo {
    IterationInfo {
        iteration,
        max_iterations: 20,
        displacement: 0.125,
        mean_deviation_deg: 3.5,
        folded_cells: 0,
        best_iteration: iteration,
        best_mean_deviation_deg: 3.5,
    }
}

/// Enqueues `job(n)` in a queue with room for it, and returns its id.
pub(super) async fn enqueue_job(store: &dyn JobStore, n: usize) -> String {
    store
        .enqueue(job(n), QueueLimits::total(100))
        .await
        .unwrap()
        .job
        .id
}

/// Enqueues `job(0)` to `job(count - 1)`, and returns their ids in that order.
async fn queued_many(store: &dyn JobStore, count: usize) -> Vec<String> {
    let mut ids = Vec::with_capacity(count);
    for n in 0..count {
        ids.push(enqueue_job(store, n).await);
    }
    ids
}

/// Enqueues `count` jobs (as [`queued_many`]) and claims the first `running`
/// of them; the first succeeds and the second fails.
async fn with_two_finished(store: &dyn JobStore, count: usize, running: usize) -> Vec<String> {
    let ids = queued_many(store, count).await;
    for _ in 0..running {
        store.claim("w", LEASE).await.unwrap().unwrap();
    }
    assert!(store.complete(&ids[0], "w", b"r", b"{}").await.unwrap());
    let error = job_error("solver", "m");
    assert!(store.fail(&ids[1], "w", &error).await.unwrap());
    ids
}

/// A page of every tenant's jobs of every status.
async fn page(store: &dyn JobStore, limit: usize, after: Option<String>) -> JobPage {
    let query = ListQuery {
        limit,
        after,
        ..Default::default()
    };
    store.list(&query).await.unwrap()
}

fn job_error(kind: &str, message: &str) -> JobError {
    JobError {
        kind: kind.into(),
        message: message.into(),
    }
}

/// `worker`'s progress write of iteration `iteration` on job `id`: whether
/// the worker is told to stop.
async fn heartbeat(store: &dyn JobStore, id: &str, worker: &str, iteration: usize) -> bool {
    store
        .progress(id, worker, Some(&info(iteration)), LEASE)
        .await
        .unwrap()
}

async fn status(store: &dyn JobStore, id: &str) -> JobStatus {
    store.get(id).await.unwrap().unwrap().status
}

pub async fn a_job_runs_to_success(backend: &impl Backend) {
    let store = backend.open().await;
    let queued = store
        .enqueue(job(1), QueueLimits::total(10))
        .await
        .unwrap()
        .job;
    assert_eq!(queued.status, JobStatus::Queued);
    assert_eq!(
        queued.spec,
        serde_json::json!({ "surface": "plane", "n": 1 })
    );
    assert_eq!(queued.attempts, 0);
    assert!(queued.started_at_ms.is_none() && queued.finished_at_ms.is_none());
    assert!(uuid::Uuid::parse_str(&queued.id).is_ok());
    assert_eq!(store.get(&queued.id).await.unwrap(), Some(queued.clone()));
    assert_eq!(store.input(&queued.id).await.unwrap().unwrap(), b"mesh 1");
    assert_eq!(store.result(&queued.id).await.unwrap(), None);

    let (running, input) = store.claim("w", LEASE).await.unwrap().unwrap();
    assert_eq!(running.id, queued.id);
    assert_eq!(input, b"mesh 1");
    assert_eq!(running.status, JobStatus::Running);
    assert_eq!(running.attempts, 1);
    assert!(running.started_at_ms.is_some());
    assert!(store.claim("w2", LEASE).await.unwrap().is_none());

    assert!(!heartbeat(&*store, &queued.id, "w", 3).await);
    let got = store.get(&queued.id).await.unwrap().unwrap();
    assert_eq!(got.progress, Some(info(3)));

    assert!(
        store
            .complete(&queued.id, "w", b"adapted", b"{\"ok\":true}")
            .await
            .unwrap()
    );
    let done = store.get(&queued.id).await.unwrap().unwrap();
    assert_eq!(done.status, JobStatus::Succeeded);
    assert!(done.finished_at_ms.is_some());
    assert_eq!(done.progress, Some(info(3)));
    assert_eq!(done.error, None);
    assert_eq!(store.result(&queued.id).await.unwrap().unwrap(), b"adapted");
    assert_eq!(
        store.report(&queued.id).await.unwrap().unwrap(),
        b"{\"ok\":true}"
    );
    assert_eq!(store.input(&queued.id).await.unwrap().unwrap(), b"mesh 1");

    // Finished: no second ending, no progress.
    assert!(
        !store
            .complete(&queued.id, "w", b"again", b"{}")
            .await
            .unwrap()
    );
    assert!(
        !store
            .fail(&queued.id, "w", &job_error("x", "y"))
            .await
            .unwrap()
    );
    assert!(!store.finish_cancelled(&queued.id, "w").await.unwrap());
    assert!(!store.requeue(&queued.id, "w").await.unwrap());
    assert!(heartbeat(&*store, &queued.id, "w", 4).await);
    assert_eq!(store.get(&queued.id).await.unwrap().unwrap(), done);
    assert_eq!(store.result(&queued.id).await.unwrap().unwrap(), b"adapted");

    // Unknown ids.
    assert_eq!(store.get("nope").await.unwrap(), None);
    assert_eq!(store.input("nope").await.unwrap(), None);
    assert!(!store.complete("nope", "w", b"", b"").await.unwrap());
    assert!(heartbeat(&*store, "nope", "w", 1).await);
    assert_eq!(store.cancel("nope").await.unwrap(), CancelOutcome::NotFound);
}

pub async fn a_job_fails(backend: &impl Backend) {
    let store = backend.open().await;
    let id = enqueue_job(&*store, 1).await;
    // Not running yet: fail does nothing.
    let error = job_error("solver", "folded cells");
    assert!(!store.fail(&id, "w", &error).await.unwrap());
    assert_eq!(status(&*store, &id).await, JobStatus::Queued);

    store.claim("w", LEASE).await.unwrap().unwrap();
    assert!(store.fail(&id, "w", &error).await.unwrap());
    let failed = store.get(&id).await.unwrap().unwrap();
    assert_eq!(failed.status, JobStatus::Failed);
    assert_eq!(failed.error, Some(error));
    assert!(failed.finished_at_ms.is_some());
    assert_eq!(store.result(&id).await.unwrap(), None);
    assert!(!store.complete(&id, "w", b"late", b"{}").await.unwrap());
    assert_eq!(status(&*store, &id).await, JobStatus::Failed);
    assert!(matches!(store.cancel(&id).await.unwrap(), CancelOutcome::Finished(j) if j == failed));
}

pub async fn cancelling_a_queued_job_ends_it(backend: &impl Backend) {
    let store = backend.open().await;
    let id = enqueue_job(&*store, 1).await;
    let CancelOutcome::Cancelled(cancelled) = store.cancel(&id).await.unwrap() else {
        panic!("expected Cancelled");
    };
    assert_eq!(cancelled.status, JobStatus::Cancelled);
    assert!(cancelled.finished_at_ms.is_some());
    assert!(store.claim("w", LEASE).await.unwrap().is_none());
    assert_eq!(
        store.cancel(&id).await.unwrap(),
        CancelOutcome::Finished(cancelled)
    );
}

pub async fn cancelling_a_running_job_asks_its_worker(backend: &impl Backend) {
    let store = backend.open().await;
    let id = enqueue_job(&*store, 1).await;
    store.claim("w", LEASE).await.unwrap().unwrap();
    assert!(!heartbeat(&*store, &id, "w", 1).await);

    let CancelOutcome::Requested(requested) = store.cancel(&id).await.unwrap() else {
        panic!("expected Requested");
    };
    assert_eq!(requested.status, JobStatus::Running);
    assert!(requested.cancel_requested);
    // Asking again changes nothing.
    assert!(matches!(
        store.cancel(&id).await.unwrap(),
        CancelOutcome::Requested(_)
    ));

    assert!(heartbeat(&*store, &id, "w", 2).await);
    assert!(store.finish_cancelled(&id, "w").await.unwrap());
    let cancelled = store.get(&id).await.unwrap().unwrap();
    assert_eq!(cancelled.status, JobStatus::Cancelled);
    assert!(cancelled.finished_at_ms.is_some());
    assert_eq!(cancelled.progress, Some(info(2)));

    // A late result does not overwrite the cancellation.
    assert!(!store.complete(&id, "w", b"late", b"{}").await.unwrap());
    assert_eq!(store.get(&id).await.unwrap().unwrap(), cancelled);
    assert_eq!(store.result(&id).await.unwrap(), None);
    assert!(!store.finish_cancelled(&id, "w").await.unwrap());
}

pub async fn a_handed_back_job_runs_again(backend: &impl Backend) {
    let store = backend.open().await;
    let first = enqueue_job(&*store, 1).await;
    let second = enqueue_job(&*store, 2).await;
    let (claimed, _) = store.claim("w", LEASE).await.unwrap().unwrap();
    assert_eq!(claimed.id, first);
    heartbeat(&*store, &first, "w", 5).await;

    assert!(store.requeue(&first, "w").await.unwrap());
    let requeued = store.get(&first).await.unwrap().unwrap();
    assert_eq!(requeued.status, JobStatus::Queued);
    assert_eq!(requeued.started_at_ms, None);
    assert_eq!(requeued.progress, None);
    assert_eq!(requeued.attempts, 1);
    assert!(!store.requeue(&first, "w").await.unwrap());
    assert!(!store.requeue(&second, "w").await.unwrap());

    // It keeps its place at the head of the queue.
    let (again, input) = store.claim("w2", LEASE).await.unwrap().unwrap();
    assert_eq!(again.id, first);
    assert_eq!(again.attempts, 2);
    assert_eq!(input, b"mesh 1");
}

pub async fn a_handed_back_job_with_a_cancel_request_ends_cancelled(backend: &impl Backend) {
    let store = backend.open().await;
    let id = enqueue_job(&*store, 1).await;
    store.claim("w", LEASE).await.unwrap().unwrap();
    store.cancel(&id).await.unwrap();
    assert!(store.requeue(&id, "w").await.unwrap());
    assert_eq!(status(&*store, &id).await, JobStatus::Cancelled);
    assert!(store.claim("w", LEASE).await.unwrap().is_none());
}

pub async fn running_jobs_go_back_to_the_queue_after_a_crash(backend: &impl Backend) {
    let (a, b, c, d) = {
        let store = backend.open().await;
        let a = enqueue_job(&*store, 1).await;
        let b = enqueue_job(&*store, 2).await;
        let c = enqueue_job(&*store, 3).await;
        let d = enqueue_job(&*store, 4).await;
        // The leases of a process that died have run out by the time the
        // next one starts (a shared store takes back only those).
        store.claim("w", Duration::ZERO).await.unwrap().unwrap();
        store.claim("w2", Duration::ZERO).await.unwrap().unwrap();
        store.claim("w", Duration::ZERO).await.unwrap().unwrap();
        store
            .progress(&a, "w", Some(&info(2)), Duration::ZERO)
            .await
            .unwrap();
        store.cancel(&c).await.unwrap();
        // The process dies: the store is dropped without closing it.
        (a, b, c, d)
    };
    tokio::time::sleep(Duration::from_millis(5)).await;
    let store = backend.open().await;
    assert_eq!(status(&*store, &a).await, JobStatus::Running);
    assert_eq!(status(&*store, &b).await, JobStatus::Running);
    assert_eq!(status(&*store, &c).await, JobStatus::Running);
    assert_eq!(status(&*store, &d).await, JobStatus::Queued);

    assert_eq!(store.requeue_running().await.unwrap(), 2);
    for id in [&a, &b] {
        let job = store.get(id).await.unwrap().unwrap();
        assert_eq!(job.status, JobStatus::Queued);
        assert_eq!(job.attempts, 1);
        assert_eq!(job.progress, None);
        assert_eq!(job.started_at_ms, None);
    }
    // Its cancellation had been asked for: it does not run again.
    assert_eq!(status(&*store, &c).await, JobStatus::Cancelled);
    assert_eq!(store.requeue_running().await.unwrap(), 0);

    // The queue order is the enqueue order.
    let mut order = Vec::new();
    while let Some((job, input)) = store.claim("w", LEASE).await.unwrap() {
        assert_eq!(store.input(&job.id).await.unwrap().unwrap(), input);
        order.push(job.id);
    }
    assert_eq!(order, [a, b, d]);
}

pub async fn the_queue_has_a_capacity(backend: &impl Backend) {
    let store = backend.open().await;
    let ids: Vec<String> = {
        let mut ids = Vec::new();
        for n in 0..3 {
            ids.push(
                store
                    .enqueue(job(n), QueueLimits::total(3))
                    .await
                    .unwrap()
                    .job
                    .id,
            );
        }
        ids
    };
    match store.enqueue(job(3), QueueLimits::total(3)).await {
        Err(StoreError::QueueFull { capacity: 3 }) => {}
        other => panic!("expected QueueFull, got {other:?}"),
    }
    assert_eq!(page(&*store, 10, None).await.jobs.len(), 3);

    // Running, cancelled and finished jobs do not count.
    store.claim("w", LEASE).await.unwrap().unwrap();
    store.enqueue(job(4), QueueLimits::total(3)).await.unwrap();
    assert!(store.enqueue(job(5), QueueLimits::total(3)).await.is_err());
    store.cancel(&ids[1]).await.unwrap();
    store.enqueue(job(6), QueueLimits::total(3)).await.unwrap();
    assert!(store.enqueue(job(7), QueueLimits::total(3)).await.is_err());
    store.complete(&ids[0], "w", b"r", b"{}").await.unwrap();
    assert!(store.enqueue(job(8), QueueLimits::total(3)).await.is_err());
    assert!(matches!(
        store.enqueue(job(9), QueueLimits::total(0)).await,
        Err(StoreError::QueueFull { capacity: 0 })
    ));
}

pub async fn concurrent_enqueues_respect_the_capacity(backend: &impl Backend) {
    let store = backend.open().await;
    let tasks: Vec<_> = (0..24)
        .map(|n| {
            let store = Arc::clone(&store);
            tokio::spawn(async move { store.enqueue(job(n), QueueLimits::total(10)).await })
        })
        .collect();
    let mut accepted = 0;
    for task in tasks {
        match task.await.unwrap() {
            Ok(_) => accepted += 1,
            Err(StoreError::QueueFull { capacity: 10 }) => {}
            Err(e) => panic!("unexpected error: {e}"),
        }
    }
    assert_eq!(accepted, 10);
    let counts = store.counts().await.unwrap();
    assert_eq!(counts[0], (JobStatus::Queued, 10));
}

pub async fn concurrent_claims_never_share_a_job(backend: &impl Backend) {
    let store = backend.open().await;
    let mut enqueued = HashSet::new();
    for n in 0..50 {
        enqueued.insert(enqueue_job(&*store, n).await);
    }
    let tasks: Vec<_> = (0..8)
        .map(|t| {
            let store = Arc::clone(&store);
            tokio::spawn(async move {
                let worker = format!("w{t}");
                let mut mine = Vec::new();
                while let Some((job, input)) = store.claim(&worker, LEASE).await.unwrap() {
                    assert_eq!(job.status, JobStatus::Running);
                    assert_eq!(job.attempts, 1);
                    assert_eq!(input, format!("mesh {}", job.spec["n"]).into_bytes());
                    mine.push(job.id);
                    tokio::task::yield_now().await;
                }
                mine
            })
        })
        .collect();
    let mut claimed = Vec::new();
    for task in tasks {
        claimed.extend(task.await.unwrap());
    }
    assert_eq!(claimed.len(), 50, "every job claimed exactly once");
    let unique: HashSet<String> = claimed.into_iter().collect();
    assert_eq!(unique, enqueued);
    let counts = store.counts().await.unwrap();
    assert!(counts.contains(&(JobStatus::Running, 50)));
    assert!(counts.contains(&(JobStatus::Queued, 0)));
}

pub async fn the_list_pages_newest_first(backend: &impl Backend) {
    let store = backend.open().await;
    // Jobs 0..5 run; 0 and 1 finish.
    let ids = with_two_finished(&*store, 23, 5).await;

    let newest_first: Vec<String> = ids.iter().rev().cloned().collect();
    let store_ref = &store;
    let pages = move |status: Option<JobStatus>, limit: usize| {
        let store = store_ref;
        async move {
            let mut seen = Vec::new();
            let mut after = None;
            let mut pages = 0;
            loop {
                let page = store
                    .list(&ListQuery {
                        tenant: None,
                        status,
                        limit,
                        after: after.clone(),
                    })
                    .await
                    .unwrap();
                assert!(page.jobs.len() <= limit);
                pages += 1;
                seen.extend(page.jobs.into_iter().map(|j| (j.id, j.status)));
                match page.next {
                    Some(next) => after = Some(next),
                    None => break,
                }
            }
            (seen, pages)
        }
    };

    let (all, n_pages) = pages(None, 5).await;
    assert_eq!(n_pages, 5);
    assert_eq!(
        all.iter().map(|(id, _)| id.clone()).collect::<Vec<_>>(),
        newest_first
    );
    // An exact multiple of the limit has no empty last page.
    let (all, n_pages) = pages(None, 23).await;
    assert_eq!((all.len(), n_pages), (23, 1));
    let (one_by_one, n_pages) = pages(None, 1).await;
    assert_eq!((one_by_one.len(), n_pages), (23, 23));

    let (queued, _) = pages(Some(JobStatus::Queued), 4).await;
    assert_eq!(
        queued.iter().map(|(id, _)| id.clone()).collect::<Vec<_>>(),
        newest_first[..18]
    );
    assert!(queued.iter().all(|(_, s)| *s == JobStatus::Queued));
    let (running, _) = pages(Some(JobStatus::Running), 2).await;
    assert_eq!(
        running.iter().map(|(id, _)| id.clone()).collect::<Vec<_>>(),
        [ids[4].clone(), ids[3].clone(), ids[2].clone()]
    );
    let (cancelled, _) = pages(Some(JobStatus::Cancelled), 2).await;
    assert!(cancelled.is_empty());

    // Jobs enqueued while paging come before the cursor, not into later pages.
    let first = page(&*store, 10, None).await;
    store
        .enqueue(job(99), QueueLimits::total(100))
        .await
        .unwrap();
    let second = page(&*store, 10, first.next.clone()).await;
    assert_eq!(second.jobs[0].id, newest_first[10]);

    // Bad cursors and a zero limit give an empty page, not an error.
    for bad in ["", "abc", "12x", "1e3"] {
        let page = page(&*store, 10, Some(bad.into())).await;
        assert!(page.jobs.is_empty() && page.next.is_none(), "{bad}");
    }
    let page = page(&*store, 0, None).await;
    assert!(page.jobs.is_empty() && page.next.is_none());
}

pub async fn delete_removes_jobs_and_their_data(backend: &impl Backend) {
    let store = backend.open().await;
    let done = enqueue_job(&*store, 1).await;
    let running = enqueue_job(&*store, 2).await;
    let queued = enqueue_job(&*store, 3).await;
    store.claim("w", LEASE).await.unwrap().unwrap();
    store.claim("w", LEASE).await.unwrap().unwrap();
    store.complete(&done, "w", b"r", b"{}").await.unwrap();

    // a running job's worker is told to stop, and its result is not written
    assert!(store.delete(&running).await.unwrap());
    assert!(heartbeat(&*store, &running, "w", 1).await);
    assert!(!store.complete(&running, "w", b"r", b"{}").await.unwrap());
    assert_eq!(store.get(&running).await.unwrap(), None);
    assert_eq!(status(&*store, &queued).await, JobStatus::Queued);

    assert!(store.delete(&done).await.unwrap());
    assert_eq!(store.get(&done).await.unwrap(), None);
    assert_eq!(store.input(&done).await.unwrap(), None);
    assert_eq!(store.result(&done).await.unwrap(), None);
    assert!(!store.delete(&done).await.unwrap());
    assert!(!store.delete("nope").await.unwrap());
    assert_eq!(store.report(&done).await.unwrap(), None);

    // The newest job (queued) can be deleted, and the cursor (the insertion
    // counter) of a job enqueued after it is not the deleted one's: counters
    // are never reused.
    let newest_cursor = |store: Arc<dyn JobStore>| async move {
        let page = page(&*store, 1, None).await;
        page.next.expect("a next page").parse::<i64>().unwrap()
    };
    let newest = enqueue_job(&*store, 5).await;
    let before = newest_cursor(Arc::clone(&store)).await;
    assert!(store.delete(&newest).await.unwrap());
    let newer = enqueue_job(&*store, 4).await;
    let after = newest_cursor(Arc::clone(&store)).await;
    assert!(after > before, "cursor {after} after {before}");
    assert_eq!(page(&*store, 10, None).await.jobs[0].id, newer);
}

pub async fn counts_include_every_status(backend: &impl Backend) {
    let store = backend.open().await;
    let zero: Vec<_> = JobStatus::ALL.iter().map(|&s| (s, 0)).collect();
    assert_eq!(store.counts().await.unwrap(), zero);
    store.ping().await.unwrap();

    let ids = with_two_finished(&*store, 6, 4).await;
    store.cancel(&ids[5]).await.unwrap();
    assert_eq!(
        store.counts().await.unwrap(),
        [
            (JobStatus::Queued, 1),
            (JobStatus::Running, 2),
            (JobStatus::Succeeded, 1),
            (JobStatus::Failed, 1),
            (JobStatus::Cancelled, 1),
        ]
    );
}

/// Lets every lease taken with `Duration::ZERO` run out.
async fn let_zero_leases_expire() {
    tokio::time::sleep(Duration::from_millis(5)).await;
}

pub async fn a_worker_that_lost_its_lease_writes_nothing(backend: &impl Backend) {
    let store = backend.open().await;
    let id = enqueue_job(&*store, 1).await;
    store.claim("a", Duration::ZERO).await.unwrap().unwrap();
    let_zero_leases_expire().await;
    let expired = store.requeue_expired(3).await.unwrap();
    assert_eq!(
        expired,
        Expired {
            requeued: 1,
            failed: 0
        }
    );
    assert_eq!(status(&*store, &id).await, JobStatus::Queued);
    let (again, _) = store.claim("b", LEASE).await.unwrap().unwrap();
    assert_eq!((again.id.as_str(), again.attempts), (id.as_str(), 2));

    // a's heartbeat tells it to stop, and nothing it sends is recorded
    assert!(heartbeat(&*store, &id, "a", 7).await);
    assert!(!store.complete(&id, "a", b"a's", b"{}").await.unwrap());
    let error = job_error("solver", "a");
    assert!(!store.fail(&id, "a", &error).await.unwrap());
    assert!(!store.finish_cancelled(&id, "a").await.unwrap());
    assert!(!store.requeue(&id, "a").await.unwrap());
    let job = store.get(&id).await.unwrap().unwrap();
    assert_eq!((job.status, job.progress), (JobStatus::Running, None));

    // b owns it
    assert!(!heartbeat(&*store, &id, "b", 3).await);
    assert!(store.complete(&id, "b", b"b's", b"{}").await.unwrap());
    assert_eq!(store.result(&id).await.unwrap().unwrap(), b"b's");
    assert_eq!(store.requeue_expired(3).await.unwrap(), Expired::default());
}

pub async fn heartbeats_keep_a_lease(backend: &impl Backend) {
    let store = backend.open().await;
    let id = enqueue_job(&*store, 1).await;
    store.claim("w", Duration::ZERO).await.unwrap().unwrap();
    // a heartbeat without progress renews the lease and keeps the progress
    assert!(!heartbeat(&*store, &id, "w", 2).await);
    assert!(!store.progress(&id, "w", None, LEASE).await.unwrap());
    let_zero_leases_expire().await;
    assert_eq!(store.requeue_expired(3).await.unwrap(), Expired::default());
    let job = store.get(&id).await.unwrap().unwrap();
    assert_eq!(
        (job.status, job.progress),
        (JobStatus::Running, Some(info(2)))
    );
    // once it stops beating, the lease runs out
    assert!(
        !store
            .progress(&id, "w", None, Duration::ZERO)
            .await
            .unwrap()
    );
    let_zero_leases_expire().await;
    assert_eq!(store.requeue_expired(3).await.unwrap().requeued, 1);
}

pub async fn expired_leases_fail_a_job_after_its_attempts(backend: &impl Backend) {
    let store = backend.open().await;
    let id = enqueue_job(&*store, 1).await;
    let cancelled = enqueue_job(&*store, 2).await;
    for attempt in 1..=2 {
        let (job, _) = store.claim("w", Duration::ZERO).await.unwrap().unwrap();
        assert_eq!((job.id.as_str(), job.attempts), (id.as_str(), attempt));
        let_zero_leases_expire().await;
        let expired = store.requeue_expired(2).await.unwrap();
        if attempt == 1 {
            assert_eq!(
                expired,
                Expired {
                    requeued: 1,
                    failed: 0
                }
            );
        } else {
            assert_eq!(
                expired,
                Expired {
                    requeued: 0,
                    failed: 1
                }
            );
        }
    }
    let failed = store.get(&id).await.unwrap().unwrap();
    assert_eq!(failed.status, JobStatus::Failed);
    let error = failed.error.unwrap();
    assert_eq!(error.kind, LEASE_EXPIRED);
    assert!(error.message.contains("2 attempts"), "{}", error.message);
    assert!(failed.finished_at_ms.is_some());

    // a job whose cancellation was asked for ends cancelled, not queued
    store.claim("w", Duration::ZERO).await.unwrap().unwrap();
    store.cancel(&cancelled).await.unwrap();
    let_zero_leases_expire().await;
    assert_eq!(store.requeue_expired(2).await.unwrap(), Expired::default());
    assert_eq!(status(&*store, &cancelled).await, JobStatus::Cancelled);
}

fn job_of(tenant: &str, n: usize) -> NewJob {
    NewJob {
        tenant: tenant.into(),
        ..job(n)
    }
}

fn keyed(tenant: &str, n: usize, key: &str, hash: &str) -> NewJob {
    NewJob {
        idempotency: Some(Idempotency {
            key: key.into(),
            request_hash: hash.into(),
        }),
        ..job_of(tenant, n)
    }
}

pub async fn jobs_belong_to_their_tenant(backend: &impl Backend) {
    let store = backend.open().await;
    let cap = QueueLimits::total(10);
    let a1 = store.enqueue(job_of("a", 1), cap).await.unwrap().job;
    let b1 = store.enqueue(job_of("b", 2), cap).await.unwrap().job;
    let a2 = store.enqueue(job_of("a", 3), cap).await.unwrap().job;
    assert_eq!((a1.tenant.as_str(), b1.tenant.as_str()), ("a", "b"));
    assert_eq!(store.get(&b1.id).await.unwrap().unwrap().tenant, "b");
    let ids = |tenant: Option<&str>, status: Option<JobStatus>| {
        let store = Arc::clone(&store);
        let tenant = tenant.map(str::to_string);
        async move {
            store
                .list(&ListQuery {
                    tenant,
                    status,
                    limit: 10,
                    after: None,
                })
                .await
                .unwrap()
                .jobs
                .into_iter()
                .map(|j| j.id)
                .collect::<Vec<_>>()
        }
    };
    assert_eq!(
        ids(Some("a"), None).await,
        vec![a2.id.clone(), a1.id.clone()]
    );
    assert_eq!(ids(Some("b"), None).await, vec![b1.id.clone()]);
    assert!(ids(Some("c"), None).await.is_empty());
    assert_eq!(ids(None, None).await.len(), 3);
    // the status filter and the tenant filter combine
    store.claim("w", LEASE).await.unwrap().unwrap();
    assert_eq!(
        ids(Some("a"), Some(JobStatus::Queued)).await,
        vec![a2.id.clone()]
    );
    assert_eq!(
        ids(Some("a"), Some(JobStatus::Running)).await,
        vec![a1.id.clone()]
    );
    // paging within a tenant: the cursor of a's first page leads to a's rest
    let page = store
        .list(&ListQuery {
            tenant: Some("a".into()),
            status: None,
            limit: 1,
            after: None,
        })
        .await
        .unwrap();
    let rest = store
        .list(&ListQuery {
            tenant: Some("a".into()),
            status: None,
            limit: 5,
            after: page.next,
        })
        .await
        .unwrap();
    assert_eq!(rest.jobs.len(), 1);
    assert_eq!(rest.jobs[0].id, a1.id);
    // a store reopened (a restarted process) keeps the tenants
    let store = backend.open().await;
    assert_eq!(store.get(&a2.id).await.unwrap().unwrap().tenant, "a");
}

pub async fn each_tenant_has_a_queue_limit(backend: &impl Backend) {
    let store = backend.open().await;
    let limits = QueueLimits {
        capacity: 4,
        per_tenant: 2,
    };
    let a = store.enqueue(job_of("a", 1), limits).await.unwrap().job;
    store.enqueue(job_of("a", 2), limits).await.unwrap();
    match store.enqueue(job_of("a", 3), limits).await {
        Err(StoreError::TenantQueueFull { tenant, limit: 2 }) => assert_eq!(tenant, "a"),
        other => panic!("expected TenantQueueFull, got {other:?}"),
    }
    // another tenant is not held back by a's queue
    store.enqueue(job_of("b", 4), limits).await.unwrap();
    store.enqueue(job_of("b", 5), limits).await.unwrap();
    // a running job no longer counts against its tenant
    let (claimed, _) = store.claim("w", LEASE).await.unwrap().unwrap();
    assert_eq!(claimed.id, a.id);
    store.enqueue(job_of("a", 6), limits).await.unwrap();
    // the total capacity still holds over every tenant
    match store.enqueue(job_of("c", 7), limits).await {
        Err(StoreError::QueueFull { capacity: 4 }) => {}
        other => panic!("expected QueueFull, got {other:?}"),
    }
}

pub async fn an_idempotency_key_enqueues_once(backend: &impl Backend) {
    let store = backend.open().await;
    let cap = QueueLimits::total(3);
    let first = store.enqueue(keyed("a", 1, "k1", "h1"), cap).await.unwrap();
    assert!(!first.replayed);
    // the same key and request: the same job, nothing new queued
    let again = store.enqueue(keyed("a", 1, "k1", "h1"), cap).await.unwrap();
    assert!(again.replayed);
    assert_eq!(again.job.id, first.job.id);
    assert_eq!(store.counts().await.unwrap()[0], (JobStatus::Queued, 1));
    // the same key with another request: a conflict naming the job
    match store.enqueue(keyed("a", 2, "k1", "h2"), cap).await {
        Err(StoreError::IdempotencyConflict { key, job_id }) => {
            assert_eq!(
                (key.as_str(), job_id.as_str()),
                ("k1", first.job.id.as_str())
            );
        }
        other => panic!("expected IdempotencyConflict, got {other:?}"),
    }
    // keys are per tenant
    let other = store.enqueue(keyed("b", 1, "k1", "h1"), cap).await.unwrap();
    assert!(!other.replayed);
    assert_ne!(other.job.id, first.job.id);
    // a replay is answered even when the queue is full, and whatever the
    // job's status has become
    store.enqueue(job_of("c", 3), cap).await.unwrap();
    assert!(matches!(
        store.enqueue(job_of("c", 4), cap).await,
        Err(StoreError::QueueFull { .. })
    ));
    store.claim("w", LEASE).await.unwrap().unwrap();
    store
        .complete(&first.job.id, "w", b"r", b"{}")
        .await
        .unwrap();
    let later = store.enqueue(keyed("a", 1, "k1", "h1"), cap).await.unwrap();
    assert!(later.replayed);
    assert_eq!(later.job.status, JobStatus::Succeeded);
    // a deleted job frees its key
    assert!(store.delete(&first.job.id).await.unwrap());
    let fresh = store.enqueue(keyed("a", 9, "k1", "h9"), cap).await.unwrap();
    assert!(!fresh.replayed);
    assert_ne!(fresh.job.id, first.job.id);
}
