//! Settings of the service, from flags or `BELTRAMI_*` environment variables.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::{Args, ValueEnum};

/// How logs are written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    #[default]
    Plain,
    /// One JSON object per line.
    Json,
}

/// Bounds on what one request may ask for. Each flag's default is the
/// field's in [`Limits::DEFAULT`] (a test holds the README's table of flags
/// to them).
#[derive(Clone, Debug, Args)]
pub struct Limits {
    /// Largest request body in bytes.
    #[arg(long, env = "BELTRAMI_MAX_BODY_BYTES", default_value_t = Limits::DEFAULT.max_body_bytes)]
    pub max_body_bytes: usize,
    /// Most nodes in one mesh.
    #[arg(long, env = "BELTRAMI_MAX_NODES", default_value_t = Limits::DEFAULT.max_nodes)]
    pub max_nodes: usize,
    /// Most cells in one mesh.
    #[arg(long, env = "BELTRAMI_MAX_CELLS", default_value_t = Limits::DEFAULT.max_cells)]
    pub max_cells: usize,
    /// Most Picard iterations one job may ask for.
    #[arg(long, env = "BELTRAMI_MAX_ITERATIONS", default_value_t = Limits::DEFAULT.max_iterations)]
    pub max_iterations: usize,
    /// Seconds a job may run (each attempt); then it fails with `timeout`
    /// and its worker moves on.
    #[arg(long, env = "BELTRAMI_JOB_TIMEOUT", default_value_t = Limits::DEFAULT.job_timeout, value_parser = clap::value_parser!(u64).range(1..))]
    pub job_timeout: u64,
    /// Seconds a client has to send a request's headers.
    #[arg(long, env = "BELTRAMI_HEADER_TIMEOUT", default_value_t = Limits::DEFAULT.header_timeout, value_parser = clap::value_parser!(u64).range(1..))]
    pub header_timeout: u64,
    /// Seconds a connection may stay open with no request in flight, after
    /// its first (before it, `--header-timeout` applies).
    #[arg(long, env = "BELTRAMI_IDLE_TIMEOUT", default_value_t = Limits::DEFAULT.idle_timeout, value_parser = clap::value_parser!(u64).range(1..))]
    pub idle_timeout: u64,
    /// Seconds a client has to send a request's body, in full.
    #[arg(long, env = "BELTRAMI_BODY_TIMEOUT", default_value_t = Limits::DEFAULT.body_timeout, value_parser = clap::value_parser!(u64).range(1..))]
    pub body_timeout: u64,
}

impl Limits {
    /// The flags' defaults. At most as many cells as the triangles of a mesh
    /// of `max_nodes` nodes.
    pub const DEFAULT: Limits = Limits {
        max_body_bytes: 256 * 1024 * 1024,
        max_nodes: 2_000_000,
        max_cells: 4_000_000,
        max_iterations: 10_000,
        job_timeout: 3600,
        header_timeout: 10,
        idle_timeout: 60,
        body_timeout: 120,
    };
}

