//! The states of the service's records as enums: each spelled once, here,
//! for JSON (serde), the OpenAPI document (utoipa) and SQL (the `sql`
//! feature, and the quoted literals [`JobStatus::sql`] and friends for SQL
//! text the server writes as constants).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// An enum whose values travel as fixed lower-case words: serde and the
/// schema spell a variant in snake case, `as_str` and `sql` by the word
/// given (the test below holds them equal).
macro_rules! text_enum {
    (
        $(#[$meta:meta])*
        pub enum $name:ident {
            $($(#[$vmeta:meta])* $variant:ident = $text:literal,)*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
        #[serde(rename_all = "snake_case")]
        pub enum $name {
            $($(#[$vmeta])* $variant,)*
        }

        impl $name {
            pub const ALL: &'static [$name] = &[$($name::$variant),*];

            pub const fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)*
                }
            }

            /// The value as an SQL string literal (`'queued'`), for
            /// statements the server writes as constants.
            pub const fn sql(self) -> &'static str {
                match self {
                    $($name::$variant => concat!("'", $text, "'"),)*
                }
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl std::str::FromStr for $name {
            type Err = UnknownValue;

            fn from_str(s: &str) -> Result<Self, UnknownValue> {
                $name::ALL
                    .iter()
                    .copied()
                    .find(|v| v.as_str() == s)
                    .ok_or_else(|| UnknownValue {
                        kind: stringify!($name),
                        value: s.to_string(),
                        known: $name::ALL.iter().map(|v| v.as_str()).collect::<Vec<_>>().join(", "),
                    })
            }
        }
    };
}

/// A word that names no value of the enum.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown {kind} `{value}` (known: {known})")]
pub struct UnknownValue {
    pub kind: &'static str,
    pub value: String,
    pub known: String,
}

text_enum! {
    /// Where a job is in its life. Queued and running jobs are active: they
    /// plan tasks, lease them and take results.
    pub enum JobStatus {
        /// Submitted; no task claimed yet.
        Queued = "queued",
        /// A task was claimed.
        Running = "running",
        /// Every task it runs has finished.
        Done = "done",
        /// The initial solve failed (or died).
        Failed = "failed",
        /// Cancelled by a user; its points stay.
        Cancelled = "cancelled",
    }
}

text_enum! {
    /// What an API key may do. Client roles nest: `read` sees its own jobs,
    /// `submit` also creates, cancels and deletes them, `admin` reaches
    /// every job and the keys. `worker` is a work-protocol credential only.
    pub enum KeyRole {
        Read = "read",
        Submit = "submit",
        Admin = "admin",
        Worker = "worker",
    }
}

impl KeyRole {
    /// Whether a key of this role may do what `needed` may.
    pub fn allows(self, needed: KeyRole) -> bool {
        let rank = |r: KeyRole| match r {
            KeyRole::Read => Some(0),
            KeyRole::Submit => Some(1),
            KeyRole::Admin => Some(2),
            KeyRole::Worker => None,
        };
        match (rank(self), rank(needed)) {
            (Some(have), Some(need)) => have >= need,
            _ => self == needed,
        }
    }
}

impl JobStatus {
    /// The job still plans, leases and takes results.
    pub const fn is_active(self) -> bool {
        matches!(self, JobStatus::Queued | JobStatus::Running)
    }
}

/// The active statuses as an SQL list, for `status IN ...`: the one SQL
/// spelling of [`JobStatus::is_active`].
pub const ACTIVE_JOB_STATUSES: &str = const_format::concatcp!(
    "(",
    JobStatus::Queued.sql(),
    ", ",
    JobStatus::Running.sql(),
    ")"
);

text_enum! {
    /// Where a task is: queued for a claim, leased to a worker, or finished
    /// one of three ways.
    pub enum TaskState {
        Queued = "queued",
        Leased = "leased",
        /// A result was recorded.
        Done = "done",
        /// Its lease expired on every allowed attempt.
        Dead = "dead",
        /// Its job ended before it ran.
        Cancelled = "cancelled",
    }
}

text_enum! {
    /// Why a task request (heartbeat, result, release) or a cancellation
    /// changed nothing. All are answered 409 except `already_recorded`, a
    /// repeated result, which is answered 200 with `applied = false`.
    pub enum ConflictReason {
        /// The attempt token is not the task's current one.
        StaleAttempt = "stale_attempt",
        /// The lease ran out before the request.
        LeaseExpired = "lease_expired",
        /// The task already finished.
        TaskFinished = "task_finished",
        /// The job is no longer active.
        JobFinished = "job_finished",
        /// The same attempt's result was already stored.
        AlreadyRecorded = "already_recorded",
        /// The worker's build may not work for this server (work protocol
        /// or results model differ, or it sent none).
        IncompatibleWorker = "incompatible_worker",
        /// A stored certificate does not fit its job's scenario (a worker
        /// stored one of another shape), so it cannot be flown again.
        UnusableCertificate = "unusable_certificate",
    }
}

text_enum! {
    /// What the liveness and readiness probes report.
    pub enum HealthStatus {
        /// The process answers.
        Ok = "ok",
        /// The database answers.
        Ready = "ready",
    }
}

text_enum! {
    /// What `GET /v1/jobs/{id}/hull` returns.
    pub enum HullFormat {
        Json = "json",
        /// Wavefront OBJ text.
        Obj = "obj",
    }
}

text_enum! {
    /// What `GET /v1/jobs/{id}/points` returns.
    pub enum PointsFormat {
        Json = "json",
        Csv = "csv",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// serde, the SQL literals and `as_str` spell every value the same.
    #[test]
    fn every_spelling_agrees() {
        fn check<T: Serialize + Copy>(
            values: &[T],
            as_str: fn(T) -> &'static str,
            sql: fn(T) -> &'static str,
        ) {
            for v in values.iter().copied() {
                let json = serde_json::to_value(v).unwrap();
                assert_eq!(json.as_str(), Some(as_str(v)));
                assert_eq!(sql(v), format!("'{}'", as_str(v)));
            }
        }
        check(JobStatus::ALL, JobStatus::as_str, JobStatus::sql);
        check(TaskState::ALL, TaskState::as_str, TaskState::sql);
        check(
            ConflictReason::ALL,
            ConflictReason::as_str,
            ConflictReason::sql,
        );
        assert_eq!(ACTIVE_JOB_STATUSES, "('queued', 'running')");
        let active: Vec<JobStatus> = JobStatus::ALL
            .iter()
            .copied()
            .filter(|s| s.is_active())
            .collect();
        assert_eq!(active, [JobStatus::Queued, JobStatus::Running]);
        assert_eq!("done".parse::<JobStatus>(), Ok(JobStatus::Done));
        assert!("grid".parse::<JobStatus>().is_err());
    }
}
