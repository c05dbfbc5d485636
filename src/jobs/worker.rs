//! Worker tasks: claim jobs from the store and run the solver on them.
//!
//! The solver runs on the blocking thread pool (`spawn_blocking`), never on
//! the async runtime, so the API stays responsive while every core computes.
//! Progress goes from the solver's callback through a `watch` channel (only
//! the latest value is kept) and is written to the store at most every
//! [`PROGRESS_INTERVAL`]. Cancellation reaches the solver through a flag its
//! callback reads after every iteration: set at once by a `DELETE` on this
//! node ([`Running`]), or by the store's cancel-requested mark at the next
//! progress write. On shutdown running solves are stopped and their jobs
//! handed back to the queue; a solve is deterministic, so the re-run gives
//! the same result.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::{Notify, watch};
use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;
use tracing::{Instrument, info, warn};

use super::spec::JobSpec;
use super::store::{JobError, JobRecord, JobStore, StoreError};
use crate::formats::json;
use crate::solver::{self, Control, IterationInfo, Parallelism, SolveError};

/// How often a running job's progress is written to the store.
pub const PROGRESS_INTERVAL: Duration = Duration::from_millis(200);
/// How long an idle worker waits before asking the store again (a
/// submission on this node wakes it at once).
pub const IDLE_POLL: Duration = Duration::from_secs(1);

/// Cancellation flags of the jobs running on this node, by job id.
#[derive(Clone, Default)]
pub struct Running(Arc<Mutex<HashMap<String, Arc<AtomicBool>>>>);

impl Running {
    /// Asks the local solve of job `id` to stop; false if it does not run here.
    pub fn cancel(&self, id: &str) -> bool {
        match self.0.lock().expect("lock").get(id) {
            Some(flag) => {
                flag.store(true, Ordering::SeqCst);
                true
            }
            None => false,
        }
    }

    fn insert(&self, id: &str) -> Arc<AtomicBool> {
        let flag = Arc::new(AtomicBool::new(false));
        self.0
            .lock()
            .expect("lock")
            .insert(id.to_string(), flag.clone());
        flag
    }

    fn remove(&self, id: &str) {
        self.0.lock().expect("lock").remove(id);
    }
}

/// Observes finished jobs (for metrics).
pub trait JobObserver: Send + Sync + 'static {
    fn finished(&self, status: &'static str, seconds: f64);
}

/// Everything a worker needs.
#[derive(Clone)]
pub struct WorkerContext {
    pub store: Arc<dyn JobStore>,
    pub wake: Arc<Notify>,
    pub shutdown: CancellationToken,
    pub running: Running,
    pub threads_per_solve: usize,
    pub observer: Arc<dyn JobObserver>,
    /// How long a claim lasts unless renewed; renewed every third of it.
    pub lease: Duration,
    /// How long one attempt at a job may run; then it fails with
    /// [`TIMEOUT`] and the worker takes the next job.
    pub job_timeout: Duration,
}

/// The error kind of a job that ran longer than the job time limit.
pub const TIMEOUT: &str = "timeout";

/// Starts the task that takes back jobs whose lease has expired (their worker,
/// on this node or another sharing the store, died or lost the store): every
/// tenth of a lease (at least every second, at most ten times a second) it
/// queues them again, or fails those that have had `max_attempts` claims, and
/// wakes this node's idle workers. A dead worker's job is thus running again
/// at most a lease and a tenth after its last heartbeat.
pub fn spawn_lease_reaper(ctx: &WorkerContext, max_attempts: u32) -> JoinHandle<()> {
    let ctx = ctx.clone();
    tokio::spawn(async move {
        let period = (ctx.lease / 10).clamp(Duration::from_millis(100), Duration::from_secs(1));
        loop {
            tokio::select! {
                _ = tokio::time::sleep(period) => {}
                _ = ctx.shutdown.cancelled() => return,
            }
            match ctx.store.requeue_expired(max_attempts).await {
                Ok(expired) if expired.requeued + expired.failed > 0 => {
                    info!(
                        requeued = expired.requeued,
                        failed = expired.failed,
                        "jobs whose lease expired were taken back"
                    );
                    ctx.wake.notify_waiters();
                }
                Ok(_) => {}
                Err(e) => warn!(error = %e, "cannot take back expired leases"),
            }
        }
    })
}

