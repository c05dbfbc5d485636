//! The job store: jobs, their inputs, results and reports, behind one trait so
//! that the embedded SQLite store ([`sqlite`]) and a shared PostgreSQL store
//! ([`postgres`]) are interchangeable (picked from the store URL by
//! [`crate::jobs::open`]). The backends import from here, never the other way.
//!
//! State machine: `queued → running → succeeded | failed | cancelled`, and
//! `queued → cancelled`. A running job goes back to `queued` when the service
//! hands it back (shutdown) or restarts after a crash ([`JobStore::requeue_running`]).
//! Writes that finish a job only apply while it is `running`, so a late
//! result can never overwrite a cancellation.

#[cfg(test)]
mod conformance;
pub mod postgres;
mod rows;
mod sql;
pub mod sqlite;

use std::sync::Arc;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tokio_util::sync::CancellationToken;

use crate::solver::IterationInfo;

/// Where a job is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobStatus {
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Succeeded,
        JobStatus::Failed,
        JobStatus::Cancelled,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    pub fn parse(s: &str) -> Option<JobStatus> {
        JobStatus::ALL.into_iter().find(|j| j.as_str() == s)
    }

    /// Succeeded, failed or cancelled: nothing more will happen to the job.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled
        )
    }
}

impl std::fmt::Display for JobStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a job failed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobError {
    /// A stable word: `invalid_input` (the job's input cannot be solved),
    /// `solver` (the solver broke an invariant), `timeout` (it ran longer
    /// than the job time limit), `lease_expired`, `internal`.
    pub kind: String,
    pub message: String,
}

/// The tenant of jobs submitted to a service that runs without tokens
/// (`--insecure-no-auth`, or on a loopback address), and of jobs stored
/// before tenants existed.
pub const ANONYMOUS_TENANT: &str = "anonymous";

/// A job as stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobRecord {
    pub id: String,
    /// Who submitted it: only this tenant sees it.
    pub tenant: String,
    pub status: JobStatus,
    /// What to do: `{"surface": …, "params": …, "mesh": {"nodes", "cells", "source"}}`.
    pub spec: serde_json::Value,
    /// Milliseconds since the Unix epoch.
    pub created_at_ms: i64,
    pub started_at_ms: Option<i64>,
    pub finished_at_ms: Option<i64>,
    /// The last iteration's progress of a running (or finished) job.
    pub progress: Option<IterationInfo>,
    pub error: Option<JobError>,
    /// How many times a worker has claimed the job.
    pub attempts: u32,
    /// A cancellation was asked for while the job was running.
    pub cancel_requested: bool,
}

/// A job to enqueue: its tenant, its description and its input mesh (JSON
/// mesh format), and the idempotency key it was submitted under, if any.
#[derive(Clone, Debug)]
pub struct NewJob {
    pub tenant: String,
    pub spec: serde_json::Value,
    pub input: Vec<u8>,
    pub idempotency: Option<Idempotency>,
}

/// An `Idempotency-Key` and the digest of the request it came with: the same
/// key from the same tenant enqueues at most one job, as long as that job is
/// stored (a deleted job frees its key).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Idempotency {
    pub key: String,
    /// A digest of what was asked (spec and input), to tell a retry of the
    /// same request from a different request under a reused key.
    pub request_hash: String,
}

/// How many jobs may wait in the queue: in all, and per tenant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QueueLimits {
    pub capacity: usize,
    pub per_tenant: usize,
}

impl QueueLimits {
    /// `capacity` jobs in all, with no tenant bound below it.
    pub fn total(capacity: usize) -> QueueLimits {
        QueueLimits {
            capacity,
            per_tenant: capacity,
        }
    }
}

/// What [`JobStore::enqueue`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct Enqueued {
    pub job: JobRecord,
    /// The request repeated an earlier one under the same idempotency key:
    /// `job` is that earlier job, and nothing new was queued.
    pub replayed: bool,
}

/// A page of the job list, newest first.
#[derive(Clone, Debug, Default)]
pub struct ListQuery {
    /// Only this tenant's jobs (`None`: every tenant's, for operators and tests).
    pub tenant: Option<String>,
    pub status: Option<JobStatus>,
    /// At most this many jobs (the caller bounds it).
    pub limit: usize,
    /// Continue after this cursor (from [`JobPage::next`]).
    pub after: Option<String>,
}

#[derive(Clone, Debug)]
pub struct JobPage {
    pub jobs: Vec<JobRecord>,
    /// Cursor of the next page, if there is one.
    pub next: Option<String>,
}

/// What a cancellation request did.
#[derive(Clone, Debug, PartialEq)]
pub enum CancelOutcome {
    /// The job was queued and is now cancelled.
    Cancelled(JobRecord),
    /// The job is running; its worker will stop within one iteration.
    Requested(JobRecord),
    /// The job had already finished; nothing changed.
    Finished(JobRecord),
    NotFound,
}

/// What [`JobStore::requeue_expired`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Expired {
    /// Back in the queue, for another attempt.
    pub requeued: u64,
    /// Failed: they had had their attempts.
    pub failed: u64,
}

/// The error kind of a job that failed because its lease kept expiring.
pub const LEASE_EXPIRED: &str = "lease_expired";

