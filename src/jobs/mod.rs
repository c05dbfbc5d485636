//! Jobs: the durable store and the workers that run the solver on them.

pub mod spec;
pub mod sqlite;
pub mod store;
pub mod worker;

pub use spec::{JobSpec, MeshInfo};
pub use sqlite::SqliteStore;
pub use store::{
    CancelOutcome, JobError, JobPage, JobRecord, JobStatus, JobStore, ListQuery, NewJob, StoreError,
};