impl Default for Limits {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What a process does.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Role {
    /// The API and (unless `--workers 0`) job workers: `beltrami serve`.
    #[default]
    Service,
    /// Job workers only, on a shared store, with `/healthz`, `/readyz` and
    /// `/metrics` on `--addr`: `beltrami worker`.
    Worker,
}

/// `beltrami serve` settings. The flags' defaults are the `DEFAULT_*`
/// constants and [`Limits::DEFAULT`].
#[derive(Clone, Debug, Args)]
pub struct ServeConfig {
    /// Address to listen on.
    #[arg(long, env = "BELTRAMI_ADDR", default_value = ServeConfig::DEFAULT_ADDR)]
    pub addr: SocketAddr,
    /// Folder of the embedded store.
    #[arg(long, env = "BELTRAMI_DATA", default_value = ServeConfig::DEFAULT_DATA)]
    pub data: PathBuf,
    /// Job store URL; default: sqlite://DATA/jobs.db.
    #[arg(long, env = "BELTRAMI_STORE")]
    pub store: Option<String>,
    /// Worker tasks running jobs (default: one per core).
    #[arg(long, env = "BELTRAMI_WORKERS")]
    pub workers: Option<usize>,
    /// Threads each solve may use (default: cores / workers, at least 1).
    #[arg(long, env = "BELTRAMI_SOLVER_THREADS")]
    pub solver_threads: Option<usize>,
    /// Queued jobs at most; more submissions get 503 with Retry-After.
    #[arg(long, env = "BELTRAMI_QUEUE_CAPACITY", default_value_t = ServeConfig::DEFAULT_QUEUE_CAPACITY)]
    pub queue_capacity: usize,
    /// Queued jobs at most per tenant; more get 429 with Retry-After.
    #[arg(long, env = "BELTRAMI_MAX_QUEUED_PER_TENANT", default_value_t = ServeConfig::DEFAULT_MAX_QUEUED_PER_TENANT)]
    pub max_queued_per_tenant: usize,
    /// Tokens file: one `tenant:sha256-hex-of-token` a line. Every `/v1`
    /// route then needs `Authorization: Bearer <token>`.
    #[arg(long, env = "BELTRAMI_TOKENS")]
    pub tokens: Option<PathBuf>,
    /// Serve without tokens on a non-loopback address (everyone is the
    /// `anonymous` tenant). Without it, such an address needs --tokens.
    #[arg(long, env = "BELTRAMI_INSECURE_NO_AUTH")]
    pub insecure_no_auth: bool,
    /// Serve `/metrics` on this address (open) instead of the API's.
    #[arg(long, env = "BELTRAMI_METRICS_ADDR")]
    pub metrics_addr: Option<SocketAddr>,
    /// Seconds a running job's lease lasts; its worker renews it every third
    /// of that, and a job whose lease runs out goes back to the queue.
    #[arg(long, env = "BELTRAMI_LEASE_SECONDS", default_value_t = ServeConfig::DEFAULT_LEASE_SECONDS, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    pub lease_seconds: u64,
    /// Claims a job gets before an expired lease fails it instead of
    /// queueing it again.
    #[arg(long, env = "BELTRAMI_MAX_ATTEMPTS", default_value_t = ServeConfig::DEFAULT_MAX_ATTEMPTS, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_attempts: u32,
    /// Open connections at most (default: three quarters of the process's
    /// file-descriptor limit); past it, a few more answer only `/healthz`
    /// and `/readyz`, every other route 503 with Retry-After.
    #[arg(long, env = "BELTRAMI_MAX_CONNECTIONS", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_connections: Option<u64>,
    #[command(flatten)]
    pub limits: Limits,
    /// Log format.
    #[arg(long, env = "BELTRAMI_LOG_FORMAT", value_enum, default_value_t)]
    pub log_format: LogFormat,
    /// Set by the subcommand, not a flag.
    #[arg(skip)]
    pub role: Role,
}

impl ServeConfig {
    /// Loopback: a service started without tokens serves no other host.
    pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";
    /// The embedded store's folder, beside where the service starts.
    pub const DEFAULT_DATA: &str = "./beltrami-data";
    pub const DEFAULT_QUEUE_CAPACITY: usize = 1000;
    /// A tenth of the queue: one tenant cannot fill it alone.
    pub const DEFAULT_MAX_QUEUED_PER_TENANT: usize = 100;
    /// Seconds.
    pub const DEFAULT_LEASE_SECONDS: u64 = 30;
    pub const DEFAULT_MAX_ATTEMPTS: u32 = 3;

    /// Settings for tests and embedding: a data folder, defaults otherwise.
    pub fn with_data(data: PathBuf) -> Self {
        Self {
            addr: "127.0.0.1:0".parse().expect("valid address"),
            data,
            store: None,
            workers: None,
            solver_threads: None,
            queue_capacity: Self::DEFAULT_QUEUE_CAPACITY,
            max_queued_per_tenant: Self::DEFAULT_MAX_QUEUED_PER_TENANT,
            tokens: None,
            insecure_no_auth: false,
            metrics_addr: None,
            lease_seconds: Self::DEFAULT_LEASE_SECONDS,
            max_attempts: Self::DEFAULT_MAX_ATTEMPTS,
            max_connections: None,
            limits: Limits::default(),
            log_format: LogFormat::default(),
            role: Role::default(),
        }
    }

