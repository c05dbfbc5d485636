//! The embedded job store: one SQLite file (plus its `-wal` and `-shm` files).
//!
//! Jobs live in `jobs`, their blobs (input, result, report) in `job_data`, so
//! that listing jobs never reads a mesh. `jobs.seq` is an insertion counter
//! that is never reused: it orders the queue (oldest first) and the job list
//! (newest first), and a list cursor is the `seq` of the last job of a page.
//!
//! Every write that reads before it writes runs in a `BEGIN IMMEDIATE`
//! transaction, which takes SQLite's write lock up front, so two connections can
//! neither both pass the queue-capacity check nor claim the same job.

use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteRow, SqliteSynchronous,
};
use sqlx::{Row, Sqlite, SqlitePool, Transaction};

use super::store::{
    CancelOutcome, JobError, JobPage, JobRecord, JobStatus, JobStore, ListQuery, NewJob, StoreError,
};
use crate::solver::IterationInfo;

/// The schema, embedded at compile time from `migrations/sqlite/`.
static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/sqlite");

/// How long a connection waits for another one's write lock before it gives up.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Connections of a file store. SQLite has one writer at a time; a few
/// connections let reads (WAL readers never block) go on beside it.
const POOL_SIZE: u32 = 4;

/// How long a caller waits for a free connection.
const ACQUIRE_TIMEOUT: Duration = Duration::from_secs(10);

/// The columns of a [`JobRecord`] (and `seq`), in `SELECT` and `RETURNING` lists.
macro_rules! job_columns {
    () => {
        "id, seq, status, spec, created_at_ms, started_at_ms, finished_at_ms, progress, \
         error_kind, error_message, attempts, cancel_requested"
    };
}

/// Jobs in one SQLite database.
#[derive(Clone, Debug)]
pub struct SqliteStore {
    pool: SqlitePool,
}

impl SqliteStore {
    /// Opens (creating it and its folder if missing) the store at `path` and
    /// brings its schema up to date.
    ///
    /// The database runs in WAL mode with `synchronous = FULL`: a commit is on
    /// disk (the WAL is fsynced) before the call that made it returns, so an
    /// accepted job or a finished result survives not only a crash of the
    /// process but also a power loss or a crash of the machine. Foreign keys
    /// are on (deleting a job deletes its data) and a connection waits up to
    /// 5 s for another one's write lock.
    ///
    /// A path that cannot be created or opened, or a file that is not a SQLite
    /// database, gives [`StoreError::Unavailable`] naming the path.
    pub async fn open(path: &Path) -> Result<SqliteStore, StoreError> {
        let cannot_open = |e: &dyn std::fmt::Display| {
            StoreError::Unavailable(format!("cannot open job store at {}: {e}", path.display()))
        };
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            tokio::fs::create_dir_all(parent).await.map_err(|e| {
                cannot_open(&format!(
                    "cannot create the folder {}: {e}",
                    parent.display()
                ))
            })?;
        }
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .foreign_keys(true)
            .busy_timeout(BUSY_TIMEOUT);
        let pool = SqlitePoolOptions::new()
            .max_connections(POOL_SIZE)
            .acquire_timeout(ACQUIRE_TIMEOUT)
            .connect_with(options)
            .await
            .map_err(|e| cannot_open(&e))?;
        MIGRATOR.run(&pool).await.map_err(|e| cannot_open(&e))?;
        Ok(SqliteStore { pool })
    }

    /// A store in memory, gone when it is dropped (tests, trials). It has a
    /// single connection that is never closed, because each connection to
    /// `:memory:` would be a database of its own.
    pub async fn open_in_memory() -> Result<SqliteStore, StoreError> {
        let cannot_open = |e: &dyn std::fmt::Display| {
            StoreError::Unavailable(format!("cannot open an in-memory job store: {e}"))
        };
        let options = SqliteConnectOptions::new()
            .in_memory(true)
            .foreign_keys(true)
            .busy_timeout(BUSY_TIMEOUT);
        let pool = SqlitePoolOptions::new()
            .max_connections(1)
            .min_connections(1)
            .idle_timeout(None)
            .max_lifetime(None)
            .acquire_timeout(ACQUIRE_TIMEOUT)
            .connect_with(options)
            .await
            .map_err(|e| cannot_open(&e))?;
        MIGRATOR.run(&pool).await.map_err(|e| cannot_open(&e))?;
        Ok(SqliteStore { pool })
    }

    /// Closes the connections (waits for them to finish what they are doing).
    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// A transaction that holds the write lock from its start.
    async fn write(&self) -> Result<Transaction<'static, Sqlite>, StoreError> {
        self.pool.begin_with("BEGIN IMMEDIATE").await.map_err(db)
    }

    /// One blob column of `job_data`.
    async fn blob(&self, id: &str, sql: &'static str) -> Result<Option<Vec<u8>>, StoreError> {
        let row = sqlx::query(sql)
            .bind(id)
            .fetch_optional(&self.pool)
            .await
            .map_err(db)?;
        match row {
            Some(row) => row.try_get::<Option<Vec<u8>>, _>(0).map_err(db),
            None => Ok(None),
        }
    }
}

