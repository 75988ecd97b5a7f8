//! The library half of the `ignition` package: the PNG figures, shared by
//! the CLI and the benches that draw their results, and the typed client
//! of the service.

pub mod client;
pub mod plots;
