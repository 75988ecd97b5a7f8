//! Two-phase trajectory optimization by successive convex programming
//! (prox-linear method, exact L1 penalty, adaptive trust weight, CTCS path
//! constraints, multiple shooting), each convex subproblem solved by Clarabel.

pub mod assembly;
pub mod guess;
pub mod linearize;
pub mod scp;
pub mod settings;
pub mod solution;
pub mod transcription;

pub use scp::{solve, ScpError, ScpOutcome, ScpStatus};
pub use settings::ScpSettings;
pub use solution::Solution;
pub use transcription::{Goal, Layout};
