//! Jobs: the durable store and the workers that run the solver on them.
//!
//! [`store`] holds the store's trait and its two backends (SQLite, PostgreSQL);
//! [`open`] picks one from the store URL.

pub mod spec;
pub mod store;
pub mod worker;

use std::path::Path;
use std::sync::Arc;

pub use spec::{JobSpec, MeshInfo};
pub use store::postgres::PostgresStore;
pub use store::sqlite::SqliteStore;
pub use store::{
    ANONYMOUS_TENANT, CancelOutcome, Enqueued, Idempotency, JobError, JobPage, JobRecord,
    JobStatus, JobStore, ListQuery, NewJob, QueueLimits, StoreError,
};

/// Opens the store named by `url`:
///
/// - `sqlite://PATH` (or `sqlite:PATH`): the SQLite file at PATH, relative
///   (`sqlite://data/jobs.db`) or absolute (`sqlite:///var/lib/beltrami/jobs.db`),
///   created if missing; PATH is taken literally (no `?options`);
/// - `sqlite::memory:` (or `sqlite://:memory:`): a store in memory, for trials;
/// - `postgres://…` / `postgresql://…`: a PostgreSQL database (see
///   [`store::postgres`]), shared by every process given the same URL.
///
/// Anything else is a [`StoreError::BadUrl`].
pub async fn open(url: &str) -> Result<Arc<dyn JobStore>, StoreError> {
    if url == "sqlite::memory:" || url == "sqlite://:memory:" {
        return Ok(Arc::new(SqliteStore::open_in_memory().await?));
    }
    if let Some(path) = url
        .strip_prefix("sqlite://")
        .or_else(|| url.strip_prefix("sqlite:"))
    {
        if path.is_empty() {
            return Err(StoreError::BadUrl(url.to_string()));
        }
        return Ok(Arc::new(SqliteStore::open(Path::new(path)).await?));
    }
    if url.starts_with("postgres://") || url.starts_with("postgresql://") {
        return Ok(Arc::new(PostgresStore::open(url).await?));
    }
    Err(StoreError::BadUrl(url.to_string()))
}

/// A store URL fit for logs: a password in it (`scheme://user:password@host`)
/// is replaced by `***`.
pub fn redacted_url(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        return url.to_string();
    };
    let authority_end = rest.find(['/', '?']).unwrap_or(rest.len());
    let (authority, tail) = rest.split_at(authority_end);
    match authority.rsplit_once('@') {
        Some((userinfo, host)) => match userinfo.split_once(':') {
            Some((user, _password)) => format!("{scheme}://{user}:***@{host}{tail}"),
            None => url.to_string(),
        },
        None => url.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passwords_do_not_reach_the_logs() {
        assert_eq!(
            redacted_url("postgres://app:s3cr@t@db:5432/jobs?sslmode=require"),
            "postgres://app:***@db:5432/jobs?sslmode=require"
        );
        for kept in [
            "postgres://app@db/jobs",
            "postgres://db/jobs?options=-c%20search_path%3Dx",
            "sqlite://data/jobs.db",
            "sqlite::memory:",
        ] {
            assert_eq!(redacted_url(kept), kept);
        }
    }

    #[tokio::test]
    async fn open_picks_the_store_from_the_url() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub").join("jobs.db");
        let store = open(&format!("sqlite://{}", path.display())).await.unwrap();
        store.ping().await.unwrap();
        assert!(path.is_file());

        let store = open("sqlite::memory:").await.unwrap();
        store.ping().await.unwrap();

        // Nothing listens on port 1: the store is unavailable, and says where.
        match open("postgres://beltrami@127.0.0.1:1/jobs").await {
            Err(StoreError::Unavailable(m)) => assert!(m.contains("127.0.0.1:1/jobs"), "{m}"),
            other => panic!("expected Unavailable, got {:?}", other.map(|_| ())),
        }
        for bad in ["mysql://localhost/jobs", "jobs.db", "sqlite://", ""] {
            match open(bad).await {
                Err(StoreError::BadUrl(u)) => assert_eq!(u, bad),
                other => panic!("{bad}: expected BadUrl, got {:?}", other.map(|_| ())),
            }
        }
    }
}
