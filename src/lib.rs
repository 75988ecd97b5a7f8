//! The library half of the `ignition` package: the PNG figures, shared by
//! the CLI and the benches that draw their results.

pub mod plots;
