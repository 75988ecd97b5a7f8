//! Two-phase trajectory optimization by successive convex programming
//! (prox-linear method, exact L1 penalty, adaptive trust weight, CTCS path
//! constraints, multiple shooting), each convex subproblem solved by Clarabel.
//!
//! Where things are: [`settings`] (what a run may be told, and its checks),
//! [`goal`] (what it asks for), [`transcription`] (the variables),
//! [`subproblem`] (the convex subproblem's rows and objective), `forms`
//! (its penalized and exact-dynamics forms, and the choice between them),
//! `merit` (the ratio test's merit function), [`scp`] (the loop),
//! [`assembly`] (the conic matrices, built once and refilled).

pub mod assembly;
mod forms;
pub mod goal;
pub mod guess;
pub mod linearize;
mod merit;
mod problem;
pub mod scp;
pub mod settings;
pub mod solution;
pub mod subproblem;
pub mod transcription;

pub use goal::{Goal, Objective};
pub use problem::ScpError;
pub use scp::{solve, ScpOutcome, ScpStatus};
pub use settings::{CtcsPenalty, OptimizerSettings, ScpSettings};
pub use solution::Solution;
pub use transcription::Layout;
