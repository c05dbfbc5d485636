//! What the integration tests share: the job stores every service test runs
//! on, and the PostgreSQL schema each PostgreSQL run gets.
//!
//! The PostgreSQL runs need the server at `BELTRAMI_TEST_POSTGRES` (default:
//! the local one, database `test`). Where it does not answer, each of them
//! says so in one line on stderr, naming the variable, and passes without
//! running; with `BELTRAMI_REQUIRE_POSTGRES=1` (as CI sets) it fails instead.

use std::io::Write;
use std::sync::OnceLock;
use std::time::Duration;

use sqlx::Connection;

/// Where a test's service keeps its jobs: every service test runs on both.
#[derive(Clone, Copy, Debug)]
pub enum Store {
    /// The embedded default, in the data folder.
    Sqlite,
    /// A schema of its own on the PostgreSQL server at
    /// `BELTRAMI_TEST_POSTGRES` (default: the local one, database `test`).
    Postgres,
}

/// The server the PostgreSQL runs use.
const SERVER_VARIABLE: &str = "BELTRAMI_TEST_POSTGRES";
/// Set to `1` where a missing server must fail the PostgreSQL runs (CI).
const REQUIRE_VARIABLE: &str = "BELTRAMI_REQUIRE_POSTGRES";
/// How long a connection to the test server may take before it counts as
/// not answering.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

pub fn postgres_server() -> String {
    std::env::var(SERVER_VARIABLE)
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string())
}

/// The server's URL with any password replaced by `***`, for messages.
fn shown_server() -> String {
    let url = postgres_server();
    let Some((scheme, rest)) = url.split_once("://") else {
        return url;
    };
    match rest.split_once('@') {
        Some((user, host)) if user.contains(':') => {
            let name = user.split(':').next().unwrap_or_default();
            format!("{scheme}://{name}:***@{host}")
        }
        _ => url,
    }
}

/// Whether the PostgreSQL run `test` (its full name) may go ahead: the test
/// server answers. When it does not, writes one line on stderr naming
/// `BELTRAMI_TEST_POSTGRES` and returns false, or panics with that line when
/// `BELTRAMI_REQUIRE_POSTGRES=1`. The server is asked once a test binary.
pub fn postgres_reachable(test: &str) -> bool {
    static PROBE: OnceLock<Result<(), String>> = OnceLock::new();
    let Err(error) = PROBE.get_or_init(|| postgres_execute(vec!["SELECT 1".to_string()])) else {
        return true;
    };
    let line = format!(
        "{test}: no PostgreSQL server answers at {SERVER_VARIABLE}={} ({error})",
        shown_server()
    );
    if std::env::var(REQUIRE_VARIABLE).is_ok_and(|v| v == "1") {
        panic!("{line}, and {REQUIRE_VARIABLE}=1 requires one");
    }
    // Straight to the process's stderr in one write, past the test harness's
    // capture, so that the line shows whole in `cargo test`'s output.
    let line = format!("skipped {line}; set {SERVER_VARIABLE} to a server to run it\n");
    let _ = std::io::stderr().write_all(line.as_bytes());
    false
}

/// Runs SQL statements on the PostgreSQL test server, from a thread with a
/// runtime of its own (so that sync tests and async ones alike can call it).
fn postgres_execute(statements: Vec<String>) -> Result<(), String> {
    std::thread::spawn(move || {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| e.to_string())?;
        runtime.block_on(async {
            let connect = sqlx::PgConnection::connect(&postgres_server());
            let mut connection = tokio::time::timeout(CONNECT_TIMEOUT, connect)
                .await
                .map_err(|_| format!("no connection within {CONNECT_TIMEOUT:?}"))?
                .map_err(|e| e.to_string())?;
            for sql in &statements {
                sqlx::query(sql)
                    .execute(&mut connection)
                    .await
                    .map_err(|e| e.to_string())?;
            }
            connection.close().await.map_err(|e| e.to_string())
        })
    })
    .join()
    .map_err(|_| "the PostgreSQL thread panicked".to_string())?
}

/// The store of one test's services: `store_url()` is what to give
/// `--store` (none: the default SQLite store in the data folder). A
/// PostgreSQL schema made for the test is dropped with it.
pub struct Backing {
    schema: Option<String>,
}

impl Backing {
    pub fn new(store: Store) -> Backing {
        let schema = match store {
            Store::Sqlite => None,
            Store::Postgres => {
                let name = format!("t_{}", uuid::Uuid::new_v4().simple());
                postgres_execute(vec![format!("CREATE SCHEMA {name}")]).unwrap_or_else(|e| {
                    panic!(
                        "the PostgreSQL runs need a server: set {SERVER_VARIABLE} \
                         (now '{}'): {e}",
                        shown_server()
                    )
                });
                Some(name)
            }
        };
        Backing { schema }
    }

    pub fn store_url(&self) -> Option<String> {
        let schema = self.schema.as_ref()?;
        let url = postgres_server();
        let sep = if url.contains('?') { '&' } else { '?' };
        Some(format!("{url}{sep}options=-c%20search_path%3D{schema}"))
    }
}

impl Drop for Backing {
    fn drop(&mut self) {
        if let Some(schema) = &self.schema {
            let _ = postgres_execute(vec![
                "SET lock_timeout = '10s'".to_string(),
                format!("DROP SCHEMA IF EXISTS {schema} CASCADE"),
            ]);
        }
    }
}
