//! What the integration tests share: the job stores every service test runs
//! on, and the PostgreSQL schema each PostgreSQL run gets.

/// Where a test's service keeps its jobs: every service test runs on both.
#[derive(Clone, Copy, Debug)]
pub enum Store {
    /// The embedded default, in the data folder.
    Sqlite,
    /// A schema of its own on the PostgreSQL server at
    /// `BELTRAMI_TEST_POSTGRES` (default: the local one, database `test`).
    Postgres,
}

pub fn postgres_server() -> String {
    std::env::var("BELTRAMI_TEST_POSTGRES")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string())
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
            let pool = sqlx::PgPool::connect(&postgres_server())
                .await
                .map_err(|e| e.to_string())?;
            for sql in &statements {
                sqlx::query(sql)
                    .execute(&pool)
                    .await
                    .map_err(|e| e.to_string())?;
            }
            pool.close().await;
            Ok(())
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
                        "the PostgreSQL runs need a server: set BELTRAMI_TEST_POSTGRES \
                         (now '{}'): {e}",
                        postgres_server()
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
