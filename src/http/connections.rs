//! Accepting connections: HTTP/1.1 and HTTP/2 on one listener, with
//! deadlines against clients that hold a connection without using it, a cap
//! on open connections with a reserve for the health checks, and a graceful
//! shutdown (no new connections; those open finish their requests).
//!
//! `axum::serve` sets no deadline: a client that opens a connection and
//! sends its headers one byte at a time, or only the HTTP/2 preface, holds it
//! forever, and enough of them use up the process's file descriptors. Here:
//! - hyper's `header_read_timeout` closes an HTTP/1 connection whose
//!   request headers are late (the body's deadline is the handlers', see
//!   [`super::jobs`]);
//! - a connection with no request in flight is closed after the header
//!   deadline if it has not sent a request yet (the handshake, on HTTP/2),
//!   and after the idle deadline otherwise (`activity`);
//! - HTTP/2 keep-alive pings close a connection whose peer stopped
//!   answering, even while it has a stream open;
//! - at most `max_connections` are served; past that, a small reserve of
//!   connections still answers `/healthz` and `/readyz` (every other route
//!   503 with `Retry-After`), one request each, the oldest of them closed
//!   when a new one needs its place.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::Router;
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto;
use hyper_util::service::TowerToHyperService;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Semaphore, mpsc};
use tokio_util::sync::CancellationToken;
use tracing::{debug, warn};

use super::activity::{Activity, Tracked};

/// How long a shutdown waits for open connections to finish their requests.
pub const DRAIN: Duration = Duration::from_secs(10);

/// How long a connection of the reserve may stay open after its request.
const RESERVE_LINGER: Duration = Duration::from_millis(200);

/// How long a connection being closed for idleness may take to say goodbye
/// (HTTP/2 GOAWAY, buffered bytes) before it is dropped.
const CLOSE_GRACE: Duration = Duration::from_secs(1);

/// The deadlines and the cap of [`serve`].
#[derive(Clone, Copy, Debug)]
pub struct ConnectionLimits {
    /// Until a connection's first request (its headers, on HTTP/1).
    pub header_timeout: Duration,
    /// With no request in flight, after the first.
    pub idle_timeout: Duration,
    /// Connections served at once (the reserve comes on top).
    pub max_connections: usize,
}

impl ConnectionLimits {
    /// Connections over the cap that still answer health checks.
    fn reserve(&self) -> usize {
        (self.max_connections / 16).clamp(4, 64)
    }
}

/// The default cap on open connections: three quarters of the process's
/// file-descriptor limit (`RLIMIT_NOFILE`), the rest kept for the store,
/// files and the reserve.
pub fn default_max_connections() -> usize {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the struct it is given
    let known = unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut limit) } == 0;
    let fds = if !known || limit.rlim_cur == libc::RLIM_INFINITY {
        1 << 20
    } else {
        usize::try_from(limit.rlim_cur).unwrap_or(1 << 20)
    };
    (fds / 4 * 3).max(1)
}

/// The connections of the reserve, oldest first, each with what closes it.
#[derive(Default)]
struct Reserve {
    open: Mutex<VecDeque<(u64, CancellationToken)>>,
}

impl Reserve {
    /// Makes room for connection `id` (closing the oldest if `capacity` are
    /// open) and returns what closes it.
    fn admit(&self, id: u64, capacity: usize) -> CancellationToken {
        let mut open = self.open.lock().expect("reserve lock");
        while open.len() >= capacity {
            if let Some((_, evicted)) = open.pop_front() {
                evicted.cancel();
            }
        }
        let token = CancellationToken::new();
        open.push_back((id, token.clone()));
        token
    }

    fn leave(&self, id: u64) {
        self.open
            .lock()
            .expect("reserve lock")
            .retain(|(i, _)| *i != id);
    }
}

