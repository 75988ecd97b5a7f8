//! SCP settings: the scenario's optimizer section is the one definition
//! (spec 4.1 defaults, the paper's values, plus the fields documented there).

pub use crate::scenario::OptimizerSettings;

/// The settings [`crate::optim::solve`] reads.
pub type ScpSettings = OptimizerSettings;
