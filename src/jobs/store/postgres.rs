//! The shared job store: a PostgreSQL database, for several service processes
//! (on one machine or many) working on one queue.
//!
//! The schema is the SQLite store's (`migrations/postgres/`): jobs in `jobs`,
//! their blobs (input, result, report) as `bytea` in `job_data`, so that one
//! backup of the database holds everything and listing jobs never reads a
//! mesh. `jobs.seq` comes from a sequence, which never hands out a value twice:
//! it orders the queue (oldest first) and the job list (newest first), and a
//! list cursor is the `seq` of the last job of a page.
//!
//! Concurrency, at PostgreSQL's default READ COMMITTED isolation:
//! - a claim picks the oldest queued job with `FOR UPDATE SKIP LOCKED`, so
//!   claimers on any number of connections never wait for each other and never
//!   share a job;
//! - an enqueue takes a transaction-scoped advisory lock before it counts the
//!   queue, so two enqueues can never both pass the capacity check;
//! - every write that ends a job applies only `WHERE status = 'running'` (the
//!   row lock makes that check and the write one step), so a late result can
//!   never overwrite a cancellation or a deletion;
//! - every transaction ends in an explicit commit or rollback, also on the
//!   early returns: a transaction sqlx drops is rolled back only when its
//!   connection is next used, and until then it would keep its locks (the
//!   enqueue lock among them).
//!
//! The database to use, and its schema, come from the URL:
//! `postgres://user@host:5432/db`, with `?options=-c%20search_path%3Dname`
//! to keep the tables in a schema of their own.

use std::str::FromStr;
use std::time::Duration;

use std::sync::Arc;

use sqlx::postgres::{PgConnectOptions, PgListener, PgPoolOptions, PgRow};
use sqlx::{PgPool, Postgres, Row, Transaction};
use tokio::sync::Notify;
use tokio_util::sync::CancellationToken;

use super::rows::{self, job_columns, now_ms};
use super::{
    CancelOutcome, Enqueued, Expired, JobError, JobPage, JobRecord, JobStatus, JobStore,
    LEASE_EXPIRED, ListQuery, NewJob, QueueLimits, StoreError,
};
use crate::solver::IterationInfo;

/// The schema, embedded at compile time from `migrations/postgres/`.
static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/postgres");

/// Connections per process: the API's readers and the workers' writes.
const POOL_SIZE: u32 = 8;

/// How long a caller waits for a free connection (or for the server to answer
/// a new one).
const ACQUIRE_TIMEOUT: Duration = Duration::from_secs(10);

/// The key of the advisory lock that serialises enqueues (the capacity check).
/// Any constant works; this one spells "beltrami" in ASCII.
const ENQUEUE_LOCK: i64 = 0x6265_6c74_7261_6d69;

/// The `SET` list that hands a running job back: to `queued` (not started,
/// no progress, no worker, attempts kept), or to `cancelled` when that was
/// asked for. `$1` is now (ms).
macro_rules! requeue_set {
    () => {
        "finished_at_ms = CASE WHEN cancel_requested THEN $1 ELSE NULL END, \
         status = CASE WHEN cancel_requested THEN 'cancelled' ELSE 'queued' END, \
         started_at_ms = CASE WHEN cancel_requested THEN started_at_ms ELSE NULL END, \
         progress = CASE WHEN cancel_requested THEN progress ELSE NULL END, \
         worker = NULL, lease_expires_at_ms = NULL"
    };
}

/// The LISTEN/NOTIFY channel on which enqueues wake idle workers.
macro_rules! queue_channel {
    () => {
        "beltrami_queue"
    };
}

/// How long the queue watcher waits before it listens again after losing
/// its connection.
const RELISTEN_AFTER: Duration = Duration::from_secs(1);

/// Jobs in one PostgreSQL database.
#[derive(Clone, Debug)]
pub struct PostgresStore {
    pool: PgPool,
}