#[async_trait::async_trait]
impl JobStore for SqliteStore {
    async fn enqueue(&self, job: NewJob, queue_capacity: usize) -> Result<JobRecord, StoreError> {
        let spec = serde_json::to_string(&job.spec)
            .map_err(|e| StoreError::Backend(format!("cannot encode the job spec: {e}")))?;
        let id = uuid::Uuid::new_v4().to_string();
        let mut tx = self.write().await?;
        let queued: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE status = 'queued'")
            .fetch_one(&mut *tx)
            .await
            .map_err(db)?;
        if usize::try_from(queued).unwrap_or(usize::MAX) >= queue_capacity {
            // Dropping `tx` rolls it back.
            return Err(StoreError::QueueFull {
                capacity: queue_capacity,
            });
        }
        let seq: i64 =
            sqlx::query_scalar("UPDATE job_seq SET last = last + 1 WHERE id = 1 RETURNING last")
                .fetch_one(&mut *tx)
                .await
                .map_err(db)?;
        let row = sqlx::query(concat!(
            "INSERT INTO jobs (id, seq, status, spec, created_at_ms) \
             VALUES (?, ?, 'queued', ?, ?) RETURNING ",
            job_columns!()
        ))
        .bind(&id)
        .bind(seq)
        .bind(&spec)
        .bind(now_ms())
        .fetch_one(&mut *tx)
        .await
        .map_err(db)?;
        sqlx::query("INSERT INTO job_data (job_id, input) VALUES (?, ?)")
            .bind(&id)
            .bind(&job.input)
            .execute(&mut *tx)
            .await
            .map_err(db)?;
        let record = record(&row)?;
        tx.commit().await.map_err(db)?;
        Ok(record)
    }