/// Serves `app` on `listener` until `shutdown` is cancelled, then waits up to
/// [`DRAIN`] for the open connections.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: ConnectionLimits,
    shutdown: CancellationToken,
) -> std::io::Result<()> {
    let builder = builder(&limits, true);
    let reserve_builder = builder_for_reserve(&limits);
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let reserve = Arc::new(Reserve::default());
    // every connection task holds a sender: once all are gone, all ended
    let (open_tx, mut all_closed) = mpsc::channel::<()>(1);
    let mut next_id = 0u64;
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // out of file descriptors, or a connection reset before
                    // it was accepted: wait a little, do not spin
                    warn!(error = %e, "cannot accept a connection");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = shutdown.cancelled() => break,
        };
        next_id += 1;
        let id = next_id;
        let open = open_tx.clone();
        let shutdown = shutdown.clone();
        let slot = slots.clone().try_acquire_owned().ok();
        let conn = Conn {
            stream,
            app: app.clone(),
            over_cap: slot.is_none(),
            first: limits.header_timeout,
            idle: if slot.is_some() {
                limits.idle_timeout
            } else {
                RESERVE_LINGER
            },
        };
        match slot {
            Some(slot) => {
                let builder = builder.clone();
                tokio::spawn(async move {
                    conn.run(&builder, shutdown, slot).await;
                    drop(open);
                    debug!(%peer, "connection closed");
                });
            }
            None => {
                let evicted = reserve.admit(id, limits.reserve());
                let (builder, reserve) = (reserve_builder.clone(), reserve.clone());
                debug!(%peer, "connection over the cap: health checks only");
                tokio::spawn(async move {
                    tokio::select! {
                        _ = conn.run(&builder, shutdown, ()) => {}
                        _ = evicted.cancelled() => {}
                    }
                    reserve.leave(id);
                    drop(open);
                });
            }
        }
    }
    drop(listener);
    drop(open_tx);
    if tokio::time::timeout(DRAIN, all_closed.recv())
        .await
        .is_err()
    {
        warn!("connections still open after {DRAIN:?} are dropped");
    }
    Ok(())
}

/// hyper's settings for the connections within the cap.
fn builder(limits: &ConnectionLimits, keep_alive: bool) -> auto::Builder<TokioExecutor> {
    let mut builder = auto::Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .keep_alive(keep_alive)
        .header_read_timeout(limits.header_timeout);
    builder
        .http2()
        .timer(TokioTimer::new())
        .keep_alive_interval(limits.header_timeout)
        .keep_alive_timeout(limits.header_timeout);
    builder
}

/// hyper's settings for the reserve: one request a connection.
fn builder_for_reserve(limits: &ConnectionLimits) -> auto::Builder<TokioExecutor> {
    let mut builder = self::builder(limits, false);
    builder.http2().max_concurrent_streams(1);
    builder
}

/// Why a connection stops being served.
enum Stop<E> {
    Ended(Result<(), E>),
    Idle,
    Shutdown,
}

/// One accepted connection and its deadlines.
struct Conn {
    stream: TcpStream,
    app: Router,
    over_cap: bool,
    first: Duration,
    idle: Duration,
}

impl Conn {
    /// Serves the connection until it ends, its deadline passes or
    /// `shutdown` (then its requests in flight finish first); `slot` is held
    /// until then.
    async fn run<T>(
        self,
        builder: &auto::Builder<TokioExecutor>,
        shutdown: CancellationToken,
        slot: T,
    ) {
        let activity = Arc::new(Activity::default());
        let service = TowerToHyperService::new(Tracked {
            app: self.app,
            activity: activity.clone(),
            over_cap: self.over_cap,
        });
        let conn = builder.serve_connection_with_upgrades(TokioIo::new(self.stream), service);
        tokio::pin!(conn);
        let stop = tokio::select! {
            ended = conn.as_mut() => Stop::Ended(ended),
            _ = activity.idle_expired(self.first, self.idle) => Stop::Idle,
            _ = shutdown.cancelled() => Stop::Shutdown,
        };
        let ended = match stop {
            Stop::Ended(ended) => ended,
            Stop::Idle => {
                conn.as_mut().graceful_shutdown();
                tokio::time::timeout(CLOSE_GRACE, conn.as_mut())
                    .await
                    .unwrap_or(Ok(()))
            }
            Stop::Shutdown => {
                conn.as_mut().graceful_shutdown();
                conn.as_mut().await
            }
        };
        if let Err(e) = ended {
            debug!(error = %e, "connection ended with an error");
        }
        drop(slot);
    }
}