/// A store failure.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("the queue is full ({capacity} jobs waiting)")]
    QueueFull { capacity: usize },
    #[error("tenant '{tenant}' has {limit} jobs waiting, its limit")]
    TenantQueueFull { tenant: String, limit: usize },
    #[error("the Idempotency-Key '{key}' was used for job {job_id} with a different request")]
    IdempotencyConflict { key: String, job_id: String },
    #[error("the job store is unavailable: {0}")]
    Unavailable(String),
    #[error("the job store failed: {0}")]
    Backend(String),
    #[error("unsupported store URL '{0}' (expected sqlite://PATH or postgres://…)")]
    BadUrl(String),
}

/// Persistent jobs. Every method is atomic.
#[async_trait::async_trait]
pub trait JobStore: Send + Sync + 'static {
    /// Adds a queued job, unless `limits.capacity` jobs are already queued
    /// ([`StoreError::QueueFull`]) or `limits.per_tenant` of its tenant's
    /// ([`StoreError::TenantQueueFull`]). With an idempotency key the tenant
    /// has used before, nothing is added: the earlier job comes back
    /// (`replayed`) if the request hash matches, else
    /// [`StoreError::IdempotencyConflict`]; a replay is answered even when
    /// the queue is full.
    async fn enqueue(&self, job: NewJob, limits: QueueLimits) -> Result<Enqueued, StoreError>;
    async fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError>;
    /// Jobs newest first (in the order they were enqueued), optionally of one status.
    async fn list(&self, query: &ListQuery) -> Result<JobPage, StoreError>;
    async fn input(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError>;
    /// The adapted mesh (JSON mesh format) of a succeeded job.
    async fn result(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError>;
    /// The report (JSON) of a succeeded job.
    async fn report(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError>;
    /// Moves the oldest queued job to `running` for `worker` (attempts + 1,
    /// started now, its lease running for `lease`) and returns it with its
    /// input; `None` when nothing is queued.
    async fn claim(
        &self,
        worker: &str,
        lease: Duration,
    ) -> Result<Option<(JobRecord, Vec<u8>)>, StoreError>;
    /// The heartbeat of `worker` running job `id`: renews its lease for
    /// `lease` and records `progress` if given. Returns true when the worker
    /// should stop: a cancellation was requested, or the job is no longer
    /// running, or no longer `worker`'s (its lease expired and the job went
    /// back to the queue, or it is gone).
    async fn progress(
        &self,
        id: &str,
        worker: &str,
        progress: Option<&IterationInfo>,
        lease: Duration,
    ) -> Result<bool, StoreError>;
    /// running → succeeded with its result and report. False if it was not
    /// running or not `worker`'s: then nothing is written.
    async fn complete(
        &self,
        id: &str,
        worker: &str,
        result: &[u8],
        report: &[u8],
    ) -> Result<bool, StoreError>;
    /// running → failed. False if it was not running or not `worker`'s.
    async fn fail(&self, id: &str, worker: &str, error: &JobError) -> Result<bool, StoreError>;
    /// Asks for a job's cancellation (see [`CancelOutcome`]).
    async fn cancel(&self, id: &str) -> Result<CancelOutcome, StoreError>;
    /// running → cancelled, when `worker` stopped on a request. False if it
    /// was not running or not `worker`'s.
    async fn finish_cancelled(&self, id: &str, worker: &str) -> Result<bool, StoreError>;
    /// running → queued: `worker` hands a job back (shutdown). A job whose
    /// cancellation was requested goes to cancelled instead. False if it was
    /// not running or not `worker`'s.
    async fn requeue(&self, id: &str, worker: &str) -> Result<bool, StoreError>;
    /// On start, after a crash: the running jobs this process may take back
    /// go to queued (or cancelled, as in [`JobStore::requeue`]). For a store
    /// only one process uses (SQLite) that is every running job; for a shared
    /// one (PostgreSQL) only those whose lease has expired, as
    /// [`JobStore::requeue_expired`] with no attempt limit. Returns how many
    /// went back to the queue.
    async fn requeue_running(&self) -> Result<u64, StoreError>;
    /// Running jobs whose lease has expired (their worker died, hung or was
    /// cut off): back to queued, or failed once they have had `max_attempts`
    /// claims, or cancelled when that was asked for.
    async fn requeue_expired(&self, max_attempts: u32) -> Result<Expired, StoreError>;
    /// Deletes a job and its data, whatever its status; false if there is no
    /// such job. A worker running it learns at its next progress write (which
    /// answers "stop" for a job that is gone) and its result is never written.
    async fn delete(&self, id: &str) -> Result<bool, StoreError>;
    /// How many jobs are in each status.
    async fn counts(&self) -> Result<Vec<(JobStatus, u64)>, StoreError>;
    /// Checks that the store answers.
    async fn ping(&self) -> Result<(), StoreError>;
    /// Until `shutdown`: wakes `wake`'s waiters whenever any process sharing
    /// the store enqueues a job (or hands one back), so idle workers start at
    /// once rather than at their next poll. The default, for a store only this
    /// process uses (whose submit handler wakes the workers itself), waits for
    /// the shutdown.
    async fn watch_queue(&self, wake: Arc<tokio::sync::Notify>, shutdown: CancellationToken) {
        let _ = wake;
        shutdown.cancelled().await;
    }
}
