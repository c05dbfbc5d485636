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
use std::time::Duration;

use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteRow, SqliteSynchronous,
};
use sqlx::{Row, Sqlite, SqlitePool, Transaction};

use super::rows::{self, job_columns, now_ms};
use super::{
    CancelOutcome, Enqueued, Expired, JobError, JobPage, JobRecord, JobStatus, JobStore,
    LEASE_EXPIRED, ListQuery, NewJob, QueueLimits, StoreError,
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

/// The `SET` list that hands a running job back: to `queued` (not started,
/// no progress, no worker, attempts kept), or to `cancelled` when that was
/// asked for. Binds one parameter: now (ms).
macro_rules! requeue_set {
    () => {
        "finished_at_ms = CASE WHEN cancel_requested THEN ?1 ELSE NULL END, \
         status = CASE WHEN cancel_requested THEN 'cancelled' ELSE 'queued' END, \
         started_at_ms = CASE WHEN cancel_requested THEN started_at_ms ELSE NULL END, \
         progress = CASE WHEN cancel_requested THEN progress ELSE NULL END, \
         worker = NULL, lease_expires_at_ms = NULL"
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
            // After SQLITE_FULL or SQLITE_IOERR, SQLite rolls the transaction
            // back by itself; the ROLLBACK that sqlx then sends fails, and
            // sqlx goes on counting a transaction on that connection, so its
            // every later BEGIN would fail. Such a connection is closed
            // rather than handed out again.
            .before_acquire(|conn, _| {
                Box::pin(async move { Ok(!sqlx::Connection::is_in_transaction(conn)) })
            })
            .connect_with(options)
            .await
            .map_err(|e| cannot_open(&e))?;
        MIGRATOR.run(&pool).await.map_err(|e| cannot_open(&e))?;
        let store = SqliteStore { pool };
        store.probe_write().await.map_err(|e| cannot_open(&e))?;
        Ok(store)
    }

    /// A write that changes nothing, rolled back: a store on a read-only
    /// folder or file (whose schema is already there, so the migrations
    /// wrote nothing) fails here, at start, rather than at its first job.
    async fn probe_write(&self) -> Result<(), String> {
        let mut tx = self.write().await.map_err(|e| e.to_string())?;
        let probe = sqlx::query("UPDATE job_seq SET last = last WHERE id = 1")
            .execute(&mut *tx)
            .await;
        let _ = tx.rollback().await;
        match probe {
            Ok(_) => Ok(()),
            Err(sqlx::Error::Database(d)) if d.code().as_deref() == Some("8") => {
                Err("the database is read-only (a read-only folder or file?)".into())
            }
            Err(e) => Err(e.to_string()),
        }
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
    async fn enqueue(&self, job: NewJob, limits: QueueLimits) -> Result<Enqueued, StoreError> {
        let spec = serde_json::to_string(&job.spec)
            .map_err(|e| StoreError::Backend(format!("cannot encode the job spec: {e}")))?;
        let id = uuid::Uuid::new_v4().to_string();
        let mut tx = self.write().await?;
        if let Some(key) = &job.idempotency {
            let row = sqlx::query(concat!(
                "SELECT request_hash, ",
                job_columns!(),
                " FROM jobs WHERE tenant = ? AND idempotency_key = ?"
            ))
            .bind(&job.tenant)
            .bind(&key.key)
            .fetch_optional(&mut *tx)
            .await
            .map_err(db)?;
            if let Some(row) = row {
                tx.rollback().await.map_err(db)?;
                return rows::replay(&row, key, db);
            }
        }
        let (queued, mine): (i64, i64) = sqlx::query_as(
            "SELECT COUNT(*), COALESCE(SUM(tenant = ?), 0) FROM jobs WHERE status = 'queued'",
        )
        .bind(&job.tenant)
        .fetch_one(&mut *tx)
        .await
        .map_err(db)?;
        if let Err(e) = rows::check_queue(queued, mine, &job.tenant, limits) {
            tx.rollback().await.map_err(db)?;
            return Err(e);
        }
        let seq: i64 =
            sqlx::query_scalar("UPDATE job_seq SET last = last + 1 WHERE id = 1 RETURNING last")
                .fetch_one(&mut *tx)
                .await
                .map_err(db)?;
        let (key, hash) = job
            .idempotency
            .as_ref()
            .map(|i| (i.key.as_str(), i.request_hash.as_str()))
            .unzip();
        let row = sqlx::query(concat!(
            "INSERT INTO jobs (id, seq, tenant, status, spec, created_at_ms, \
             idempotency_key, request_hash) \
             VALUES (?, ?, ?, 'queued', ?, ?, ?, ?) RETURNING ",
            job_columns!()
        ))
        .bind(&id)
        .bind(seq)
        .bind(&job.tenant)
        .bind(&spec)
        .bind(now_ms())
        .bind(key)
        .bind(hash)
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
        Ok(Enqueued {
            job: record,
            replayed: false,
        })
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
        let Some((before, fetch)) = rows::page_bounds(query) else {
            return Ok(JobPage {
                jobs: Vec::new(),
                next: None,
            });
        };
        let rows = sqlx::query(concat!(
            "SELECT ",
            job_columns!(),
            " FROM jobs WHERE (?1 IS NULL OR tenant = ?1) AND (?2 IS NULL OR status = ?2) \
             AND seq < ?3 ORDER BY seq DESC LIMIT ?4"
        ))
        .bind(query.tenant.as_deref())
        .bind(query.status.map(JobStatus::as_str))
        .bind(before)
        .bind(fetch)
        .fetch_all(&self.pool)
        .await
        .map_err(db)?;
        rows::page(&rows, query.limit, db)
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

    async fn claim(
        &self,
        worker: &str,
        lease: Duration,
    ) -> Result<Option<(JobRecord, Vec<u8>)>, StoreError> {
        let mut tx = self.write().await?;
        let now = now_ms();
        let row = sqlx::query(concat!(
            "UPDATE jobs SET status = 'running', started_at_ms = ?, attempts = attempts + 1, \
             worker = ?, cancel_requested = 0, lease_expires_at_ms = ? \
             WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY seq LIMIT 1) \
             AND status = 'queued' RETURNING ",
            job_columns!()
        ))
        .bind(now)
        .bind(worker)
        .bind(rows::lease_end(now, lease))
        .fetch_optional(&mut *tx)
        .await
        .map_err(db)?;
        let Some(row) = row else {
            tx.rollback().await.map_err(db)?;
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

    /// Also true when the job is no longer `worker`'s running job (or is
    /// gone), so that its worker stops: nothing it finishes would be recorded.
    async fn progress(
        &self,
        id: &str,
        worker: &str,
        progress: Option<&IterationInfo>,
        lease: Duration,
    ) -> Result<bool, StoreError> {
        let progress = progress
            .map(serde_json::to_string)
            .transpose()
            .map_err(|e| StoreError::Backend(format!("cannot encode the progress: {e}")))?;
        let flag: Option<bool> = sqlx::query_scalar(
            "UPDATE jobs SET progress = COALESCE(?, progress), lease_expires_at_ms = ? \
             WHERE id = ? AND status = 'running' AND worker = ? RETURNING cancel_requested",
        )
        .bind(progress)
        .bind(rows::lease_end(now_ms(), lease))
        .bind(id)
        .bind(worker)
        .fetch_optional(&self.pool)
        .await
        .map_err(db)?;
        Ok(flag.unwrap_or(true))
    }

    async fn complete(
        &self,
        id: &str,
        worker: &str,
        result: &[u8],
        report: &[u8],
    ) -> Result<bool, StoreError> {
        let mut tx = self.write().await?;
        let done = sqlx::query(
            "UPDATE jobs SET status = 'succeeded', finished_at_ms = ?, lease_expires_at_ms = NULL \
             WHERE id = ? AND status = 'running' AND worker = ?",
        )
        .bind(now_ms())
        .bind(id)
        .bind(worker)
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        if done.rows_affected() == 0 {
            tx.rollback().await.map_err(db)?;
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

    async fn fail(&self, id: &str, worker: &str, error: &JobError) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "UPDATE jobs SET status = 'failed', finished_at_ms = ?, error_kind = ?, \
             error_message = ?, lease_expires_at_ms = NULL \
             WHERE id = ? AND status = 'running' AND worker = ?",
        )
        .bind(now_ms())
        .bind(&error.kind)
        .bind(&error.message)
        .bind(id)
        .bind(worker)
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

    async fn finish_cancelled(&self, id: &str, worker: &str) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "UPDATE jobs SET status = 'cancelled', finished_at_ms = ?, lease_expires_at_ms = NULL \
             WHERE id = ? AND status = 'running' AND worker = ?",
        )
        .bind(now_ms())
        .bind(id)
        .bind(worker)
        .execute(&self.pool)
        .await
        .map_err(db)?;
        Ok(done.rows_affected() > 0)
    }

    /// Back to `queued` (not started, no progress, attempts kept), unless a
    /// cancellation was requested while it ran: then the job ends `cancelled`
    /// rather than running again. True in both cases.
    async fn requeue(&self, id: &str, worker: &str) -> Result<bool, StoreError> {
        let done = sqlx::query(concat!(
            "UPDATE jobs SET ",
            requeue_set!(),
            " WHERE id = ?2 AND status = 'running' AND worker = ?3"
        ))
        .bind(now_ms())
        .bind(id)
        .bind(worker)
        .execute(&self.pool)
        .await
        .map_err(db)?;
        Ok(done.rows_affected() > 0)
    }

    /// Like [`JobStore::requeue`] for every running job: one process uses a
    /// SQLite store, so on its start no job can still be running anywhere.
    async fn requeue_running(&self) -> Result<u64, StoreError> {
        let mut tx = self.write().await?;
        let requeued: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM jobs WHERE status = 'running' AND NOT cancel_requested",
        )
        .fetch_one(&mut *tx)
        .await
        .map_err(db)?;
        sqlx::query(concat!(
            "UPDATE jobs SET ",
            requeue_set!(),
            " WHERE status = 'running'"
        ))
        .bind(now_ms())
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        tx.commit().await.map_err(db)?;
        Ok(u64::try_from(requeued).unwrap_or(0))
    }

    async fn requeue_expired(&self, max_attempts: u32) -> Result<Expired, StoreError> {
        let now = now_ms();
        let mut tx = self.write().await?;
        let failed = sqlx::query(
            "UPDATE jobs SET status = 'failed', finished_at_ms = ?, error_kind = ?, \
             error_message = 'its worker stopped renewing its lease on each of its ' || attempts \
             || ' attempts', lease_expires_at_ms = NULL \
             WHERE status = 'running' AND lease_expires_at_ms < ? AND NOT cancel_requested \
             AND attempts >= ?",
        )
        .bind(now)
        .bind(LEASE_EXPIRED)
        .bind(now)
        .bind(i64::from(max_attempts))
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        let requeued: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM jobs WHERE status = 'running' AND lease_expires_at_ms < ? \
             AND NOT cancel_requested",
        )
        .bind(now)
        .fetch_one(&mut *tx)
        .await
        .map_err(db)?;
        sqlx::query(concat!(
            "UPDATE jobs SET ",
            requeue_set!(),
            " WHERE status = 'running' AND lease_expires_at_ms < ?1"
        ))
        .bind(now)
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        tx.commit().await.map_err(db)?;
        Ok(Expired {
            requeued: u64::try_from(requeued).unwrap_or(0),
            failed: failed.rows_affected(),
        })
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
        let rows = rows
            .iter()
            .map(|row| Ok((row.try_get(0).map_err(db)?, row.try_get(1).map_err(db)?)))
            .collect::<Result<Vec<(String, i64)>, StoreError>>()?;
        rows::status_counts(rows)
    }

    async fn ping(&self) -> Result<(), StoreError> {
        sqlx::query("SELECT 1")
            .fetch_one(&self.pool)
            .await
            .map_err(db)?;
        Ok(())
    }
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

/// A job from a SQLite row with [`job_columns!`].
fn record(row: &SqliteRow) -> Result<JobRecord, StoreError> {
    rows::record(row, db)
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::jobs::store::conformance::{Backend, store_conformance};

    /// A store file in a folder of its own, removed with the backend.
    struct SqliteBackend {
        dir: tempfile::TempDir,
    }

    impl Backend for SqliteBackend {
        async fn open(&self) -> Arc<dyn JobStore> {
            Arc::new(
                SqliteStore::open(&self.dir.path().join("jobs.db"))
                    .await
                    .unwrap(),
            )
        }
    }

    async fn backend() -> SqliteBackend {
        SqliteBackend {
            dir: tempfile::tempdir().unwrap(),
        }
    }

    store_conformance!(backend());

    /// A fresh store in a folder of its own (kept alive by the returned guard).
    async fn fresh() -> (tempfile::TempDir, SqliteStore) {
        let dir = tempfile::tempdir().unwrap();
        let store = SqliteStore::open(&dir.path().join("jobs.db"))
            .await
            .unwrap();
        (dir, store)
    }

    /// Sets `PRAGMA max_page_count` on every connection of the pool.
    async fn limit_pages(store: &SqliteStore, pages: i64) {
        let mut held = Vec::new();
        for _ in 0..POOL_SIZE {
            let mut conn = store.pool.acquire().await.unwrap();
            sqlx::query(&format!("PRAGMA max_page_count = {pages}"))
                .execute(&mut *conn)
                .await
                .unwrap();
            held.push(conn);
        }
    }

    /// A full disk (here: SQLite's page limit reached) makes writes fail
    /// as "unavailable" (503 to clients), leaves what was stored readable
    /// and the database intact, and the store works again once there is
    /// room (the connection whose transaction SQLite rolled back is not
    /// reused).
    #[tokio::test]
    async fn a_full_disk_is_unavailable_and_loses_nothing() {
        let (_dir, store) = fresh().await;
        let kept = store
            .enqueue(job(1), QueueLimits::total(10))
            .await
            .unwrap()
            .job;
        let pages: i64 = sqlx::query_scalar("PRAGMA page_count")
            .fetch_one(&store.pool)
            .await
            .unwrap();
        limit_pages(&store, pages).await;
        let big = NewJob {
            input: vec![7; 1 << 20],
            ..job(2)
        };
        match store.enqueue(big.clone(), QueueLimits::total(10)).await {
            Err(StoreError::Unavailable(m)) => assert!(m.contains("full"), "{m}"),
            other => panic!("expected Unavailable, got {other:?}"),
        }
        assert_eq!(store.get(&kept.id).await.unwrap().unwrap(), kept);
        assert_eq!(store.input(&kept.id).await.unwrap().unwrap(), b"mesh 1");
        assert_eq!(store.counts().await.unwrap()[0], (JobStatus::Queued, 1));
        let check: String = sqlx::query_scalar("PRAGMA integrity_check")
            .fetch_one(&store.pool)
            .await
            .unwrap();
        assert_eq!(check, "ok");
        limit_pages(&store, 1_073_741_823).await;
        store.enqueue(big, QueueLimits::total(100)).await.unwrap();
        // every connection of the pool can write again
        for n in 0..2 * POOL_SIZE as usize {
            store
                .enqueue(job(10 + n), QueueLimits::total(100))
                .await
                .unwrap();
        }
        assert_eq!(
            store.counts().await.unwrap()[0],
            (JobStatus::Queued, 2 + 2 * POOL_SIZE as u64)
        );
    }

    fn job(n: usize) -> NewJob {
        NewJob {
            tenant: "a".into(),
            spec: serde_json::json!({ "surface": "plane", "n": n }),
            input: format!("mesh {n}").into_bytes(),
            idempotency: None,
        }
    }

    #[tokio::test]
    async fn deleting_a_job_deletes_its_data_and_seqs_are_not_reused() {
        let (_dir, store) = fresh().await;
        let first = store
            .enqueue(job(1), QueueLimits::total(10))
            .await
            .unwrap()
            .job
            .id;
        let second = store
            .enqueue(job(2), QueueLimits::total(10))
            .await
            .unwrap()
            .job
            .id;
        assert!(store.delete(&first).await.unwrap());
        assert!(store.delete(&second).await.unwrap());
        let blobs: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM job_data")
            .fetch_one(&store.pool)
            .await
            .unwrap();
        assert_eq!(blobs, 0);
        store.enqueue(job(3), QueueLimits::total(10)).await.unwrap();
        let seqs: Vec<i64> = sqlx::query_scalar("SELECT seq FROM jobs")
            .fetch_all(&store.pool)
            .await
            .unwrap();
        assert_eq!(seqs, [3]);
    }

    #[tokio::test]
    async fn an_in_memory_store_works_and_is_shared_by_its_users() {
        let store = Arc::new(SqliteStore::open_in_memory().await.unwrap());
        let id = store
            .enqueue(job(1), QueueLimits::total(10))
            .await
            .unwrap()
            .job
            .id;
        let other = Arc::clone(&store);
        let claimed =
            tokio::spawn(async move { other.claim("w", Duration::from_secs(60)).await.unwrap() })
                .await
                .unwrap()
                .unwrap();
        assert_eq!(claimed.0.id, id);
        assert_eq!(
            store.get(&id).await.unwrap().unwrap().status,
            JobStatus::Running
        );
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
