//! Jobs: the durable store and the workers that run the solver on them.

#[cfg(test)]
mod conformance;
pub mod postgres;
mod rows;
pub mod spec;
pub mod sqlite;
pub mod store;
pub mod worker;

pub use postgres::PostgresStore;
pub use spec::{JobSpec, MeshInfo};
pub use sqlite::SqliteStore;
pub use store::{
    ANONYMOUS_TENANT, CancelOutcome, Enqueued, Idempotency, JobError, JobPage, JobRecord,
    JobStatus, JobStore, ListQuery, NewJob, QueueLimits, StoreError,
};
