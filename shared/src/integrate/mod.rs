//! Time integration: the fixed-step shooting map with exact sensitivities
//! (what the SCP linearizes) and an adaptive Dormand-Prince 5(4) integrator
//! (what verification trusts).

pub mod dopri;
pub mod segment;
pub mod simulate;