impl PostgresStore {
    /// Connects to the database named by `url` and brings its schema up to
    /// date (the migrations take a lock, so processes starting together do not
    /// race). A URL that does not parse, a server that does not answer and a
    /// failing migration give [`StoreError::Unavailable`], naming the server
    /// (never the password).
    pub async fn open(url: &str) -> Result<PostgresStore, StoreError> {
        let options = PgConnectOptions::from_str(url)
            .map_err(|e| StoreError::Unavailable(format!("cannot read the PostgreSQL URL: {e}")))?;
        let server = format!(
            "{}:{}/{}",
            options.get_host(),
            options.get_port(),
            options.get_database().unwrap_or("")
        );
        let cannot_open = |e: &dyn std::fmt::Display| {
            StoreError::Unavailable(format!("cannot open job store at postgres://{server}: {e}"))
        };
        let pool = PgPoolOptions::new()
            .max_connections(POOL_SIZE)
            .acquire_timeout(ACQUIRE_TIMEOUT)
            .connect_with(options)
            .await
            .map_err(|e| cannot_open(&e))?;
        MIGRATOR.run(&pool).await.map_err(|e| cannot_open(&e))?;
        Ok(PostgresStore { pool })
    }

    /// Closes the connections (waits for them to finish what they are doing).
    pub async fn close(&self) {
        self.pool.close().await;
    }

