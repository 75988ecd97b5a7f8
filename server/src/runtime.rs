//! The in-memory state of one active job: the library's reachability state
//! machine ([`Reachability`]), restored from the database by replaying its
//! events in the order they happened. Each task row says how many results
//! the job had finished when it was planned (`planned_after`) and each
//! result its place in the job's order of results (`finish_seq`), so a
//! restarted server plans again exactly the tasks it had stored, and checks
//! that it does. Rows from before those columns existed are replayed the
//! old way: results in finishing order, and a sampler seeded with the job's
//! seed plus the number of tasks made so far, so that it does not repeat
//! the directions it already handed out.

use crate::http::error::ApiError;
use crate::snapshot::{HullShape, JobSnapshot};
use ignition_shared::mission::Mission;
use ignition_shared::protocol::TaskState;
use ignition_shared::reach::sampler::SamplerKind;
use ignition_shared::reach::state::{Applied, Reachability, ResultFacts};
use ignition_shared::scenario::Scenario;
use ignition_shared::trajectory::CertificateShape;
use ignition_shared::wire::{Outcome, TaskResult, TaskSpec};
use sqlx::SqliteConnection;
use std::sync::Arc;

/// A task as it is stored: what to solve and where it starts.
#[derive(Debug, Clone, PartialEq)]
pub struct NewTask {
    pub spec: TaskSpec,
    /// The point whose certificate warm-starts it (the heaviest part of a
    /// blend).
    pub warm_point: u64,
    /// Point ids and weights of a blended warm start
    /// ([`ignition_shared::trajectory::Trajectory::blend`]); None when it
    /// starts from `warm_point`'s certificate alone.
    pub warm_blend: Option<Vec<(u64, f64)>>,
}

pub struct JobRuntime {
    pub reach: Reachability,
    /// What the job's certificates must hold (its scenario's model and
    /// grid); None for a stored scenario this build cannot read, whose
    /// certificates are then checked only for consistency.
    pub certificate: Option<CertificateShape>,
}

/// Seed of a sampler made fresh after `tasks_created` tasks (the replay of
/// rows without an event order).
fn reseed(seed: u64, tasks_created: u64) -> u64 {
    seed.wrapping_add(tasks_created)
}

#[derive(sqlx::FromRow)]
struct JobRow {
    sampler: SamplerKind,
    seed: i64,
    tasks_created: i64,
}

/// A task row as the replay needs it.
#[derive(sqlx::FromRow)]
struct TaskEvent {
    seq: i64,
    spec: String,
    planned_after: Option<i64>,
    finish_seq: Option<i64>,
    state: TaskState,
    finished_at: Option<i64>,
    pid: Option<i64>,
    outcome: Option<Outcome>,
    support_value: Option<f64>,
    normal_x: Option<f64>,
    normal_y: Option<f64>,
    normal_z: Option<f64>,
    x: Option<f64>,
    y: Option<f64>,
    z: Option<f64>,
}

impl TaskEvent {
    fn outcome(&self) -> Outcome {
        self.outcome.unwrap_or(Outcome::NumericalFailure)
    }

    fn point(&self) -> Option<[f64; 3]> {
        Some([self.x?, self.y?, self.z?])
    }

    fn support_normal(&self) -> Option<[f64; 3]> {
        Some([self.normal_x?, self.normal_y?, self.normal_z?])
    }

    fn facts<'a>(&self, spec: &'a TaskSpec) -> ResultFacts<'a> {
        ResultFacts {
            spec,
            outcome: self.outcome(),
            point: self.point(),
            support_value: self.support_value,
            support_normal: self.support_normal(),
        }
    }
}

impl JobRuntime {
    /// Rebuilds the runtime of `job_id` from what the database holds.
    pub async fn load(conn: &mut SqliteConnection, job_id: &str) -> Result<JobRuntime, ApiError> {
        let job: JobRow =
            sqlx::query_as("SELECT sampler, seed, tasks_created FROM jobs WHERE id = ?")
                .bind(job_id)
                .fetch_optional(&mut *conn)
                .await?
                .ok_or_else(|| ApiError::NotFound(format!("job {job_id}")))?;
        let kind = job.sampler;
        let events: Vec<TaskEvent> = sqlx::query_as(
            "SELECT t.seq, t.spec, t.planned_after, t.finish_seq, t.state, t.finished_at,
                    p.pid, t.outcome, t.support_value, t.normal_x, t.normal_y, t.normal_z,
                    p.x, p.y, p.z
             FROM tasks t LEFT JOIN points p ON p.task_id = t.id
             WHERE t.job_id = ?
             ORDER BY t.seq",
        )
        .bind(job_id)
        .fetch_all(&mut *conn)
        .await?;
        let ordered = events.iter().all(|e| {
            e.planned_after.is_some() && (e.state != TaskState::Done || e.finish_seq.is_some())
        });
        let reach = if ordered {
            replay(kind, job.seed as u64, &events, job_id)
        } else {
            replay_unordered(
                kind,
                reseed(job.seed as u64, job.tasks_created as u64),
                events,
            )
        };
        let certificate = certificate_shape(conn, job_id).await?;
        Ok(JobRuntime { reach, certificate })
    }