    async fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let row = sqlx::query(concat!(
            "SELECT ",
            job_columns!(),
            " FROM jobs WHERE id = ?"
        ))
        .bind(id)
        .fetch_optional(&self.pool)
        .await
        .map_err(db)?;
        row.as_ref().map(record).transpose()
    }

    /// Newest first by `seq` (the order in which jobs were enqueued). The cursor
    /// is the `seq` of the last job of the previous page; a cursor that is not
    /// one (not a number) matches no jobs: the page is empty and has no `next`,
    /// rather than an error. A `limit` of 0 also gives an empty page.
    async fn list(&self, query: &ListQuery) -> Result<JobPage, StoreError> {
        let empty = JobPage {
            jobs: Vec::new(),
            next: None,
        };
        if query.limit == 0 {
            return Ok(empty);
        }
        let before = match query.after.as_deref() {
            None => i64::MAX,
            Some(cursor) => match cursor.parse::<i64>() {
                Ok(seq) => seq,
                Err(_) => return Ok(empty),
            },
        };
        // One more than asked for tells whether there is a next page.
        let fetch = i64::try_from(query.limit.saturating_add(1)).unwrap_or(i64::MAX);
        let rows = match query.status {
            Some(status) => sqlx::query(concat!(
                "SELECT ",
                job_columns!(),
                " FROM jobs WHERE status = ? AND seq < ? ORDER BY seq DESC LIMIT ?"
            ))
            .bind(status.as_str())
            .bind(before)
            .bind(fetch)
            .fetch_all(&self.pool)
            .await
            .map_err(db)?,
            None => sqlx::query(concat!(
                "SELECT ",
                job_columns!(),
                " FROM jobs WHERE seq < ? ORDER BY seq DESC LIMIT ?"
            ))
            .bind(before)
            .bind(fetch)
            .fetch_all(&self.pool)
            .await
            .map_err(db)?,
        };
        let more = rows.len() > query.limit;
        let page = &rows[..rows.len().min(query.limit)];
        let next = match page.last() {
            Some(last) if more => Some(last.try_get::<i64, _>("seq").map_err(db)?.to_string()),
            _ => None,
        };
        let jobs = page.iter().map(record).collect::<Result<_, _>>()?;
        Ok(JobPage { jobs, next })
    }

    async fn input(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        self.blob(id, "SELECT input FROM job_data WHERE job_id = ?")
            .await
    }

    async fn result(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        self.blob(id, "SELECT result FROM job_data WHERE job_id = ?")
            .await
    }

    async fn report(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        self.blob(id, "SELECT report FROM job_data WHERE job_id = ?")
            .await
    }

    async fn claim(&self, worker: &str) -> Result<Option<(JobRecord, Vec<u8>)>, StoreError> {
        let mut tx = self.write().await?;
        let row = sqlx::query(concat!(
            "UPDATE jobs SET status = 'running', started_at_ms = ?, attempts = attempts + 1, \
             worker = ?, cancel_requested = 0 \
             WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY seq LIMIT 1) \
             AND status = 'queued' RETURNING ",
            job_columns!()
        ))
        .bind(now_ms())
        .bind(worker)
        .fetch_optional(&mut *tx)
        .await
        .map_err(db)?;
        let Some(row) = row else {
            return Ok(None);
        };
        let job = record(&row)?;
        let input: Option<Vec<u8>> =
            sqlx::query_scalar("SELECT input FROM job_data WHERE job_id = ?")
                .bind(&job.id)
                .fetch_optional(&mut *tx)
                .await
                .map_err(db)?;
        let Some(input) = input else {
            return Err(StoreError::Backend(format!(
                "job {} has no input in the store",
                job.id
            )));
        };
        tx.commit().await.map_err(db)?;
        Ok(Some((job, input)))
    }

    /// Also true when the job is no longer running (or is gone), so that its
    /// worker stops: nothing it finishes would be recorded.
    async fn progress(&self, id: &str, progress: &IterationInfo) -> Result<bool, StoreError> {
        let progress = serde_json::to_string(progress)
            .map_err(|e| StoreError::Backend(format!("cannot encode the progress: {e}")))?;
        let flag: Option<bool> = sqlx::query_scalar(
            "UPDATE jobs SET progress = ? WHERE id = ? AND status = 'running' \
             RETURNING cancel_requested",
        )
        .bind(progress)
        .bind(id)
        .fetch_optional(&self.pool)
        .await
        .map_err(db)?;
        Ok(flag.unwrap_or(true))
    }

    async fn complete(&self, id: &str, result: &[u8], report: &[u8]) -> Result<bool, StoreError> {
        let mut tx = self.write().await?;
        let done = sqlx::query(
            "UPDATE jobs SET status = 'succeeded', finished_at_ms = ? \
             WHERE id = ? AND status = 'running'",
        )
        .bind(now_ms())
        .bind(id)
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        if done.rows_affected() == 0 {
            return Ok(false);
        }
        sqlx::query("UPDATE job_data SET result = ?, report = ? WHERE job_id = ?")
            .bind(result)
            .bind(report)
            .bind(id)
            .execute(&mut *tx)
            .await
            .map_err(db)?;
        tx.commit().await.map_err(db)?;
        Ok(true)
    }

    async fn fail(&self, id: &str, error: &JobError) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "UPDATE jobs SET status = 'failed', finished_at_ms = ?, error_kind = ?, \
             error_message = ? WHERE id = ? AND status = 'running'",
        )
        .bind(now_ms())
        .bind(&error.kind)
        .bind(&error.message)
        .bind(id)
        .execute(&self.pool)
        .await
        .map_err(db)?;
        Ok(done.rows_affected() > 0)
    }

    async fn cancel(&self, id: &str) -> Result<CancelOutcome, StoreError> {
        let mut tx = self.write().await?;
        let cancelled = sqlx::query(concat!(
            "UPDATE jobs SET status = 'cancelled', finished_at_ms = ? \
             WHERE id = ? AND status = 'queued' RETURNING ",
            job_columns!()
        ))
        .bind(now_ms())
        .bind(id)
        .fetch_optional(&mut *tx)
        .await
        .map_err(db)?;
        let outcome = if let Some(row) = cancelled {
            CancelOutcome::Cancelled(record(&row)?)
        } else {
            let requested = sqlx::query(concat!(
                "UPDATE jobs SET cancel_requested = 1 \
                 WHERE id = ? AND status = 'running' RETURNING ",
                job_columns!()
            ))
            .bind(id)
            .fetch_optional(&mut *tx)
            .await
            .map_err(db)?;
            if let Some(row) = requested {
                CancelOutcome::Requested(record(&row)?)
            } else {
                let row = sqlx::query(concat!(
                    "SELECT ",
                    job_columns!(),
                    " FROM jobs WHERE id = ?"
                ))
                .bind(id)
                .fetch_optional(&mut *tx)
                .await
                .map_err(db)?;
                match row {
                    Some(row) => CancelOutcome::Finished(record(&row)?),
                    None => CancelOutcome::NotFound,
                }
            }
        };
        tx.commit().await.map_err(db)?;
        Ok(outcome)
    }

    async fn finish_cancelled(&self, id: &str) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "UPDATE jobs SET status = 'cancelled', finished_at_ms = ? \
             WHERE id = ? AND status = 'running'",
        )
        .bind(now_ms())
        .bind(id)
        .execute(&self.pool)
        .await
        .map_err(db)?;
        Ok(done.rows_affected() > 0)
    }

    /// Back to `queued` (not started, no progress, attempts kept), unless a
    /// cancellation was requested while it ran: then the job ends `cancelled`
    /// rather than running again. True in both cases.
    async fn requeue(&self, id: &str) -> Result<bool, StoreError> {
        let mut tx = self.write().await?;
        let cancelled = sqlx::query(
            "UPDATE jobs SET status = 'cancelled', finished_at_ms = ? \
             WHERE id = ? AND status = 'running' AND cancel_requested = 1",
        )
        .bind(now_ms())
        .bind(id)
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        let requeued = sqlx::query(
            "UPDATE jobs SET status = 'queued', started_at_ms = NULL, progress = NULL, \
             worker = NULL WHERE id = ? AND status = 'running'",
        )
        .bind(id)
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        tx.commit().await.map_err(db)?;
        Ok(cancelled.rows_affected() + requeued.rows_affected() > 0)
    }

    /// Like [`JobStore::requeue`] for every running job; a job whose
    /// cancellation was requested ends `cancelled`. Returns how many jobs went
    /// back to the queue.
    async fn requeue_running(&self) -> Result<u64, StoreError> {
        let mut tx = self.write().await?;
        sqlx::query(
            "UPDATE jobs SET status = 'cancelled', finished_at_ms = ? \
             WHERE status = 'running' AND cancel_requested = 1",
        )
        .bind(now_ms())
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        let requeued = sqlx::query(
            "UPDATE jobs SET status = 'queued', started_at_ms = NULL, progress = NULL, \
             worker = NULL WHERE status = 'running'",
        )
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        tx.commit().await.map_err(db)?;
        Ok(requeued.rows_affected())
    }

    /// True when the job was deleted (with its input, result and report),
    /// whatever its status; false when there is no such job.
    async fn delete(&self, id: &str) -> Result<bool, StoreError> {
        let done = sqlx::query("DELETE FROM jobs WHERE id = ?")
            .bind(id)
            .execute(&self.pool)
            .await
            .map_err(db)?;
        Ok(done.rows_affected() > 0)
    }

    /// Every status, in [`JobStatus::ALL`] order, with 0 for those without jobs.
    async fn counts(&self) -> Result<Vec<(JobStatus, u64)>, StoreError> {
        let rows = sqlx::query("SELECT status, COUNT(*) FROM jobs GROUP BY status")
            .fetch_all(&self.pool)
            .await
            .map_err(db)?;
        let mut counts: Vec<(JobStatus, u64)> = JobStatus::ALL.iter().map(|&s| (s, 0)).collect();
        for row in rows {
            let status: String = row.try_get(0).map_err(db)?;
            let n: i64 = row.try_get(1).map_err(db)?;
            let status = parse_status(&status)?;
            if let Some(slot) = counts.iter_mut().find(|(s, _)| *s == status) {
                slot.1 = u64::try_from(n).unwrap_or(0);
            }
        }
        Ok(counts)
    }

    async fn ping(&self) -> Result<(), StoreError> {
        sqlx::query("SELECT 1")
            .fetch_one(&self.pool)
            .await
            .map_err(db)?;
        Ok(())
    }
}

