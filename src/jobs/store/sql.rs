//! The statements both SQL backends run, written once.
//!
//! SQLite and PostgreSQL share the schema and, with `$N` placeholders (sqlx
//! binds SQLite's `$N` by number, as PostgreSQL does) and standard SQL
//! (`CAST`, `CASE`, `TRUE`), the statements of every store method. What
//! differs is how a writer excludes the others, and that is what a backend
//! supplies to [`sql_job_store!`]: the row locks of a claim and a
//! cancellation, and the methods it runs its own way.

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
pub(super) use requeue_set;

/// `impl JobStore` for a SQL backend: the methods whose statements both
/// dialects share, and the backend's own (`own`).
///
/// - `store`, `database`: the store type (with a `pool` field) and its sqlx
///   database;
/// - `claim_lock`: what follows the claim's pick of the oldest queued job;
/// - `row_lock`: what follows the cancellation's read of the job;
/// - `next_seq`: the statement that gives a new job its `seq`;
/// - `announce`: the statement, if any, that tells the other processes
///   sharing the store, at the commit, that a job is queued.
///
/// The store provides `begin_write` (a transaction that may write) and
/// `begin_enqueue` (one in which no other enqueue runs: the queue's capacity
/// check holds until its commit); its module provides `db` (a store error
/// from a database error) and `record` (a job from a row of
/// [`job_columns!`]). The store's types are in scope for `own`.
///
/// [`job_columns!`]: super::rows::job_columns
macro_rules! sql_job_store {
    (
        store: $store:ty,
        database: $database:ty,
        claim_lock: $claim_lock:literal,
        row_lock: $row_lock:literal,
        next_seq: $next_seq:literal,
        announce: $announce:expr,
        own: { $($own:tt)* } $(,)?
    ) => {
        const _: () = {
            use std::time::Duration;

            use $crate::jobs::store::rows::{self, job_columns};
            use $crate::jobs::store::{
                CancelOutcome, Enqueued, Expired, JobError, JobPage, JobRecord, JobStatus, JobStore,
                LEASE_EXPIRED, ListQuery, NewJob, QueueLimits, StoreError,
            };
            use $crate::solver::IterationInfo;

            impl $store {
                /// One blob column of `job_data` (`$1` the job).
                async fn blob(
                    &self,
                    id: &str,
                    sql: &'static str,
                ) -> Result<Option<Vec<u8>>, StoreError> {
                    let row = sqlx::query(sql)
                        .bind(id)
                        .fetch_optional(&self.pool)
                        .await
                        .map_err(db)?;
                    match row {
                        Some(row) => sqlx::Row::try_get::<Option<Vec<u8>>, _>(&row, 0).map_err(db),
                        None => Ok(None),
                    }
                }

                /// Ends `worker`'s running job `id` by `sql` (`$1` now, `$2` the
                /// job, `$3` the worker; `$4`, `$5` the error's kind and message
                /// when there is one): false when it was not `worker`'s running job.
                async fn end_running<'c>(
                    executor: impl sqlx::Executor<'c, Database = $database>,
                    sql: &'static str,
                    id: &str,
                    worker: &str,
                    error: Option<&JobError>,
                ) -> Result<bool, StoreError> {
                    let query = sqlx::query(sql).bind(rows::now_ms()).bind(id).bind(worker);
                    let query = match error {
                        Some(e) => query.bind(&e.kind).bind(&e.message),
                        None => query,
                    };
                    let done = query.execute(executor).await.map_err(db)?;
                    Ok(done.rows_affected() > 0)
                }
            }

            #[async_trait::async_trait]
            impl JobStore for $store {
                async fn enqueue(&self, job: NewJob, limits: QueueLimits)
                    -> Result<Enqueued, StoreError> {
                    let spec = serde_json::to_string(&job.spec).map_err(|e| {
                        StoreError::Backend(format!("cannot encode the job spec: {e}"))
                    })?;
                    let id = uuid::Uuid::new_v4().to_string();
                    let mut tx = self.begin_enqueue().await?;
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
                            let hash = sqlx::Row::try_get(&row, "request_hash").map_err(db)?;
                            return rows::replay(record(&row)?, hash, key);
                        }
                    }
                    let (queued, mine): (i64, i64) = sqlx::query_as(
                        "SELECT COUNT(*), COUNT(CASE WHEN tenant = $1 THEN 1 END) FROM jobs \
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
                    let seq: i64 = sqlx::query_scalar($next_seq)
                        .fetch_one(&mut *tx)
                        .await
                        .map_err(db)?;
                    let (key, hash) = job
                        .idempotency
                        .as_ref()
                        .map(|i| (i.key.as_str(), i.request_hash.as_str()))
                        .unzip();
                    let row = sqlx::query(concat!(
                        "INSERT INTO jobs (id, seq, tenant, status, spec, created_at_ms, \
                         idempotency_key, request_hash) \
                         VALUES ($1, $2, $3, 'queued', $4, $5, $6, $7) RETURNING ",
                        job_columns!()
                    ))
                    .bind(&id)
                    .bind(seq)
                    .bind(&job.tenant)
                    .bind(&spec)
                    .bind(rows::now_ms())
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
                    if let Some(announce) = $announce {
                        sqlx::query(announce)
                            .execute(&mut *tx)
                            .await
                            .map_err(db)?;
                    }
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

                /// Newest first by `seq` (the order in which jobs were enqueued).
                /// The cursor is the `seq` of the last job of the previous page; a
                /// cursor that is not one (not a number) matches no jobs: the page
                /// is empty and has no `next`, rather than an error. A `limit` of
                /// 0 also gives an empty page.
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
                        " FROM jobs WHERE (CAST($1 AS TEXT) IS NULL OR tenant = $1) \
                         AND (CAST($2 AS TEXT) IS NULL OR status = $2) AND seq < $3 \
                         ORDER BY seq DESC LIMIT $4"
                    ))
                    .bind(query.tenant.as_deref())
                    .bind(query.status.map(JobStatus::as_str))
                    .bind(before)
                    .bind(fetch)
                    .fetch_all(&self.pool)
                    .await
                    .map_err(db)?;
                    let jobs = rows
                        .iter()
                        .map(|row| Ok((record(row)?, sqlx::Row::try_get(row, "seq").map_err(db)?)))
                        .collect::<Result<_, StoreError>>()?;
                    Ok(rows::page(jobs, query.limit))
                }

                async fn input(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
                    self.blob(id, "SELECT input FROM job_data WHERE job_id = $1").await
                }

                async fn result(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
                    self.blob(id, "SELECT result FROM job_data WHERE job_id = $1").await
                }

                async fn report(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
                    self.blob(id, "SELECT report FROM job_data WHERE job_id = $1").await
                }

                async fn claim(&self, worker: &str, lease: Duration)
                    -> Result<Option<(JobRecord, Vec<u8>)>, StoreError> {
                    let mut tx = self.begin_write().await?;
                    let now = rows::now_ms();
                    let row = sqlx::query(concat!(
                        "UPDATE jobs SET status = 'running', started_at_ms = $1, \
                         attempts = attempts + 1, worker = $2, cancel_requested = FALSE, \
                         lease_expires_at_ms = $3 \
                         WHERE id = (SELECT id FROM jobs WHERE status = 'queued' \
                         ORDER BY seq LIMIT 1",
                        $claim_lock,
                        ") AND status = 'queued' RETURNING ",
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

                /// Also true when the job is no longer `worker`'s running job (or
                /// is gone), so that its worker stops: nothing it finishes would be
                /// recorded.
                async fn progress(&self, id: &str, worker: &str, progress: Option<&IterationInfo>,
                    lease: Duration) -> Result<bool, StoreError> {
                    let progress = progress
                        .map(serde_json::to_string)
                        .transpose()
                        .map_err(|e| {
                            StoreError::Backend(format!("cannot encode the progress: {e}"))
                        })?;
                    let flag: Option<bool> = sqlx::query_scalar(
                        "UPDATE jobs SET progress = COALESCE($1, progress), \
                         lease_expires_at_ms = $2 \
                         WHERE id = $3 AND status = 'running' AND worker = $4 \
                         RETURNING cancel_requested",
                    )
                    .bind(progress)
                    .bind(rows::lease_end(rows::now_ms(), lease))
                    .bind(id)
                    .bind(worker)
                    .fetch_optional(&self.pool)
                    .await
                    .map_err(db)?;
                    Ok(flag.unwrap_or(true))
                }

                async fn complete(&self, id: &str, worker: &str, result: &[u8], report: &[u8])
                    -> Result<bool, StoreError> {
                    let mut tx = self.begin_write().await?;
                    let sql = "UPDATE jobs SET status = 'succeeded', finished_at_ms = $1, \
                               lease_expires_at_ms = NULL \
                               WHERE id = $2 AND status = 'running' AND worker = $3";
                    if !Self::end_running(&mut *tx, sql, id, worker, None).await? {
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

                async fn fail(&self, id: &str, worker: &str, error: &JobError)
                    -> Result<bool, StoreError> {
                    let sql = "UPDATE jobs SET status = 'failed', finished_at_ms = $1, \
                               error_kind = $4, error_message = $5, lease_expires_at_ms = NULL \
                               WHERE id = $2 AND status = 'running' AND worker = $3";
                    Self::end_running(&self.pool, sql, id, worker, Some(error)).await
                }

                async fn cancel(&self, id: &str) -> Result<CancelOutcome, StoreError> {
                    let mut tx = self.begin_write().await?;
                    let row = sqlx::query(concat!(
                        "SELECT ",
                        job_columns!(),
                        " FROM jobs WHERE id = $1",
                        $row_lock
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
                    let update = match job.status {
                        JobStatus::Queued => sqlx::query(concat!(
                            "UPDATE jobs SET status = 'cancelled', finished_at_ms = $2 \
                             WHERE id = $1 RETURNING ",
                            job_columns!()
                        ))
                        .bind(id)
                        .bind(rows::now_ms()),
                        JobStatus::Running => sqlx::query(concat!(
                            "UPDATE jobs SET cancel_requested = TRUE WHERE id = $1 RETURNING ",
                            job_columns!()
                        ))
                        .bind(id),
                        _ => {
                            tx.rollback().await.map_err(db)?;
                            return Ok(CancelOutcome::Finished(job));
                        }
                    };
                    let row = update.fetch_one(&mut *tx).await.map_err(db)?;
                    let after = record(&row)?;
                    tx.commit().await.map_err(db)?;
                    Ok(match job.status {
                        JobStatus::Queued => CancelOutcome::Cancelled(after),
                        _ => CancelOutcome::Requested(after),
                    })
                }

                async fn finish_cancelled(&self, id: &str, worker: &str)
                    -> Result<bool, StoreError> {
                    let sql = "UPDATE jobs SET status = 'cancelled', finished_at_ms = $1, \
                               lease_expires_at_ms = NULL \
                               WHERE id = $2 AND status = 'running' AND worker = $3";
                    Self::end_running(&self.pool, sql, id, worker, None).await
                }

                /// Back to `queued` (not started, no progress, attempts kept),
                /// unless a cancellation was requested while it ran: then the job
                /// ends `cancelled` rather than running again. True in both cases.
                async fn requeue(&self, id: &str, worker: &str) -> Result<bool, StoreError> {
                    let sql = concat!(
                        "UPDATE jobs SET ",
                        $crate::jobs::store::sql::requeue_set!(),
                        " WHERE id = $2 AND status = 'running' AND worker = $3"
                    );
                    Self::end_running(&self.pool, sql, id, worker, None).await
                }

                async fn requeue_expired(&self, max_attempts: u32) -> Result<Expired, StoreError> {
                    let now = rows::now_ms();
                    let mut tx = self.begin_write().await?;
                    let failed = sqlx::query(
                        "UPDATE jobs SET status = 'failed', finished_at_ms = $1, error_kind = $2, \
                         error_message = 'its worker stopped renewing its lease on each of its ' \
                         || attempts || ' attempts', lease_expires_at_ms = NULL \
                         WHERE status = 'running' AND lease_expires_at_ms < $1 \
                         AND NOT cancel_requested AND attempts >= $3",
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
                         WHERE status = 'running' AND lease_expires_at_ms < $1 \
                         AND NOT cancel_requested",
                    )
                    .bind(now)
                    .execute(&mut *tx)
                    .await
                    .map_err(db)?;
                    sqlx::query(
                        "UPDATE jobs SET status = 'cancelled', finished_at_ms = $1, worker = NULL, \
                         lease_expires_at_ms = NULL \
                         WHERE status = 'running' AND lease_expires_at_ms < $1 \
                         AND cancel_requested",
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

                /// True when the job was deleted (with its input, result and
                /// report), whatever its status; false when there is no such job.
                async fn delete(&self, id: &str) -> Result<bool, StoreError> {
                    let done = sqlx::query("DELETE FROM jobs WHERE id = $1")
                        .bind(id)
                        .execute(&self.pool)
                        .await
                        .map_err(db)?;
                    Ok(done.rows_affected() > 0)
                }

                /// Every status, in [`JobStatus::ALL`] order, with 0 for those
                /// without jobs.
                async fn counts(&self) -> Result<Vec<(JobStatus, u64)>, StoreError> {
                    let rows: Vec<(String, i64)> =
                        sqlx::query_as("SELECT status, COUNT(*) FROM jobs GROUP BY status")
                            .fetch_all(&self.pool)
                            .await
                            .map_err(db)?;
                    rows::status_counts(rows)
                }

                async fn ping(&self) -> Result<(), StoreError> {
                    sqlx::query("SELECT 1")
                        .fetch_one(&self.pool)
                        .await
                        .map_err(db)?;
                    Ok(())
                }

                $($own)*
            }
        };
    };
}
pub(super) use sql_job_store;
