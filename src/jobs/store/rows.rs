//! What the SQL stores share: the columns of a job, a job from a row of
//! either backend, and the clock.

use std::time::{SystemTime, UNIX_EPOCH};

use sqlx::{ColumnIndex, Decode, Row, Type};

use super::{
    Enqueued, Idempotency, JobError, JobPage, JobRecord, JobStatus, ListQuery, QueueLimits,
    StoreError,
};

/// The columns of a [`JobRecord`] (and `seq`), in `SELECT` and `RETURNING` lists.
macro_rules! job_columns {
    () => {
        "id, seq, tenant, status, spec, created_at_ms, started_at_ms, finished_at_ms, progress, \
         error_kind, error_message, attempts, cancel_requested"
    };
}
pub(super) use job_columns;

/// Milliseconds since the Unix epoch.
pub(super) fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

pub(super) fn parse_status(s: &str) -> Result<JobStatus, StoreError> {
    JobStatus::parse(s).ok_or_else(|| StoreError::Backend(format!("unknown job status '{s}'")))
}

/// A store error from a database error: a lost connection, an exhausted or
/// closed pool, and the database errors `unavailable` picks make the store
/// unavailable (worth a retry); the rest is a failure.
pub(super) fn store_error(
    e: sqlx::Error,
    unavailable: impl Fn(&dyn sqlx::error::DatabaseError) -> bool,
) -> StoreError {
    let unavailable = match &e {
        sqlx::Error::Io(_)
        | sqlx::Error::Tls(_)
        | sqlx::Error::PoolTimedOut
        | sqlx::Error::PoolClosed
        | sqlx::Error::WorkerCrashed => true,
        sqlx::Error::Database(d) => unavailable(d.as_ref()),
        _ => false,
    };
    if unavailable {
        StoreError::Unavailable(e.to_string())
    } else {
        StoreError::Backend(e.to_string())
    }
}

/// A job from a row with [`job_columns!`], of any backend whose types decode
/// TEXT as `String`, the integer columns as `i64` and the flag as `bool`.
/// `db` turns a decoding error into the backend's [`StoreError`].
pub(super) fn record<'r, R>(
    row: &'r R,
    db: fn(sqlx::Error) -> StoreError,
) -> Result<JobRecord, StoreError>
where
    R: Row,
    &'r str: ColumnIndex<R>,
    String: Decode<'r, R::Database> + Type<R::Database>,
    i64: Decode<'r, R::Database> + Type<R::Database>,
    bool: Decode<'r, R::Database> + Type<R::Database>,
{
    let id: String = row.try_get("id").map_err(db)?;
    let corrupt = |what: &str, e: &dyn std::fmt::Display| {
        StoreError::Backend(format!("job {id} has a corrupt {what}: {e}"))
    };
    let status: String = row.try_get("status").map_err(db)?;
    let spec: String = row.try_get("spec").map_err(db)?;
    let progress: Option<String> = row.try_get("progress").map_err(db)?;
    let error_kind: Option<String> = row.try_get("error_kind").map_err(db)?;
    let error_message: Option<String> = row.try_get("error_message").map_err(db)?;
    let attempts: i64 = row.try_get("attempts").map_err(db)?;
    Ok(JobRecord {
        status: parse_status(&status)?,
        spec: serde_json::from_str(&spec).map_err(|e| corrupt("spec", &e))?,
        created_at_ms: row.try_get("created_at_ms").map_err(db)?,
        started_at_ms: row.try_get("started_at_ms").map_err(db)?,
        finished_at_ms: row.try_get("finished_at_ms").map_err(db)?,
        progress: progress
            .map(|p| serde_json::from_str(&p))
            .transpose()
            .map_err(|e| corrupt("progress", &e))?,
        error: error_kind.map(|kind| JobError {
            kind,
            message: error_message.unwrap_or_default(),
        }),
        attempts: u32::try_from(attempts).map_err(|e| corrupt("attempt count", &e))?,
        cancel_requested: row.try_get("cancel_requested").map_err(db)?,
        tenant: row.try_get("tenant").map_err(db)?,
        id,
    })
}

/// Where a list page starts: jobs with `seq` below the returned bound, and
/// how many rows to fetch (one more than the page, to tell whether a next
/// page exists). `None` when the page is empty whatever the store holds: a
/// `limit` of 0, or a cursor that is not one (not a number).
pub(super) fn page_bounds(query: &ListQuery) -> Option<(i64, i64)> {
    if query.limit == 0 {
        return None;
    }
    let before = match query.after.as_deref() {
        None => i64::MAX,
        Some(cursor) => cursor.parse::<i64>().ok()?,
    };
    let fetch = i64::try_from(query.limit.saturating_add(1)).unwrap_or(i64::MAX);
    Some((before, fetch))
}

/// The page from the jobs fetched with [`page_bounds`] (newest first, each
/// with its `seq`): at most `limit` jobs, and the cursor of the next page
/// when there is one.
pub(super) fn page(mut jobs: Vec<(JobRecord, i64)>, limit: usize) -> JobPage {
    let more = jobs.len() > limit;
    jobs.truncate(limit);
    let next = match jobs.last() {
        Some((_, seq)) if more => Some(seq.to_string()),
        _ => None,
    };
    JobPage {
        jobs: jobs.into_iter().map(|(job, _)| job).collect(),
        next,
    }
}

/// Counts in [`JobStatus::ALL`] order, with 0 for the statuses that have no
/// jobs, from `(status, count)` rows.
pub(super) fn status_counts(
    rows: impl IntoIterator<Item = (String, i64)>,
) -> Result<Vec<(JobStatus, u64)>, StoreError> {
    let mut counts: Vec<(JobStatus, u64)> = JobStatus::ALL.iter().map(|&s| (s, 0)).collect();
    for (status, n) in rows {
        let status = parse_status(&status)?;
        if let Some(slot) = counts.iter_mut().find(|(s, _)| *s == status) {
            slot.1 = u64::try_from(n).unwrap_or(0);
        }
    }
    Ok(counts)
}

/// When a lease of `lease` taken at `now_ms` runs out (ms since the epoch).
pub(super) fn lease_end(now_ms: i64, lease: std::time::Duration) -> i64 {
    now_ms.saturating_add(i64::try_from(lease.as_millis()).unwrap_or(i64::MAX))
}

/// The answer to a submission whose idempotency key its tenant has used
/// before, from the earlier job and the request hash it was stored with:
/// that job again when the request is the same, else a conflict.
pub(super) fn replay(
    job: JobRecord,
    hash: Option<String>,
    key: &Idempotency,
) -> Result<Enqueued, StoreError> {
    if hash.as_deref() == Some(key.request_hash.as_str()) {
        Ok(Enqueued {
            job,
            replayed: true,
        })
    } else {
        Err(StoreError::IdempotencyConflict {
            key: key.key.clone(),
            job_id: job.id,
        })
    }
}

/// Whether one more job fits the queue, given `queued` jobs waiting in all
/// and `mine` of them the tenant's.
pub(super) fn check_queue(
    queued: i64,
    mine: i64,
    tenant: &str,
    limits: QueueLimits,
) -> Result<(), StoreError> {
    let count = |n: i64| usize::try_from(n).unwrap_or(usize::MAX);
    if count(queued) >= limits.capacity {
        return Err(StoreError::QueueFull {
            capacity: limits.capacity,
        });
    }
    if count(mine) >= limits.per_tenant {
        return Err(StoreError::TenantQueueFull {
            tenant: tenant.to_string(),
            limit: limits.per_tenant,
        });
    }
    Ok(())
}