/// Starts `n` worker tasks.
pub fn spawn_workers(ctx: &WorkerContext, n: usize) -> Vec<JoinHandle<()>> {
    // Unique across processes and machines sharing a store (process ids are
    // not: every container's first process is 1).
    let node = uuid::Uuid::new_v4().simple().to_string();
    (0..n)
        .map(|k| {
            let ctx = ctx.clone();
            let name = format!("{}-worker-{k}", &node[..12]);
            tokio::spawn(async move { worker_loop(ctx, name).await })
        })
        .collect()
}

async fn worker_loop(ctx: WorkerContext, name: String) {
    while !ctx.shutdown.is_cancelled() {
        match ctx.store.claim(&name, ctx.lease).await {
            Ok(Some((job, input))) => {
                let span = tracing::info_span!("job", id = %job.id, attempt = job.attempts);
                run_job(&ctx, &name, job, input).instrument(span).await;
            }
            Ok(None) => {
                tokio::select! {
                    _ = ctx.wake.notified() => {}
                    _ = tokio::time::sleep(IDLE_POLL) => {}
                    _ = ctx.shutdown.cancelled() => {}
                }
            }
            Err(e) => {
                warn!(worker = %name, error = %e, "cannot claim a job");
                tokio::select! {
                    _ = tokio::time::sleep(IDLE_POLL) => {}
                    _ = ctx.shutdown.cancelled() => {}
                }
            }
        }
    }
}

/// Logs the error of a store write that ends a job. The job then stays as
/// the store has it: running, until its lease runs out and it goes back to
/// the queue (or fails after its attempts).
fn logged(written: Result<bool, StoreError>, what: &str) {
    if let Err(e) = written {
        warn!(error = %e, "cannot {what} in the store");
    }
}

fn job_error(kind: &str, message: impl ToString) -> JobError {
    JobError {
        kind: kind.to_string(),
        message: message.to_string(),
    }
}

/// How a solve ended.
enum Outcome {
    /// The adapted mesh and the report, encoded for the store.
    Solved { result: Vec<u8>, report: Vec<u8> },
    /// The solve stopped at its cancel flag, which a cancellation, the
    /// shutdown or the job's time limit set.
    Stopped,
    /// The job cannot be done, for this reason.
    Failed(JobError),
}

fn solve(
    spec: JobSpec,
    input: Vec<u8>,
    threads: usize,
    cancel: Arc<AtomicBool>,
    progress: watch::Sender<Option<IterationInfo>>,
) -> Outcome {
    let surface = match spec.surface.build() {
        Ok(surface) => surface,
        Err(e) => return Outcome::Failed(job_error("invalid_input", e)),
    };
    let mesh = match json::decode(&input) {
        Ok(mesh) => mesh,
        Err(e) => return Outcome::Failed(job_error("invalid_input", e)),
    };
    drop(input);
    let parallelism = if threads <= 1 {
        Parallelism::Sequential
    } else {
        Parallelism::Threads(threads)
    };
    let mut observer = |info: &IterationInfo| {
        // JSON has no NaN: an iterate whose quality is not finite is not reported
        if info.displacement.is_finite()
            && info.mean_deviation_deg.is_finite()
            && info.best_mean_deviation_deg.is_finite()
        {
            progress.send_replace(Some(*info));
        }
        if cancel.load(Ordering::SeqCst) {
            Control::Cancel
        } else {
            Control::Continue
        }
    };
    match solver::adapt_owned(
        mesh,
        surface.as_ref(),
        &spec.params,
        parallelism,
        solver::LinearSolver::Auto,
        &mut observer,
    ) {
        Ok(adapted) => Outcome::Solved {
            result: json::encode(&adapted.mesh, surface.as_ref()),
            report: serde_json::to_vec(&adapted.report).expect("serialisable"),
        },
        Err(SolveError::Cancelled { .. }) => Outcome::Stopped,
        Err(
            e @ (SolveError::Param { .. }
            | SolveError::Mesh(_)
            | SolveError::Assembly(_)
            | SolveError::Linear(_)
            | SolveError::SurfaceNotFinite { .. }),
        ) => Outcome::Failed(job_error("invalid_input", e)),
        Err(e) => Outcome::Failed(job_error("solver", e)),
    }
}

