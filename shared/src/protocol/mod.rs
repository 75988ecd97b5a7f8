//! The HTTP protocol of the reachability service: a request and a response
//! type for every route, shared by the server's handlers, the worker and
//! the tests, and the source of the schemas of the server's OpenAPI
//! document (each derives `utoipa::ToSchema`). The states of jobs, tasks
//! and results are enums, mapped to JSON here and, with the `sql` feature,
//! to the server's TEXT columns.

mod jobs;
mod keys;
mod ops;
#[cfg(feature = "sql")]
mod sql;
mod state;
mod tasks;
mod version;

pub use jobs::*;
pub use keys::*;
pub use ops::*;
pub use state::*;
pub use tasks::*;
pub use version::*;

pub use crate::reach::sampler::SamplerKind;
pub use crate::trajectory::Trajectory;
pub use crate::wire::{ExpansionTask, Objective, Outcome, SolveStats, TaskResult, TaskSpec};
