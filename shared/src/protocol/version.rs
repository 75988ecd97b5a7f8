//! What a build is, as workers and servers tell each other: the crate
//! version and source commit (for people), and the two numbers that decide
//! whether a worker may work for a server (for the server). A worker and a
//! server of different versions work together as long as both numbers
//! agree; a worker that differs in either is refused with what differs and
//! what to upgrade, before it leases anything or has a result recorded.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The work protocol's version: the claim, heartbeat, result and release
/// bodies and what they mean. Bumped by a change after which a worker and
/// a server could misread each other.
pub const WORK_PROTOCOL: u32 = 1;

/// The version of what decides a task's result besides the job's scenario
/// and settings (which travel with the task): the models, how tables are
/// read, the SCP and the verification of a certificate. Bumped by any
/// change that can change a result, so that one job's points never mix
/// answers of two different solvers.
pub const RESULTS_MODEL: u32 = 2;

/// A build of Ignition (`GET /v1/version`; sent by workers with each claim
/// and result).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BuildInfo {
    /// The crate version, e.g. `0.1.0`.
    pub version: String,
    /// The source commit it was built from, where known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub commit: Option<String>,
    /// [`WORK_PROTOCOL`] of the build.
    pub work_protocol: u32,
    /// [`RESULTS_MODEL`] of the build.
    pub results_model: u32,
}

impl Default for BuildInfo {
    fn default() -> Self {
        BuildInfo::library()
    }
}

impl BuildInfo {
    /// This library's build, without a commit (the binary adds it).
    pub fn library() -> BuildInfo {
        BuildInfo {
            version: env!("CARGO_PKG_VERSION").to_string(),
            commit: None,
            work_protocol: WORK_PROTOCOL,
            results_model: RESULTS_MODEL,
        }
    }

    /// The build with its source commit (`None` or empty: unknown).
    pub fn with_commit(mut self, commit: Option<&str>) -> BuildInfo {
        self.commit = commit.filter(|c| !c.is_empty()).map(str::to_string);
        self
    }

    /// `ignition 0.1.0 (commit 1f248fe)`, for messages and `--version`.
    pub fn describe(&self) -> String {
        let commit = self.commit.as_deref().unwrap_or("unknown");
        format!("ignition {} (commit {commit})", self.version)
    }

    /// Why a worker of build `worker` may not work for a server of this
    /// build (what differs, what to upgrade); `None` when it may.
    pub fn refuses(&self, worker: Option<&BuildInfo>) -> Option<String> {
        let Some(worker) = worker else {
            return Some(format!(
                "the worker sent no build, so it predates the versioned work protocol; \
                 upgrade it to the server's build, {}",
                self.describe()
            ));
        };
        let mut differs = Vec::new();
        if worker.work_protocol != self.work_protocol {
            differs.push(format!(
                "work protocol {} (server {})",
                worker.work_protocol, self.work_protocol
            ));
        }
        if worker.results_model != self.results_model {
            differs.push(format!(
                "results model {} (server {})",
                worker.results_model, self.results_model
            ));
        }
        if differs.is_empty() {
            return None;
        }
        let newer =
            (worker.work_protocol, worker.results_model) > (self.work_protocol, self.results_model);
        let upgrade = if newer {
            format!(
                "upgrade the server to the worker's build, or run a worker of the server's build, {}",
                self.describe()
            )
        } else {
            format!(
                "upgrade the worker to the server's build, {}",
                self.describe()
            )
        };
        Some(format!(
            "worker build {} differs from the server in {}: {upgrade}",
            worker.describe(),
            differs.join(" and ")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_protocol_and_the_results_model_decide() {
        let server = BuildInfo::library().with_commit(Some("aaaa"));
        let mut worker = BuildInfo::library().with_commit(Some("bbbb"));
        worker.version = "0.0.9".into();
        assert_eq!(server.refuses(Some(&worker)), None);

        worker.results_model = RESULTS_MODEL + 1;
        let why = server.refuses(Some(&worker)).unwrap();
        assert!(why.contains(&format!(
            "results model {} (server {RESULTS_MODEL})",
            RESULTS_MODEL + 1
        )));
        assert!(why.contains("upgrade the server"), "{why}");

        worker.results_model = RESULTS_MODEL;
        worker.work_protocol = WORK_PROTOCOL - 1;
        let why = server.refuses(Some(&worker)).unwrap();
        assert!(why.contains("work protocol"), "{why}");
        assert!(
            why.contains("upgrade the worker to the server's build, ignition"),
            "{why}"
        );
        assert!(why.contains("commit aaaa"), "{why}");

        let why = server.refuses(None).unwrap();
        assert!(why.contains("sent no build"), "{why}");
    }
}