async fn run_job(ctx: &WorkerContext, worker: &str, job: JobRecord, input: Vec<u8>) {
    let started = Instant::now();
    let id = job.id.clone();
    let spec: JobSpec = match serde_json::from_value(job.spec.clone()) {
        Ok(s) => s,
        Err(e) => {
            let error = job_error("internal", format!("unreadable job spec: {e}"));
            logged(
                ctx.store.fail(&id, worker, &error).await,
                "record the failure",
            );
            return;
        }
    };
    info!(
        nodes = spec.mesh.nodes,
        cells = spec.mesh.cells,
        "job started"
    );
    let cancel = ctx.running.insert(&id);
    let (tx, mut rx) = watch::channel(None);
    let threads = ctx.threads_per_solve;
    let flag = cancel.clone();
    let mut solve = tokio::task::spawn_blocking(move || solve(spec, input, threads, flag, tx));
    let mut tick = tokio::time::interval(PROGRESS_INTERVAL);
    let mut user_cancel = false;
    let mut shutting_down = false;
    let mut timed_out = false;
    let deadline = tokio::time::sleep(ctx.job_timeout);
    tokio::pin!(deadline);
    let mut renewed = Instant::now();
    let outcome = loop {
        tokio::select! {
            res = &mut solve => break res,
            _ = tick.tick() => {
                let info = if rx.has_changed().unwrap_or(false) {
                    *rx.borrow_and_update()
                } else {
                    None
                };
                // progress when there is news, else a heartbeat that only
                // renews the lease, every third of it
                if info.is_some() || renewed.elapsed() >= ctx.lease / 3 {
                    match ctx.store.progress(&id, worker, info.as_ref(), ctx.lease).await {
                        Ok(true) => { user_cancel = true; cancel.store(true, Ordering::SeqCst); }
                        Ok(false) => renewed = Instant::now(),
                        Err(e) => warn!(error = %e, "cannot record progress"),
                    }
                }
            }
            _ = ctx.shutdown.cancelled(), if !shutting_down => {
                shutting_down = true;
                cancel.store(true, Ordering::SeqCst);
            }
            _ = &mut deadline, if !timed_out => {
                timed_out = true;
                cancel.store(true, Ordering::SeqCst);
            }
        }
    };
    ctx.running.remove(&id);
    // the last iteration's progress, before the job leaves `running`
    // (the sender is gone once the solve has returned; the value stays)
    let last = *rx.borrow();
    if let Some(info) = last
        && let Err(e) = ctx
            .store
            .progress(&id, worker, Some(&info), ctx.lease)
            .await
    {
        warn!(error = %e, "cannot record progress");
    }
    // a cancel set by DELETE on this node, without the store's flag yet
    let user_cancel =
        user_cancel || (cancel.load(Ordering::SeqCst) && !shutting_down && !timed_out);
    let seconds = started.elapsed().as_secs_f64();
    let status = match outcome {
        Ok(Outcome::Solved { result, report }) => {
            match ctx.store.complete(&id, worker, &result, &report).await {
                Ok(true) => "succeeded",
                Ok(false) => "superseded",
                Err(e) => {
                    warn!(error = %e, "cannot store the result");
                    "store_error"
                }
            }
        }
        Ok(Outcome::Stopped) if timed_out && !user_cancel && !shutting_down => {
            let iteration = last.map_or(0, |i| i.iteration);
            let err = job_error(
                TIMEOUT,
                format!(
                    "the job ran longer than its time limit of {} s (stopped at iteration {iteration})",
                    ctx.job_timeout.as_secs()
                ),
            );
            logged(
                ctx.store.fail(&id, worker, &err).await,
                "record the time-out",
            );
            warn!(seconds, "job timed out");
            "timeout"
        }
        Ok(Outcome::Stopped) if shutting_down && !user_cancel => {
            logged(ctx.store.requeue(&id, worker).await, "hand the job back");
            info!("job handed back to the queue for shutdown");
            "requeued"
        }
        Ok(Outcome::Stopped) => {
            logged(
                ctx.store.finish_cancelled(&id, worker).await,
                "record the cancellation",
            );
            "cancelled"
        }
        Ok(Outcome::Failed(err)) => {
            logged(
                ctx.store.fail(&id, worker, &err).await,
                "record the failure",
            );
            "failed"
        }
        Err(join) => {
            let err = job_error(
                "internal",
                format!("the solver stopped unexpectedly: {join}"),
            );
            logged(
                ctx.store.fail(&id, worker, &err).await,
                "record the failure",
            );
            "failed"
        }
    };
    info!(status, seconds, "job ended");
    ctx.observer.finished(status, seconds);
}