    async fn begin(&self) -> Result<Transaction<'static, Postgres>, StoreError> {
        self.pool.begin().await.map_err(db)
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
impl JobStore for PostgresStore {
    async fn enqueue(&self, job: NewJob, limits: QueueLimits) -> Result<Enqueued, StoreError> {
        let spec = serde_json::to_string(&job.spec)
            .map_err(|e| StoreError::Backend(format!("cannot encode the job spec: {e}")))?;
        let id = uuid::Uuid::new_v4().to_string();
        let mut tx = self.begin().await?;
        // one enqueue at a time: the counts and the idempotency check hold
        // until the commit
        sqlx::query("SELECT pg_advisory_xact_lock($1)")
            .bind(ENQUEUE_LOCK)
            .execute(&mut *tx)
            .await
            .map_err(db)?;
        if let Some(key) = &job.idempotency {
            let row = sqlx::query(concat!(
                "SELECT request_hash, ",
                job_columns!(),
                " FROM jobs WHERE tenant = $1 AND idempotency_key = $2"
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
            "SELECT COUNT(*), COUNT(*) FILTER (WHERE tenant = $1) FROM jobs \
             WHERE status = 'queued'",
        )
        .bind(&job.tenant)
        .fetch_one(&mut *tx)
        .await
        .map_err(db)?;
        if let Err(e) = rows::check_queue(queued, mine, &job.tenant, limits) {
            tx.rollback().await.map_err(db)?;
            return Err(e);
        }
        let (key, hash) = job
            .idempotency
            .as_ref()
            .map(|i| (i.key.as_str(), i.request_hash.as_str()))
            .unzip();
        let row = sqlx::query(concat!(
            "INSERT INTO jobs (id, seq, tenant, status, spec, created_at_ms, \
             idempotency_key, request_hash) \
             VALUES ($1, nextval('job_seq'), $2, 'queued', $3, $4, $5, $6) RETURNING ",
            job_columns!()
        ))
        .bind(&id)
        .bind(&job.tenant)
        .bind(&spec)
        .bind(now_ms())
        .bind(key)
        .bind(hash)
        .fetch_one(&mut *tx)
        .await
        .map_err(db)?;
        sqlx::query("INSERT INTO job_data (job_id, input) VALUES ($1, $2)")
            .bind(&id)
            .bind(&job.input)
            .execute(&mut *tx)
            .await
            .map_err(db)?;
        // delivered to the listeners when the transaction commits
        sqlx::query(concat!("NOTIFY ", queue_channel!()))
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
            " FROM jobs WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&self.pool)
        .await
        .map_err(db)?;
        row.as_ref().map(record).transpose()
    }

    /// Newest first by `seq`; cursors as in the SQLite store: the `seq` of the
    /// last job of the previous page, and a cursor that is not a number gives an
    /// empty page without `next` (as does a `limit` of 0).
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
            " FROM jobs WHERE ($1::TEXT IS NULL OR tenant = $1) \
             AND ($2::TEXT IS NULL OR status = $2) AND seq < $3 \
             ORDER BY seq DESC LIMIT $4"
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
        self.blob(id, "SELECT input FROM job_data WHERE job_id = $1")
            .await
    }

    async fn result(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        self.blob(id, "SELECT result FROM job_data WHERE job_id = $1")
            .await
    }

    async fn report(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        self.blob(id, "SELECT report FROM job_data WHERE job_id = $1")
            .await
    }

    async fn claim(
        &self,
        worker: &str,
        lease: Duration,
    ) -> Result<Option<(JobRecord, Vec<u8>)>, StoreError> {
        let mut tx = self.begin().await?;
        let now = now_ms();
        let row = sqlx::query(concat!(
            "UPDATE jobs SET status = 'running', started_at_ms = $1, attempts = attempts + 1, \
             worker = $2, cancel_requested = FALSE, lease_expires_at_ms = $3 \
             WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY seq LIMIT 1 \
                         FOR UPDATE SKIP LOCKED) \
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
            sqlx::query_scalar("SELECT input FROM job_data WHERE job_id = $1")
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
            "UPDATE jobs SET progress = COALESCE($1, progress), lease_expires_at_ms = $2 \
             WHERE id = $3 AND status = 'running' AND worker = $4 RETURNING cancel_requested",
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
        let mut tx = self.begin().await?;
        let done = sqlx::query(
            "UPDATE jobs SET status = 'succeeded', finished_at_ms = $1, lease_expires_at_ms = NULL \
             WHERE id = $2 AND status = 'running' AND worker = $3",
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
        sqlx::query("UPDATE job_data SET result = $1, report = $2 WHERE job_id = $3")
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
            "UPDATE jobs SET status = 'failed', finished_at_ms = $1, error_kind = $2, \
             error_message = $3, lease_expires_at_ms = NULL \
             WHERE id = $4 AND status = 'running' AND worker = $5",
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
        let mut tx = self.begin().await?;
        // Lock the row first, so that its status cannot change under the
        // decision (a claim waits, or skips it).
        let row = sqlx::query(concat!(
            "SELECT ",
            job_columns!(),
            " FROM jobs WHERE id = $1 FOR UPDATE"
        ))
        .bind(id)
        .fetch_optional(&mut *tx)
        .await
        .map_err(db)?;
        let Some(row) = row else {
            tx.rollback().await.map_err(db)?;
            return Ok(CancelOutcome::NotFound);
        };
        let job = record(&row)?;
        let outcome = match job.status {
            JobStatus::Queued => {
                let row = sqlx::query(concat!(
                    "UPDATE jobs SET status = 'cancelled', finished_at_ms = $1 \
                     WHERE id = $2 RETURNING ",
                    job_columns!()
                ))
                .bind(now_ms())
                .bind(id)
                .fetch_one(&mut *tx)
                .await
                .map_err(db)?;
                CancelOutcome::Cancelled(record(&row)?)
            }
            JobStatus::Running => {
                let row = sqlx::query(concat!(
                    "UPDATE jobs SET cancel_requested = TRUE WHERE id = $1 RETURNING ",
                    job_columns!()
                ))
                .bind(id)
                .fetch_one(&mut *tx)
                .await
                .map_err(db)?;
                CancelOutcome::Requested(record(&row)?)
            }
            _ => CancelOutcome::Finished(job),
        };
        tx.commit().await.map_err(db)?;
        Ok(outcome)
    }

    async fn finish_cancelled(&self, id: &str, worker: &str) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "UPDATE jobs SET status = 'cancelled', finished_at_ms = $1, lease_expires_at_ms = NULL \
             WHERE id = $2 AND status = 'running' AND worker = $3",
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
    /// cancellation was requested while it ran: then the job ends `cancelled`.
    /// True in both cases.
    async fn requeue(&self, id: &str, worker: &str) -> Result<bool, StoreError> {
        let done = sqlx::query(concat!(
            "UPDATE jobs SET ",
            requeue_set!(),
            " WHERE id = $2 AND status = 'running' AND worker = $3"
        ))
        .bind(now_ms())
        .bind(id)
        .bind(worker)
        .execute(&self.pool)
        .await
        .map_err(db)?;
        Ok(done.rows_affected() > 0)
    }

    /// Several processes share a PostgreSQL store, and on one's start the
    /// others may be running jobs: only expired leases are taken back (with
    /// no limit on attempts: the jobs of a crashed process are not its fault).
    async fn requeue_running(&self) -> Result<u64, StoreError> {
        Ok(self.requeue_expired(u32::MAX).await?.requeued)
    }

    async fn requeue_expired(&self, max_attempts: u32) -> Result<Expired, StoreError> {
        let now = now_ms();
        let mut tx = self.begin().await?;
        let failed = sqlx::query(
            "UPDATE jobs SET status = 'failed', finished_at_ms = $1, error_kind = $2, \
             error_message = 'its worker stopped renewing its lease on each of its ' || attempts \
             || ' attempts', lease_expires_at_ms = NULL \
             WHERE status = 'running' AND lease_expires_at_ms < $1 AND NOT cancel_requested \
             AND attempts >= $3",
        )
        .bind(now)
        .bind(LEASE_EXPIRED)
        .bind(i64::from(max_attempts))
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        let requeued = sqlx::query(
            "UPDATE jobs SET status = 'queued', started_at_ms = NULL, progress = NULL, \
             worker = NULL, lease_expires_at_ms = NULL \
             WHERE status = 'running' AND lease_expires_at_ms < $1 AND NOT cancel_requested",
        )
        .bind(now)
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        sqlx::query(
            "UPDATE jobs SET status = 'cancelled', finished_at_ms = $1, worker = NULL, \
             lease_expires_at_ms = NULL \
             WHERE status = 'running' AND lease_expires_at_ms < $1 AND cancel_requested",
        )
        .bind(now)
        .execute(&mut *tx)
        .await
        .map_err(db)?;
        tx.commit().await.map_err(db)?;
        Ok(Expired {
            requeued: requeued.rows_affected(),
            failed: failed.rows_affected(),
        })
    }

    /// True when the job was deleted (with its input, result and report),
    /// whatever its status; false when there is no such job.
    async fn delete(&self, id: &str) -> Result<bool, StoreError> {
        let done = sqlx::query("DELETE FROM jobs WHERE id = $1")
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

    /// LISTEN on the queue channel (NOTIFY is sent by every enqueue, in its
    /// transaction); a lost connection is listened on again, and meanwhile
    /// the workers' polling carries on.
    async fn watch_queue(&self, wake: Arc<Notify>, shutdown: CancellationToken) {
        while !shutdown.is_cancelled() {
            let listener = async {
                let mut listener = PgListener::connect_with(&self.pool).await?;
                listener.listen(queue_channel!()).await?;
                loop {
                    listener.recv().await?;
                    wake.notify_waiters();
                }
            };
            let ended: Result<(), sqlx::Error> = tokio::select! {
                r = listener => r,
                _ = shutdown.cancelled() => return,
            };
            if let Err(e) = ended {
                tracing::warn!(error = %e, "lost the job queue's notifications; listening again");
            }
            tokio::select! {
                _ = tokio::time::sleep(RELISTEN_AFTER) => {}
                _ = shutdown.cancelled() => return,
            }
        }
    }

    async fn ping(&self) -> Result<(), StoreError> {
        sqlx::query("SELECT 1")
            .fetch_one(&self.pool)
            .await
            .map_err(db)?;
        Ok(())
    }
}

/// A store error from a database error: lost connections, a server that is
/// shutting down or out of resources make the store unavailable (worth a
/// retry); the rest is a failure.
fn db(e: sqlx::Error) -> StoreError {
    // SQLSTATE classes: 08 connection exception, 53 insufficient resources,
    // 57 operator intervention (shutdown, cancelled statements), 58 system error.
    const UNAVAILABLE_CLASSES: [&str; 4] = ["08", "53", "57", "58"];
    let unavailable = match &e {
        sqlx::Error::Io(_)
        | sqlx::Error::Tls(_)
        | sqlx::Error::PoolTimedOut
        | sqlx::Error::PoolClosed
        | sqlx::Error::WorkerCrashed => true,
        sqlx::Error::Database(d) => d
            .code()
            .is_some_and(|c| UNAVAILABLE_CLASSES.iter().any(|class| c.starts_with(class))),
        _ => false,
    };
    if unavailable {
        StoreError::Unavailable(e.to_string())
    } else {
        StoreError::Backend(e.to_string())
    }
}

/// A job from a PostgreSQL row with [`job_columns!`].
fn record(row: &PgRow) -> Result<JobRecord, StoreError> {
    rows::record(row, db)
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::jobs::store::conformance::{Backend, store_conformance};

    /// The server the tests use: `BELTRAMI_TEST_POSTGRES`, or the local one
    /// (`postgres://postgres@127.0.0.1:5432/test`). The tests fail, naming the
    /// variable, when it does not answer.
    fn server_url() -> String {
        std::env::var("BELTRAMI_TEST_POSTGRES")
            .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string())
    }

    /// A schema of its own on the test server, dropped with the backend.
    struct PostgresBackend {
        schema: String,
    }

    impl PostgresBackend {
        async fn new() -> PostgresBackend {
            let schema = format!("t_{}", uuid::Uuid::new_v4().simple());
            let url = server_url();
            let pool = PgPool::connect(&url).await.unwrap_or_else(|e| {
                panic!(
                    "the PostgreSQL tests need a server: set BELTRAMI_TEST_POSTGRES \
                     (now '{url}'): {e}"
                )
            });
            sqlx::query(&format!("CREATE SCHEMA {schema}"))
                .execute(&pool)
                .await
                .unwrap();
            pool.close().await;
            PostgresBackend { schema }
        }

        /// The server URL with this schema first on the search path.
        fn url(&self) -> String {
            let url = server_url();
            let sep = if url.contains('?') { '&' } else { '?' };
            format!("{url}{sep}options=-c%20search_path%3D{}", self.schema)
        }
    }

    impl Backend for PostgresBackend {
        async fn open(&self) -> Arc<dyn JobStore> {
            Arc::new(PostgresStore::open(&self.url()).await.unwrap())
        }
    }

    impl Drop for PostgresBackend {
        fn drop(&mut self) {
            // Drop runs inside the test's runtime, which cannot block on a
            // future: drop the schema from a thread with a runtime of its own.
            let schema = self.schema.clone();
            let _ = std::thread::spawn(move || {
                let runtime = tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                    .ok()?;
                runtime.block_on(async {
                    let pool = PgPool::connect(&server_url()).await.ok()?;
                    // Never wait long for a lock a test left behind.
                    let mut conn = pool.acquire().await.ok()?;
                    sqlx::query("SET lock_timeout = '10s'")
                        .execute(&mut *conn)
                        .await
                        .ok()?;
                    sqlx::query(&format!("DROP SCHEMA IF EXISTS {schema} CASCADE"))
                        .execute(&mut *conn)
                        .await
                        .ok()?;
                    drop(conn);
                    pool.close().await;
                    Some(())
                })
            })
            .join();
        }
    }

    store_conformance!(PostgresBackend::new());

    #[tokio::test]
    async fn the_schema_comes_from_the_url_and_opening_twice_migrates_once() {
        let backend = PostgresBackend::new().await;
        let first = PostgresStore::open(&backend.url()).await.unwrap();
        let second = PostgresStore::open(&backend.url()).await.unwrap();
        first
            .enqueue(
                NewJob {
                    tenant: "a".into(),
                    spec: serde_json::json!({}),
                    input: vec![0, 159, 146, 150, 255],
                    idempotency: None,
                },
                QueueLimits::total(1),
            )
            .await
            .unwrap();
        let (job, input) = second
            .claim("w", Duration::from_secs(60))
            .await
            .unwrap()
            .unwrap();
        assert_eq!(input, [0, 159, 146, 150, 255], "bytea keeps any bytes");
        assert_eq!(job.attempts, 1);
        let schema: String = sqlx::query_scalar(
            "SELECT table_schema::TEXT FROM information_schema.tables WHERE table_name = 'jobs' \
             AND table_schema = current_schema()",
        )
        .fetch_one(&first.pool)
        .await
        .unwrap();
        assert_eq!(schema, backend.schema);
        first.close().await;
        second.close().await;
    }

    #[tokio::test]
    async fn a_server_that_does_not_answer_is_unavailable() {
        match PostgresStore::open("postgres://beltrami:secret@127.0.0.1:1/jobs").await {
            Err(StoreError::Unavailable(m)) => {
                assert!(m.contains("postgres://127.0.0.1:1/jobs"), "{m}");
                assert!(!m.contains("secret"), "the password must not show: {m}");
            }
            other => panic!("expected Unavailable, got {:?}", other.map(|_| ())),
        }
        assert!(matches!(
            PostgresStore::open("postgres://[bad").await,
            Err(StoreError::Unavailable(_))
        ));
    }
}
