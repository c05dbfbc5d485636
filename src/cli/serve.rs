//! `beltrami serve`: the HTTP service with its workers.

use super::CliError;
use crate::config::{LogFormat, Role, ServeConfig};
use crate::http;

/// Sets up logging: `RUST_LOG` filters (default `info`), plain or JSON lines.
pub fn init_logging(format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Plain => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
    };
}

/// Completes on SIGTERM or Ctrl-C.
async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = term => {}
    }
    tracing::info!("shutting down: no new requests; running jobs go back to the queue");
}

pub fn run_serve(config: &ServeConfig) -> Result<(), CliError> {
    init_logging(config.log_format);
    if config.queue_capacity == 0 {
        return Err(CliError::input("--queue-capacity must be at least 1"));
    }
    if let Some(why) = config.refuse_open_api() {
        return Err(CliError::input(why));
    }
    if config.max_queued_per_tenant == 0 {
        return Err(CliError::input(
            "--max-queued-per-tenant must be at least 1",
        ));
    }
    if let Some(path) = &config.tokens {
        // a bad tokens file is the caller's fault: exit 2 with its line
        http::auth::Tokens::load(path).map_err(|e| CliError::input(e.to_string()))?;
    }
    if config.workers == Some(0) && !config.shared_store() {
        return Err(CliError::input(
            "--workers 0 (an API-only node) needs a shared store, --store postgres://…, \
             whose other processes run the jobs",
        ));
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Failure(format!("cannot start the runtime: {e}")))?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(config.addr)
            .await
            .map_err(|e| CliError::Failure(format!("cannot listen on {}: {e}", config.addr)))?;
        http::launch_with_tcp_listener(config.clone(), listener, shutdown_signal())
            .await
            .map_err(|e| CliError::Failure(e.to_string()))
    })
}

/// `beltrami worker`: the workers of `serve` without its API, for a store
/// that other processes share.
pub fn run_worker(mut config: ServeConfig) -> Result<(), CliError> {
    if !config.shared_store() {
        return Err(CliError::input(
            "beltrami worker needs a shared store: --store postgres://… (or BELTRAMI_STORE)",
        ));
    }
    if config.workers == Some(0) {
        return Err(CliError::input(
            "--workers must be at least 1 for beltrami worker",
        ));
    }
    config.role = Role::Worker;
    run_serve(&config)
}