/// Milliseconds since the Unix epoch.
fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

/// A store error from a database error: connection, I/O, lock and disk
/// troubles make the store unavailable (worth a retry); the rest is a failure.
fn db(e: sqlx::Error) -> StoreError {
    // SQLITE_BUSY, SQLITE_LOCKED, SQLITE_IOERR, SQLITE_FULL, SQLITE_CANTOPEN
    // (primary codes; the low byte of an extended code).
    const UNAVAILABLE_CODES: [i64; 5] = [5, 6, 10, 13, 14];
    let unavailable = match &e {
        sqlx::Error::Io(_)
        | sqlx::Error::PoolTimedOut
        | sqlx::Error::PoolClosed
        | sqlx::Error::WorkerCrashed => true,
        sqlx::Error::Database(d) => d
            .code()
            .and_then(|c| c.parse::<i64>().ok())
            .is_some_and(|c| UNAVAILABLE_CODES.contains(&(c & 0xff))),
        _ => false,
    };
    if unavailable {
        StoreError::Unavailable(e.to_string())
    } else {
        StoreError::Backend(e.to_string())
    }
}

fn parse_status(s: &str) -> Result<JobStatus, StoreError> {
    JobStatus::parse(s).ok_or_else(|| StoreError::Backend(format!("unknown job status '{s}'")))
}

