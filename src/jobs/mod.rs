//! Jobs: the durable store and the workers that run the solver on them.

pub mod sqlite;
pub mod store;

pub use sqlite::SqliteStore;
pub use store::{
    CancelOutcome, JobError, JobPage, JobRecord, JobStatus, JobStore, ListQuery, NewJob, StoreError,
};