    /// The store is one that several processes may share (PostgreSQL).
    pub fn shared_store(&self) -> bool {
        self.store
            .as_deref()
            .is_some_and(|u| u.starts_with("postgres://") || u.starts_with("postgresql://"))
    }

    pub fn cores() -> usize {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }

    pub fn worker_count(&self) -> usize {
        self.workers.unwrap_or_else(Self::cores)
    }

    pub fn threads_per_solve(&self) -> usize {
        self.solver_threads
            .unwrap_or_else(|| (Self::cores() / self.worker_count().max(1)).max(1))
    }

    /// The queue bounds: in all, and per tenant.
    pub fn queue_limits(&self) -> crate::jobs::QueueLimits {
        crate::jobs::QueueLimits {
            capacity: self.queue_capacity,
            per_tenant: self.max_queued_per_tenant,
        }
    }

    /// Why this configuration must not start, if it must not: an API on an
    /// address other hosts reach, with no tokens and no explicit
    /// `--insecure-no-auth`.
    pub fn refuse_open_api(&self) -> Option<String> {
        let exposed = !self.addr.ip().is_loopback();
        (self.role == Role::Service && exposed && self.tokens.is_none() && !self.insecure_no_auth)
            .then(|| {
                format!(
                    "refusing to serve the API on {} without authentication: give --tokens FILE \
                     (or --insecure-no-auth to serve every client as one anonymous tenant)",
                    self.addr
                )
            })
    }

    pub fn lease(&self) -> std::time::Duration {
        std::time::Duration::from_secs(self.lease_seconds)
    }

    /// The deadlines and the cap of the server's connections.
    pub fn connection_limits(&self) -> crate::http::connections::ConnectionLimits {
        crate::http::connections::ConnectionLimits {
            header_timeout: std::time::Duration::from_secs(self.limits.header_timeout),
            idle_timeout: std::time::Duration::from_secs(self.limits.idle_timeout),
            max_connections: self
                .max_connections
                .map_or_else(crate::http::connections::default_max_connections, |n| {
                    usize::try_from(n).unwrap_or(usize::MAX)
                }),
        }
    }

    /// The store URL: `--store`, or the SQLite file in the data folder.
    pub fn store_url(&self) -> String {
        self.store
            .clone()
            .unwrap_or_else(|| format!("sqlite://{}", self.data.join("jobs.db").display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The README's table of `beltrami serve`'s flags names every flag, its
    /// environment variable and its default as the flags have them.
    #[test]
    fn the_readme_table_has_the_defaults_of_the_flags() {
        let readme = include_str!("../README.md");
        let table: Vec<[String; 3]> = readme
            .lines()
            .skip_while(|l| !l.starts_with("| flag | environment | default |"))
            .skip(2)
            .take_while(|l| l.starts_with("| `--"))
            .map(|l| {
                let cells: Vec<&str> = l.split('|').map(str::trim).collect();
                let text = |c: &str| c.trim_matches('`').to_string();
                [text(cells[1]), text(cells[2]), text(cells[3])]
            })
            .collect();
        let command = ServeConfig::augment_args(clap::Command::new("serve"));
        let flags: Vec<_> = command
            .get_arguments()
            .filter(|a| a.get_long().is_some())
            .collect();
        assert_eq!(table.len(), flags.len(), "{table:?}");
        for flag in flags {
            let long = format!("--{}", flag.get_long().unwrap());
            let row = table
                .iter()
                .find(|r| r[0] == long)
                .unwrap_or_else(|| panic!("{long} is not in the README's table"));
            let env = flag.get_env().unwrap().to_string_lossy();
            assert_eq!(row[1], env, "{long}");
            // the default's number or word, before any note in parentheses
            let stated = row[2].split(" (").next().unwrap().trim_matches('`');
            if flag.get_action().takes_values()
                && let [default] = flag.get_default_values()
            {
                assert_eq!(stated, default.to_string_lossy(), "{long}");
            }
        }
    }
}