/// A job from a row with [`job_columns!`].
fn record(row: &SqliteRow) -> Result<JobRecord, StoreError> {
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
        id,
    })
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;
    use std::sync::Arc;

    use super::*;

    /// A fresh store in a folder of its own (kept alive by the returned guard).
    async fn fresh() -> (tempfile::TempDir, SqliteStore) {
        let dir = tempfile::tempdir().unwrap();
        let store = SqliteStore::open(&dir.path().join("jobs.db"))
            .await
            .unwrap();
        (dir, store)
    }

    fn job(n: usize) -> NewJob {
        NewJob {
            spec: serde_json::json!({ "surface": "plane", "n": n }),
            input: format!("mesh {n}").into_bytes(),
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

    async fn status(store: &SqliteStore, id: &str) -> JobStatus {
        store.get(id).await.unwrap().unwrap().status
    }

    #[tokio::test]
    async fn a_job_runs_to_success() {
        let (_dir, store) = fresh().await;
        let queued = store.enqueue(job(1), 10).await.unwrap();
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

        let (running, input) = store.claim("w1").await.unwrap().unwrap();
        assert_eq!(running.id, queued.id);
        assert_eq!(input, b"mesh 1");
        assert_eq!(running.status, JobStatus::Running);
        assert_eq!(running.attempts, 1);
        assert!(running.started_at_ms.is_some());
        assert!(store.claim("w2").await.unwrap().is_none());

        assert!(!store.progress(&queued.id, &info(3)).await.unwrap());
        let got = store.get(&queued.id).await.unwrap().unwrap();
        assert_eq!(got.progress, Some(info(3)));

        assert!(
            store
                .complete(&queued.id, b"adapted", b"{\"ok\":true}")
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
        assert!(!store.complete(&queued.id, b"again", b"{}").await.unwrap());
        assert!(
            !store
                .fail(
                    &queued.id,
                    &JobError {
                        kind: "x".into(),
                        message: "y".into()
                    }
                )
                .await
                .unwrap()
        );
        assert!(!store.finish_cancelled(&queued.id).await.unwrap());
        assert!(!store.requeue(&queued.id).await.unwrap());
        assert!(store.progress(&queued.id, &info(4)).await.unwrap());
        assert_eq!(store.get(&queued.id).await.unwrap().unwrap(), done);
        assert_eq!(store.result(&queued.id).await.unwrap().unwrap(), b"adapted");

        // Unknown ids.
        assert_eq!(store.get("nope").await.unwrap(), None);
        assert_eq!(store.input("nope").await.unwrap(), None);
        assert!(!store.complete("nope", b"", b"").await.unwrap());
        assert!(store.progress("nope", &info(1)).await.unwrap());
        assert_eq!(store.cancel("nope").await.unwrap(), CancelOutcome::NotFound);
    }

    #[tokio::test]
    async fn a_job_fails() {
        let (_dir, store) = fresh().await;
        let id = store.enqueue(job(1), 10).await.unwrap().id;
        // Not running yet: fail does nothing.
        let error = JobError {
            kind: "solver".into(),
            message: "folded cells".into(),
        };
        assert!(!store.fail(&id, &error).await.unwrap());
        assert_eq!(status(&store, &id).await, JobStatus::Queued);

        store.claim("w").await.unwrap().unwrap();
        assert!(store.fail(&id, &error).await.unwrap());
        let failed = store.get(&id).await.unwrap().unwrap();
        assert_eq!(failed.status, JobStatus::Failed);
        assert_eq!(failed.error, Some(error));
        assert!(failed.finished_at_ms.is_some());
        assert_eq!(store.result(&id).await.unwrap(), None);
        assert!(!store.complete(&id, b"late", b"{}").await.unwrap());
        assert_eq!(status(&store, &id).await, JobStatus::Failed);
        assert!(
            matches!(store.cancel(&id).await.unwrap(), CancelOutcome::Finished(j) if j == failed)
        );
    }

    #[tokio::test]
    async fn cancelling_a_queued_job_ends_it() {
        let (_dir, store) = fresh().await;
        let id = store.enqueue(job(1), 10).await.unwrap().id;
        let CancelOutcome::Cancelled(cancelled) = store.cancel(&id).await.unwrap() else {
            panic!("expected Cancelled");
        };
        assert_eq!(cancelled.status, JobStatus::Cancelled);
        assert!(cancelled.finished_at_ms.is_some());
        assert!(store.claim("w").await.unwrap().is_none());
        assert_eq!(
            store.cancel(&id).await.unwrap(),
            CancelOutcome::Finished(cancelled)
        );
    }

    #[tokio::test]
    async fn cancelling_a_running_job_asks_its_worker() {
        let (_dir, store) = fresh().await;
        let id = store.enqueue(job(1), 10).await.unwrap().id;
        store.claim("w").await.unwrap().unwrap();
        assert!(!store.progress(&id, &info(1)).await.unwrap());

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

        assert!(store.progress(&id, &info(2)).await.unwrap());
        assert!(store.finish_cancelled(&id).await.unwrap());
        let cancelled = store.get(&id).await.unwrap().unwrap();
        assert_eq!(cancelled.status, JobStatus::Cancelled);
        assert!(cancelled.finished_at_ms.is_some());
        assert_eq!(cancelled.progress, Some(info(2)));

        // A late result does not overwrite the cancellation.
        assert!(!store.complete(&id, b"late", b"{}").await.unwrap());
        assert_eq!(store.get(&id).await.unwrap().unwrap(), cancelled);
        assert_eq!(store.result(&id).await.unwrap(), None);
        assert!(!store.finish_cancelled(&id).await.unwrap());
    }

    #[tokio::test]
    async fn a_handed_back_job_runs_again() {
        let (_dir, store) = fresh().await;
        let first = store.enqueue(job(1), 10).await.unwrap().id;
        let second = store.enqueue(job(2), 10).await.unwrap().id;
        let (claimed, _) = store.claim("w1").await.unwrap().unwrap();
        assert_eq!(claimed.id, first);
        store.progress(&first, &info(5)).await.unwrap();

        assert!(store.requeue(&first).await.unwrap());
        let requeued = store.get(&first).await.unwrap().unwrap();
        assert_eq!(requeued.status, JobStatus::Queued);
        assert_eq!(requeued.started_at_ms, None);
        assert_eq!(requeued.progress, None);
        assert_eq!(requeued.attempts, 1);
        assert!(!store.requeue(&first).await.unwrap());
        assert!(!store.requeue(&second).await.unwrap());

        // It keeps its place at the head of the queue.
        let (again, input) = store.claim("w2").await.unwrap().unwrap();
        assert_eq!(again.id, first);
        assert_eq!(again.attempts, 2);
        assert_eq!(input, b"mesh 1");
    }

    #[tokio::test]
    async fn a_handed_back_job_with_a_cancel_request_ends_cancelled() {
        let (_dir, store) = fresh().await;
        let id = store.enqueue(job(1), 10).await.unwrap().id;
        store.claim("w").await.unwrap().unwrap();
        store.cancel(&id).await.unwrap();
        assert!(store.requeue(&id).await.unwrap());
        assert_eq!(status(&store, &id).await, JobStatus::Cancelled);
        assert!(store.claim("w").await.unwrap().is_none());
    }

    #[tokio::test]
    async fn running_jobs_go_back_to_the_queue_after_a_crash() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("jobs.db");
        let (a, b, c, d) = {
            let store = SqliteStore::open(&path).await.unwrap();
            let a = store.enqueue(job(1), 10).await.unwrap().id;
            let b = store.enqueue(job(2), 10).await.unwrap().id;
            let c = store.enqueue(job(3), 10).await.unwrap().id;
            let d = store.enqueue(job(4), 10).await.unwrap().id;
            store.claim("w1").await.unwrap().unwrap();
            store.claim("w2").await.unwrap().unwrap();
            store.claim("w3").await.unwrap().unwrap();
            store.progress(&a, &info(2)).await.unwrap();
            store.cancel(&c).await.unwrap();
            // The process dies: the store is dropped without closing it.
            (a, b, c, d)
        };
        let store = SqliteStore::open(&path).await.unwrap();
        assert_eq!(status(&store, &a).await, JobStatus::Running);
        assert_eq!(status(&store, &b).await, JobStatus::Running);
        assert_eq!(status(&store, &c).await, JobStatus::Running);
        assert_eq!(status(&store, &d).await, JobStatus::Queued);

        assert_eq!(store.requeue_running().await.unwrap(), 2);
        for id in [&a, &b] {
            let job = store.get(id).await.unwrap().unwrap();
            assert_eq!(job.status, JobStatus::Queued);
            assert_eq!(job.attempts, 1);
            assert_eq!(job.progress, None);
            assert_eq!(job.started_at_ms, None);
        }
        // Its cancellation had been asked for: it does not run again.
        assert_eq!(status(&store, &c).await, JobStatus::Cancelled);
        assert_eq!(store.requeue_running().await.unwrap(), 0);

        // The queue order is the enqueue order.
        let mut order = Vec::new();
        while let Some((job, input)) = store.claim("w").await.unwrap() {
            assert_eq!(store.input(&job.id).await.unwrap().unwrap(), input);
            order.push(job.id);
        }
        assert_eq!(order, [a, b, d]);
    }

    #[tokio::test]
    async fn the_queue_has_a_capacity() {
        let (_dir, store) = fresh().await;
        let ids: Vec<String> = {
            let mut ids = Vec::new();
            for n in 0..3 {
                ids.push(store.enqueue(job(n), 3).await.unwrap().id);
            }
            ids
        };
        match store.enqueue(job(3), 3).await {
            Err(StoreError::QueueFull { capacity: 3 }) => {}
            other => panic!("expected QueueFull, got {other:?}"),
        }
        assert_eq!(
            store
                .list(&ListQuery {
                    limit: 10,
                    ..Default::default()
                })
                .await
                .unwrap()
                .jobs
                .len(),
            3
        );

        // Running, cancelled and finished jobs do not count.
        store.claim("w").await.unwrap().unwrap();
        store.enqueue(job(4), 3).await.unwrap();
        assert!(store.enqueue(job(5), 3).await.is_err());
        store.cancel(&ids[1]).await.unwrap();
        store.enqueue(job(6), 3).await.unwrap();
        assert!(store.enqueue(job(7), 3).await.is_err());
        store.complete(&ids[0], b"r", b"{}").await.unwrap();
        assert!(store.enqueue(job(8), 3).await.is_err());
        assert!(matches!(
            store.enqueue(job(9), 0).await,
            Err(StoreError::QueueFull { capacity: 0 })
        ));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
    async fn concurrent_enqueues_respect_the_capacity() {
        let (_dir, store) = fresh().await;
        let store = Arc::new(store);
        let tasks: Vec<_> = (0..24)
            .map(|n| {
                let store = Arc::clone(&store);
                tokio::spawn(async move { store.enqueue(job(n), 10).await })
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

    #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
    async fn concurrent_claims_never_share_a_job() {
        let (_dir, store) = fresh().await;
        let mut enqueued = HashSet::new();
        for n in 0..50 {
            enqueued.insert(store.enqueue(job(n), 100).await.unwrap().id);
        }
        let store = Arc::new(store);
        let tasks: Vec<_> = (0..8)
            .map(|t| {
                let store = Arc::clone(&store);
                tokio::spawn(async move {
                    let worker = format!("w{t}");
                    let mut mine = Vec::new();
                    while let Some((job, input)) = store.claim(&worker).await.unwrap() {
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

    #[tokio::test]
    async fn the_list_pages_newest_first() {
        let (_dir, store) = fresh().await;
        let mut ids = Vec::new();
        for n in 0..23 {
            ids.push(store.enqueue(job(n), 100).await.unwrap().id);
        }
        // Jobs 0..5 run; 0 and 1 finish.
        for _ in 0..5 {
            store.claim("w").await.unwrap().unwrap();
        }
        store.complete(&ids[0], b"r", b"{}").await.unwrap();
        store
            .fail(
                &ids[1],
                &JobError {
                    kind: "solver".into(),
                    message: "m".into(),
                },
            )
            .await
            .unwrap();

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
        let first = store
            .list(&ListQuery {
                status: None,
                limit: 10,
                after: None,
            })
            .await
            .unwrap();
        store.enqueue(job(99), 100).await.unwrap();
        let second = store
            .list(&ListQuery {
                status: None,
                limit: 10,
                after: first.next.clone(),
            })
            .await
            .unwrap();
        assert_eq!(second.jobs[0].id, newest_first[10]);

        // Bad cursors and a zero limit give an empty page, not an error.
        for bad in ["", "abc", "12x", "1e3"] {
            let page = store
                .list(&ListQuery {
                    status: None,
                    limit: 10,
                    after: Some(bad.into()),
                })
                .await
                .unwrap();
            assert!(page.jobs.is_empty() && page.next.is_none(), "{bad}");
        }
        let page = store
            .list(&ListQuery {
                status: None,
                limit: 0,
                after: None,
            })
            .await
            .unwrap();
        assert!(page.jobs.is_empty() && page.next.is_none());
    }

    #[tokio::test]
    async fn delete_removes_jobs_and_their_data() {
        let (_dir, store) = fresh().await;
        let done = store.enqueue(job(1), 10).await.unwrap().id;
        let running = store.enqueue(job(2), 10).await.unwrap().id;
        let queued = store.enqueue(job(3), 10).await.unwrap().id;
        store.claim("w").await.unwrap().unwrap();
        store.claim("w").await.unwrap().unwrap();
        store.complete(&done, b"r", b"{}").await.unwrap();

        // a running job's worker is told to stop, and its result is not written
        assert!(store.delete(&running).await.unwrap());
        assert!(store.progress(&running, &info(1)).await.unwrap());
        assert!(!store.complete(&running, b"r", b"{}").await.unwrap());
        assert_eq!(store.get(&running).await.unwrap(), None);
        assert_eq!(status(&store, &queued).await, JobStatus::Queued);

        assert!(store.delete(&done).await.unwrap());
        assert_eq!(store.get(&done).await.unwrap(), None);
        assert_eq!(store.input(&done).await.unwrap(), None);
        assert_eq!(store.result(&done).await.unwrap(), None);
        assert!(!store.delete(&done).await.unwrap());
        assert!(!store.delete("nope").await.unwrap());
        let blobs: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM job_data WHERE job_id = ?")
            .bind(&done)
            .fetch_one(&store.pool)
            .await
            .unwrap();
        assert_eq!(blobs, 0);

        // A queued job can be deleted; a seq is not reused after it.
        assert!(store.delete(&queued).await.unwrap());
        let newer = store.enqueue(job(4), 10).await.unwrap().id;
        let seqs: Vec<i64> = sqlx::query_scalar("SELECT seq FROM jobs ORDER BY seq")
            .fetch_all(&store.pool)
            .await
            .unwrap();
        assert_eq!(seqs, [4]);
        assert_eq!(
            store
                .list(&ListQuery {
                    limit: 10,
                    ..Default::default()
                })
                .await
                .unwrap()
                .jobs[0]
                .id,
            newer
        );
    }

    #[tokio::test]
    async fn counts_include_every_status() {
        let (_dir, store) = fresh().await;
        let zero: Vec<_> = JobStatus::ALL.iter().map(|&s| (s, 0)).collect();
        assert_eq!(store.counts().await.unwrap(), zero);
        store.ping().await.unwrap();

        let mut ids = Vec::new();
        for n in 0..6 {
            ids.push(store.enqueue(job(n), 10).await.unwrap().id);
        }
        for _ in 0..4 {
            store.claim("w").await.unwrap().unwrap();
        }
        store.complete(&ids[0], b"r", b"{}").await.unwrap();
        store
            .fail(
                &ids[1],
                &JobError {
                    kind: "k".into(),
                    message: "m".into(),
                },
            )
            .await
            .unwrap();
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

    #[tokio::test]
    async fn an_in_memory_store_works_and_is_shared_by_its_users() {
        let store = Arc::new(SqliteStore::open_in_memory().await.unwrap());
        let id = store.enqueue(job(1), 10).await.unwrap().id;
        let other = Arc::clone(&store);
        let claimed = tokio::spawn(async move { other.claim("w").await.unwrap() })
            .await
            .unwrap()
            .unwrap();
        assert_eq!(claimed.0.id, id);
        assert_eq!(status(&store, &id).await, JobStatus::Running);
    }

    #[tokio::test]
    async fn a_file_store_is_durable() {
        let (_dir, store) = fresh().await;
        let mut conn = store.pool.acquire().await.unwrap();
        let journal: String = sqlx::query_scalar("PRAGMA journal_mode")
            .fetch_one(&mut *conn)
            .await
            .unwrap();
        let synchronous: i64 = sqlx::query_scalar("PRAGMA synchronous")
            .fetch_one(&mut *conn)
            .await
            .unwrap();
        let foreign_keys: i64 = sqlx::query_scalar("PRAGMA foreign_keys")
            .fetch_one(&mut *conn)
            .await
            .unwrap();
        let busy_timeout: i64 = sqlx::query_scalar("PRAGMA busy_timeout")
            .fetch_one(&mut *conn)
            .await
            .unwrap();
        assert_eq!(journal, "wal");
        assert_eq!(synchronous, 2, "FULL");
        assert_eq!(foreign_keys, 1);
        assert_eq!(busy_timeout, 5000);
    }

    #[tokio::test]
    async fn opening_under_a_file_is_unavailable() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("not-a-folder");
        std::fs::write(&file, b"x").unwrap();
        let path = file.join("jobs.db");
        match SqliteStore::open(&path).await {
            Err(StoreError::Unavailable(m)) => {
                assert!(m.contains("cannot open job store at"), "{m}");
                assert!(m.contains(&path.display().to_string()), "{m}");
            }
            other => panic!("expected Unavailable, got {other:?}"),
        }
    }

    #[tokio::test]
    async fn opening_a_file_that_is_not_a_database_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        for (name, content) in [
            ("text.db", "this is not a database\n".repeat(200)),
            ("short.db", "nope".to_string()),
        ] {
            let path = dir.path().join(name);
            std::fs::write(&path, &content).unwrap();
            match SqliteStore::open(&path).await {
                Err(StoreError::Unavailable(m)) => {
                    assert!(m.contains("cannot open job store at"), "{m}");
                }
                other => panic!("{name}: expected Unavailable, got {other:?}"),
            }
            // The file is left as it was.
            assert_eq!(std::fs::read_to_string(&path).unwrap(), content);
        }
    }

    #[tokio::test]
    async fn opening_a_folder_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(
            SqliteStore::open(dir.path()).await,
            Err(StoreError::Unavailable(_))
        ));
    }
}
