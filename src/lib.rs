//! The library half of the `ignition` package: the PNG figures, shared by
//! the CLI and the benches that draw their results, and the typed client
//! of the service, and the build this binary is.

pub mod client;
pub mod plots;

use ignition_shared::protocol::BuildInfo;

/// `0.1.0 (commit 1f248fe…)`: what `ignition --version` prints after the name.
pub const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("IGNITION_COMMIT"),
    ")"
);

/// This binary's build, with its source commit, as its server answers
/// `GET /v1/version` and its worker sends with each claim and result.
pub fn build_info() -> BuildInfo {
    BuildInfo::library().with_commit(Some(env!("IGNITION_COMMIT")).filter(|c| *c != "unknown"))
}
