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
use std::sync::Arc;
use std::time::Duration;

use sqlx::postgres::{PgConnectOptions, PgListener, PgPoolOptions, PgRow};
use sqlx::{PgPool, Postgres, Transaction};
use tokio::sync::Notify;
use tokio_util::sync::CancellationToken;

use super::rows;
use super::sql::sql_job_store;
use super::{JobRecord, StoreError};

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

    async fn begin_write(&self) -> Result<Transaction<'static, Postgres>, StoreError> {
        self.pool.begin().await.map_err(db)
    }

    /// A transaction that holds the enqueue lock until it ends: one enqueue
    /// at a time, so that the counts and the idempotency check hold until
    /// the commit.
    async fn begin_enqueue(&self) -> Result<Transaction<'static, Postgres>, StoreError> {
        let mut tx = self.begin_write().await?;
        sqlx::query("SELECT pg_advisory_xact_lock($1)")
            .bind(ENQUEUE_LOCK)
            .execute(&mut *tx)
            .await
            .map_err(db)?;
        Ok(tx)
    }
}

sql_job_store! {
    store: PostgresStore,
    database: Postgres,
    // claimers on any number of connections never wait for each other and
    // never share a job
    claim_lock: " FOR UPDATE SKIP LOCKED",
    // the job's status cannot change under the decision (a claim waits, or
    // skips it)
    row_lock: " FOR UPDATE",
    next_seq: "SELECT nextval('job_seq')",
    // wakes the idle workers of every process listening on the queue
    // channel, when the transaction commits
    announce: Some(concat!("NOTIFY ", queue_channel!())),
    own: {
        /// Several processes share a PostgreSQL store, and on one's start the
        /// others may be running jobs: only expired leases are taken back (with
        /// no limit on attempts: the jobs of a crashed process are not its fault).
        async fn requeue_running(&self) -> Result<u64, StoreError> {
            Ok(self.requeue_expired(u32::MAX).await?.requeued)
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
                    tracing::warn!(
                        error = %e,
                        "lost the job queue's notifications; listening again"
                    );
                }
                tokio::select! {
                    _ = tokio::time::sleep(RELISTEN_AFTER) => {}
                    _ = shutdown.cancelled() => return,
                }
            }
        }
    },
}

/// A store error from a database error: a server that is shutting down or
/// out of resources, besides the troubles of every backend, makes the store
/// unavailable (worth a retry).
fn db(e: sqlx::Error) -> StoreError {
    // SQLSTATE classes: 08 connection exception, 53 insufficient resources,
    // 57 operator intervention (shutdown, cancelled statements), 58 system error.
    const UNAVAILABLE_CLASSES: [&str; 4] = ["08", "53", "57", "58"];
    rows::store_error(e, |d| {
        d.code()
            .is_some_and(|c| UNAVAILABLE_CLASSES.iter().any(|class| c.starts_with(class)))
    })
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
    use crate::jobs::store::{JobStore, NewJob, QueueLimits};

    /// The server the tests use: `BELTRAMI_TEST_POSTGRES`, or the local one
    /// (`postgres://postgres@127.0.0.1:5432/test`).
    fn server_url() -> String {
        std::env::var("BELTRAMI_TEST_POSTGRES")
            .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string())
    }

    /// A schema of its own on the test server, dropped with the backend.
    struct PostgresBackend {
        schema: String,
    }

    impl PostgresBackend {
        /// A fresh schema on the test server; `None`, after one line on
        /// stderr naming `BELTRAMI_TEST_POSTGRES`, when the server does not
        /// answer (CI checks that its server answers before the tests run).
        async fn new() -> Option<PostgresBackend> {
            let url = server_url();
            // one connection, not a pool: a pool would retry for its whole
            // acquire timeout
            let mut conn = match <sqlx::PgConnection as sqlx::Connection>::connect(&url).await {
                Ok(conn) => conn,
                Err(e) => {
                    // straight to stderr: the test harness keeps what
                    // eprintln! writes from a passing test
                    use std::io::Write as _;
                    let _ = writeln!(
                        std::io::stderr(),
                        "skipped: no PostgreSQL at '{url}' ({e}); set BELTRAMI_TEST_POSTGRES \
                         to a server to run the PostgreSQL store tests"
                    );
                    return None;
                }
            };
            let schema = format!("t_{}", uuid::Uuid::new_v4().simple());
            sqlx::query(&format!("CREATE SCHEMA {schema}"))
                .execute(&mut conn)
                .await
                .unwrap();
            sqlx::Connection::close(conn).await.unwrap();
            Some(PostgresBackend { schema })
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
        let Some(backend) = PostgresBackend::new().await else {
            return;
        };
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