    /// The next task (None while the hull holds no point to start from).
    pub fn next_task(&mut self) -> Option<NewTask> {
        match self.reach.next_task() {
            Ok(t) => Some(NewTask {
                spec: t.spec,
                warm_point: t.warm_pid as u64,
                warm_blend: (t.warm_blend.len() > 1).then(|| {
                    t.warm_blend
                        .iter()
                        .map(|&(pid, w)| (pid as u64, w))
                        .collect()
                }),
            }),
            Err(e) => {
                tracing::warn!(error = %e, "sampler produced no task");
                None
            }
        }
    }

    /// Applies a result (see the state machine for the rules).
    pub fn apply(&mut self, spec: &TaskSpec, result: &TaskResult) -> Applied {
        let applied = self.reach.apply(ResultFacts::of(spec, result));
        if let Some(e) = &applied.hull_error {
            tracing::warn!(pid = applied.pid, error = %e, "point left out of the hull");
        }
        applied
    }

    /// What readers see after `results` results, with the sampler's `gap`
    /// (known to the caller): the hull's `shape` when it has not grown
    /// since it was built, else a new one.
    pub fn snapshot(
        &self,
        results: u64,
        gap: Option<f64>,
        shape: Option<Arc<HullShape>>,
    ) -> JobSnapshot {
        JobSnapshot::new(
            results,
            self.reach.points().len() as u64,
            self.reach.volume(),
            gap,
            shape.unwrap_or_else(|| Arc::new(HullShape::of(self.reach.certified()))),
        )
    }

    /// The sampler's convergence measure; None while it is unbounded (hull
    /// not yet full-dimensional, or facets never probed).
    pub fn gap(&mut self) -> Option<f64> {
        Some(self.reach.gap()).filter(|g| g.is_finite())
    }
}

/// The certificate shape of the job's scenario.
async fn certificate_shape(
    conn: &mut SqliteConnection,
    job_id: &str,
) -> Result<Option<CertificateShape>, ApiError> {
    let document: Option<String> = sqlx::query_scalar(
        "SELECT s.document FROM jobs j JOIN scenarios s ON s.hash = j.scenario_hash WHERE j.id = ?",
    )
    .bind(job_id)
    .fetch_optional(&mut *conn)
    .await?;
    let mission = document
        .ok_or_else(|| "no stored scenario".to_string())
        .and_then(|d| serde_json::from_str::<serde_json::Value>(&d).map_err(|e| e.to_string()))
        .and_then(|v| Scenario::from_json_value(&v).map_err(|e| e.to_string()))
        .and_then(|s| Mission::new(&s).map_err(|e| e.to_string()));
    match mission {
        Ok(m) => Ok(Some(m.certificate_shape())),
        Err(e) => {
            tracing::warn!(job_id, error = %e, "job scenario unreadable; certificates checked for consistency only");
            Ok(None)
        }
    }
}

/// Results in their order, tasks planned again where they were planned;
/// a re-planned task that differs from the stored one is reported.
fn replay(kind: SamplerKind, seed: u64, events: &[TaskEvent], job_id: &str) -> Reachability {
    let mut reach = Reachability::new(kind, seed);
    let mut results: Vec<&TaskEvent> = events.iter().filter(|e| e.finish_seq.is_some()).collect();
    results.sort_by_key(|e| e.finish_seq);
    let mut planned: Vec<&TaskEvent> = events.iter().collect();
    planned.sort_by_key(|e| (e.planned_after, e.seq));
    let mut next_result = 0;
    let mut apply_until = |reach: &mut Reachability, finished: i64| {
        while let Some(r) = results.get(next_result) {
            if r.finish_seq.is_some_and(|k| k > finished) {
                break;
            }
            let spec: Option<TaskSpec> = serde_json::from_str(&r.spec).ok();
            if let Some(spec) = spec {
                reach.apply(r.facts(&spec));
            }
            next_result += 1;
        }
    };
    for task in planned {
        apply_until(&mut reach, task.planned_after.unwrap_or(0));
        let stored: Option<TaskSpec> = serde_json::from_str(&task.spec).ok();
        if matches!(stored, Some(TaskSpec::Initial { .. })) {
            continue;
        }
        let again = reach.next_task().ok().map(|t| t.spec);
        if again != stored {
            tracing::warn!(
                job_id,
                seq = task.seq,
                "replay planned a different task than the one stored; continuing from the replayed state"
            );
        }
    }
    apply_until(&mut reach, i64::MAX);
    reach
}

/// Rows without an event order: results in finishing order, fresh seed.
fn replay_unordered(kind: SamplerKind, seed: u64, mut events: Vec<TaskEvent>) -> Reachability {
    let mut reach = Reachability::new(kind, seed);
    events.retain(|e| e.state == TaskState::Done);
    // Accepted results in point-id order, which is the order they were
    // applied in; the others by when they finished.
    events.sort_by_key(|e| (e.finished_at, e.pid.unwrap_or(i64::MAX), e.seq));
    for e in &events {
        if let Ok(spec) = serde_json::from_str::<TaskSpec>(&e.spec) {
            reach.apply(e.facts(&spec));
        }
    }
    reach
}
