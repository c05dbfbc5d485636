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
use sqlx::{Sqlite, SqlitePool, Transaction};

use super::rows::{self, now_ms};
use super::sql::{requeue_set, sql_job_store};
use super::{JobRecord, StoreError};

/// The schema, embedded at compile time from `migrations/sqlite/`.
static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/sqlite");

/// How long a connection waits for another one's write lock before it gives up.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Connections of a file store. SQLite has one writer at a time; a few
/// connections let reads (WAL readers never block) go on beside it.
const POOL_SIZE: u32 = 4;

/// How long a caller waits for a free connection.
const ACQUIRE_TIMEOUT: Duration = Duration::from_secs(10);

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
            });
        let store = SqliteStore {
            pool: connect(pool, options, cannot_open).await?,
        };
        store.probe_write().await.map_err(|e| cannot_open(&e))?;
        Ok(store)
    }

    /// A write that changes nothing, rolled back: a store on a read-only
    /// folder or file (whose schema is already there, so the migrations
    /// wrote nothing) fails here, at start, rather than at its first job.
    async fn probe_write(&self) -> Result<(), String> {
        let mut tx = self.begin_write().await.map_err(|e| e.to_string())?;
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
            .acquire_timeout(ACQUIRE_TIMEOUT);
        Ok(SqliteStore {
            pool: connect(pool, options, cannot_open).await?,
        })
    }

    /// Closes the connections (waits for them to finish what they are doing).
    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// A transaction that holds the write lock from its start: every
    /// transaction of this store that reads before it writes takes it, so
    /// no two of them interleave.
    async fn begin_write(&self) -> Result<Transaction<'static, Sqlite>, StoreError> {
        self.pool.begin_with("BEGIN IMMEDIATE").await.map_err(db)
    }

    /// The write lock also keeps every other enqueue out.
    async fn begin_enqueue(&self) -> Result<Transaction<'static, Sqlite>, StoreError> {
        self.begin_write().await
    }
}

sql_job_store! {
    store: SqliteStore,
    database: Sqlite,
    // the write lock (`BEGIN IMMEDIATE`) already keeps other claimers and
    // cancellations out
    claim_lock: "",
    row_lock: "",
    next_seq: "UPDATE job_seq SET last = last + 1 WHERE id = 1 RETURNING last",
    // one process uses a SQLite store, and its submit handler wakes its
    // workers itself
    announce: None,
    own: {
        /// Like [`JobStore::requeue`] for every running job: one process uses a
        /// SQLite store, so on its start no job can still be running anywhere.
        async fn requeue_running(&self) -> Result<u64, StoreError> {
            let mut tx = self.begin_write().await?;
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
    },
}

/// The pool of `pool` to the database of `options`, with the schema brought up
/// to date; `cannot_open` words what fails.
async fn connect(
    pool: SqlitePoolOptions,
    options: SqliteConnectOptions,
    cannot_open: impl Fn(&dyn std::fmt::Display) -> StoreError,
) -> Result<SqlitePool, StoreError> {
    let pool = pool
        .connect_with(options)
        .await
        .map_err(|e| cannot_open(&e))?;
    MIGRATOR.run(&pool).await.map_err(|e| cannot_open(&e))?;
    Ok(pool)
}

/// A store error from a database error: lock and disk troubles, besides
/// those of every backend, make the store unavailable (worth a retry).
fn db(e: sqlx::Error) -> StoreError {
    // SQLITE_BUSY, SQLITE_LOCKED, SQLITE_IOERR, SQLITE_FULL, SQLITE_CANTOPEN
    // (primary codes; the low byte of an extended code).
    const UNAVAILABLE_CODES: [i64; 5] = [5, 6, 10, 13, 14];
    rows::store_error(e, |d| {
        d.code()
            .and_then(|c| c.parse::<i64>().ok())
            .is_some_and(|c| UNAVAILABLE_CODES.contains(&(c & 0xff)))
    })
}

/// A job from a SQLite row with [`job_columns!`].
fn record(row: &SqliteRow) -> Result<JobRecord, StoreError> {
    rows::record(row, db)
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::jobs::store::conformance::{Backend, enqueue_job, job, store_conformance};
    use crate::jobs::store::{JobStatus, JobStore, NewJob, QueueLimits};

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

    async fn backend() -> Option<SqliteBackend> {
        Some(SqliteBackend {
            dir: tempfile::tempdir().unwrap(),
        })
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

    #[tokio::test]
    async fn deleting_a_job_deletes_its_data_and_seqs_are_not_reused() {
        let (_dir, store) = fresh().await;
        let first = enqueue_job(&store, 1).await;
        let second = enqueue_job(&store, 2).await;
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
        let id = enqueue_job(&*store, 1).await;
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
        // synchronous 2 is FULL
        for (pragma, want) in [
            ("journal_mode", "wal"),
            ("synchronous", "2"),
            ("foreign_keys", "1"),
            ("busy_timeout", "5000"),
        ] {
            let row = sqlx::query(&format!("PRAGMA {pragma}"))
                .fetch_one(&mut *conn)
                .await
                .unwrap();
            let got = sqlx::Row::try_get::<String, _>(&row, 0)
                .or_else(|_| sqlx::Row::try_get::<i64, _>(&row, 0).map(|n| n.to_string()))
                .unwrap();
            assert_eq!(got, want, "PRAGMA {pragma}");
        }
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
