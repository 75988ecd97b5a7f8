//! Jobs: submission (scenario and settings validation), status and progress
//! views, cancellation, deletion, and the result views (hull, points,
//! volume history, trajectories).

use crate::auth::Caller;
use crate::http::error::{ApiError, ApiResult, FieldError};
use crate::http::{parse_json, ApiContext};
use crate::queue::write_tx;
use crate::snapshot::{HullShape, JobSnapshot};
use crate::store::{now_ms, rfc3339};
use axum::body::Bytes;
use const_format::concatcp;
use ignition_shared::bundle::{Bundle, BundleInput, ManifestCounts, ManifestJob, ManifestSettings};
use ignition_shared::mission::Mission;
use ignition_shared::profile::{flight_profile, ProfileError};
use ignition_shared::protocol::{ConflictReason, ACTIVE_JOB_STATUSES};
use ignition_shared::protocol::{
    CreateJob, Job, JobLinks, JobPage, JobProgress, JobSettings, JobSettingsRequest, JobStatus,
    Point, RejectedCounts, SamplerKind, ScenarioDocument, ScenarioInput, ScenarioRef,
    ScenarioStored, TaskState, VolumeHistory, VolumeRecord,
};
use ignition_shared::protocol::{FlightProfile, Trajectory};
use ignition_shared::reach::report::{
    self, PointProvenance, ReachReport, ReportHull, ReportPoint, ReportVolume,
};
use ignition_shared::reach::state::CertifiedHull;
use ignition_shared::scenario::{Scenario, ScenarioError};
use ignition_shared::tables::TableError;
use ignition_shared::wire::{Objective, Outcome, TaskSpec};
use serde::Deserialize;
use serde_json::Value;
use sqlx::{SqliteConnection, SqlitePool};
use std::collections::BTreeMap;
use std::sync::Arc;

pub const DEFAULT_ITERATIONS: u64 = 100;
pub const DEFAULT_SAMPLER: SamplerKind = SamplerKind::Dual;
const MAX_ATTEMPTS_LIMIT: u64 = 100;
const MAX_SEED: u64 = i64::MAX as u64;

/// The settings of a request with the defaults filled in, each range
/// checked.
fn check_settings(
    request: &JobSettingsRequest,
    max_iterations: u64,
    default_attempts: u32,
) -> Result<JobSettings, Vec<FieldError>> {
    let mut errors = Vec::new();
    let mut in_range = |key: &str, n: u64, lo: u64, hi: u64| {
        let ok = (lo..=hi).contains(&n);
        if !ok {
            errors.push(FieldError::new(
                format!("settings.{key}"),
                n,
                range_reason(lo, hi),
            ));
        }
        ok
    };
    let mut settings = JobSettings {
        iterations: DEFAULT_ITERATIONS.min(max_iterations),
        sampler: request.sampler.unwrap_or(DEFAULT_SAMPLER),
        seed: 0,
        max_attempts: default_attempts,
        target_gap: None,
    };
    if let Some(n) = request
        .iterations
        .filter(|n| in_range("iterations", *n, 1, max_iterations))
    {
        settings.iterations = n;
    }
    if let Some(n) = request.seed.filter(|n| in_range("seed", *n, 0, MAX_SEED)) {
        settings.seed = n;
    }
    if let Some(n) = request
        .max_attempts
        .filter(|n| in_range("max_attempts", u64::from(*n), 1, MAX_ATTEMPTS_LIMIT))
    {
        settings.max_attempts = n;
    }
    if let Some(g) = request.target_gap {
        if g.is_finite() && g > 0.0 {
            settings.target_gap = Some(g);
        } else {
            errors.push(FieldError::new("settings.target_gap", g, TARGET_GAP_REASON));
        }
    }
    if errors.is_empty() {
        Ok(settings)
    } else {
        Err(errors)
    }
}

const TARGET_GAP_REASON: &str = "must be a number above 0 (a fraction of the hull diameter)";

fn range_reason(lo: u64, hi: u64) -> String {
    format!("must be an integer from {lo} to {hi}")
}

/// Every bad setting of `settings` (a submission that did not parse as a
/// [`JobSettingsRequest`]): each key is read on its own, so one bad key
/// does not hide the others.
fn settings_errors(settings: &Value, max_iterations: u64) -> Vec<FieldError> {
    let map = match settings {
        Value::Null => return Vec::new(),
        Value::Object(map) => map,
        other => return vec![FieldError::new("settings", other, "must be an object")],
    };
    let mut errors = Vec::new();
    for (key, value) in map {
        let alone = Value::Object([(key.clone(), value.clone())].into_iter().collect());
        match serde_json::from_value::<JobSettingsRequest>(alone) {
            Ok(one) => {
                if let Err(e) = check_settings(&one, max_iterations, 1) {
                    errors.extend(e);
                }
            }
            Err(_) => {
                let reason = match key.as_str() {
                    "iterations" => range_reason(1, max_iterations),
                    "seed" => range_reason(0, MAX_SEED),
                    "max_attempts" => range_reason(1, MAX_ATTEMPTS_LIMIT),
                    "sampler" => format!(
                        "must be one of {}",
                        SamplerKind::ALL.map(SamplerKind::name).join(", ")
                    ),
                    "target_gap" => TARGET_GAP_REASON.into(),
                    _ => "unknown setting (known: iterations, sampler, seed, max_attempts, target_gap)"
                        .into(),
                };
                errors.push(FieldError::new(format!("settings.{key}"), value, reason));
            }
        }
    }
    errors
}

/// The scenario of a submission and the name it is listed under;
/// `stored` is the document of a `{"hash": ...}` scenario, if the store
/// has it.
pub fn parse_scenario(
    input: &ScenarioInput,
    stored: Option<&ScenarioDocument>,
) -> Result<(Scenario, String), Vec<FieldError>> {
    let document = match input {
        ScenarioInput::Stored(s) => match stored {
            Some(document) => &document.0,
            None => {
                return Err(vec![FieldError::new(
                    "scenario.hash",
                    &s.hash,
                    "no stored scenario has this hash (store one with POST /v1/scenarios)",
                )])
            }
        },
        ScenarioInput::Bundled(b) => {
            return match Scenario::bundled(&b.bundled) {
                Some(s) => Ok((s, b.bundled.clone())),
                None => Err(vec![FieldError::new(
                    "scenario.bundled",
                    &b.bundled,
                    "no bundled scenario has this name",
                )]),
            }
        }
        ScenarioInput::Inline(document) => &document.0,
    };
    if let Some(name) = document.get("bundled") {
        return Err(vec![if document.len() != 1 {
            FieldError::new(
                "scenario",
                "",
                "`bundled` names a scenario and takes no other keys",
            )
        } else {
            FieldError::new("scenario.bundled", name, "must be a string")
        }]);
    }
    // A table directory names files on the server's disk: a client must not
    // make the server (or its workers) read arbitrary paths.
    if let Some(dir) = document.get("tables").and_then(|t| t.get("dir")) {
        if !dir.is_null() {
            return Err(vec![FieldError::new(
                "scenario.tables.dir",
                dir.to_string(),
                "inline scenarios must use the embedded tables; a server-side path is not accepted",
            )]);
        }
    }
    match Scenario::from_json_value(&Value::Object(document.clone())) {
        Ok(s) => {
            let name = s.name().to_string();
            Ok((s, name))
        }
        Err(ScenarioError::Invalid(fields)) => Err(fields
            .into_iter()
            .map(|f| FieldError::new(format!("scenario.{}", f.field), f.value, f.reason))
            .collect()),
        Err(ScenarioError::Parse { key, message, .. }) => {
            let field = key.map_or_else(|| "scenario".to_string(), |k| format!("scenario.{k}"));
            Err(vec![FieldError::new(field, "", message)])
        }
        Err(ScenarioError::Table(TableError::Invalid { table, reason })) => {
            Err(vec![FieldError::new(
                format!("scenario.tables.{table}"),
                "",
                reason,
            )])
        }
        Err(other) => Err(vec![FieldError::new("scenario", "", other.to_string())]),
    }
}

/// The stored document a submission names by `{"scenario": {"hash": H}}`,
/// if the body is such a submission and the store has `H`.
pub async fn stored_scenario(ctx: &ApiContext, body: &[u8]) -> ApiResult<Option<ScenarioDocument>> {
    let Ok(value) = serde_json::from_slice::<Value>(body) else {
        return Ok(None);
    };
    let Some(hash) = value
        .get("scenario")
        .and_then(|s| s.get("hash"))
        .and_then(Value::as_str)
    else {
        return Ok(None);
    };
    let document: Option<String> =
        sqlx::query_scalar("SELECT document FROM scenarios WHERE hash = ?")
            .bind(hash)
            .fetch_optional(&ctx.store.reader)
            .await?;
    Ok(match document {
        Some(text) => serde_json::from_str(&text).ok(),
        None => None,
    })
}

/// Every bad field of a submission that did not parse as a [`CreateJob`],
/// read loosely: serde names only the first.
fn submission_errors(
    body: &[u8],
    max_iterations: u64,
    stored: Option<&ScenarioDocument>,
) -> Vec<FieldError> {
    #[derive(Deserialize)]
    struct Loose {
        scenario: Option<Value>,
        #[serde(default)]
        settings: Value,
        #[serde(flatten)]
        unknown: serde_json::Map<String, Value>,
    }
    let Ok(loose) = serde_json::from_slice::<Loose>(body) else {
        return Vec::new();
    };
    let mut errors: Vec<FieldError> = loose
        .unknown
        .iter()
        .map(|(key, value)| {
            FieldError::new(key, value, "unknown field (known: scenario, settings)")
        })
        .collect();
    match loose.scenario {
        None => errors.push(FieldError::new("scenario", "", "missing")),
        Some(value) => match serde_json::from_value::<ScenarioInput>(value.clone()) {
            Ok(input) => errors.extend(parse_scenario(&input, stored).err().unwrap_or_default()),
            Err(_) => errors.push(FieldError::new(
                "scenario",
                value,
                "must be a scenario object, {\"bundled\": NAME} or {\"hash\": HASH}",
            )),
        },
    }
    errors.extend(settings_errors(&loose.settings, max_iterations));
    errors
}

/// A submission, checked: its scenario (with the name it is listed under)
/// and its settings, or every bad field at once.
pub fn read_submission(
    body: &[u8],
    max_iterations: u64,
    default_attempts: u32,
    stored: Option<&ScenarioDocument>,
) -> ApiResult<(Scenario, String, JobSettings)> {
    let submission: CreateJob = match parse_json(body) {
        Ok(s) => s,
        Err(ApiError::Invalid(first)) => {
            let all = submission_errors(body, max_iterations, stored);
            return Err(ApiError::Invalid(if all.is_empty() { first } else { all }));
        }
        Err(e) => return Err(e),
    };
    let scenario = parse_scenario(&submission.scenario, stored);
    let settings = check_settings(&submission.settings, max_iterations, default_attempts);
    match (scenario, settings) {
        (Ok((scenario, name)), Ok(settings)) => Ok((scenario, name, settings)),
        (s, t) => {
            let mut errors = s.err().unwrap_or_default();
            errors.extend(t.err().unwrap_or_default());
            Err(ApiError::Invalid(errors))
        }
    }
}

const INSERT_JOB_SQL: &str = concatcp!(
    "INSERT INTO jobs (id, seq, scenario_hash, owner, iterations, sampler, seed, max_attempts,
                       target_gap, status, tasks_created, created_at, updated_at)
     VALUES (?1, (SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs), ?2, ?3, ?4, ?5, ?6, ?7, ?9, ",
    JobStatus::Queued.sql(),
    ", 1, ?8, ?8)"
);
const INSERT_INITIAL_TASK_SQL: &str = concatcp!(
    "INSERT INTO tasks (job_id, seq, spec, state, created_at, planned_after) VALUES (?, 0, ?, ",
    TaskState::Queued.sql(),
    ", ?, 0)"
);

/// 404 unless `caller` may reach job `id`: a non-admin key reaches only
/// the jobs it made, and another's job looks like no job at all.
pub async fn ensure_reachable(ctx: &ApiContext, caller: &Caller, id: &str) -> ApiResult<()> {
    if caller.sees_all() {
        return Ok(());
    }
    let owner: Option<Option<String>> = sqlx::query_scalar("SELECT owner FROM jobs WHERE id = ?")
        .bind(id)
        .fetch_optional(&ctx.store.reader)
        .await?;
    match owner {
        Some(owner) if caller.may_reach(owner.as_deref()) => Ok(()),
        _ => Err(ApiError::NotFound(format!("job {id}"))),
    }
}

/// Validates and stores a scenario (with its tables inline); its hash,
/// name, and whether it is new.
pub async fn store_scenario(
    ctx: &ApiContext,
    document: ScenarioDocument,
) -> ApiResult<ScenarioStored> {
    let (scenario, name) =
        parse_scenario(&ScenarioInput::Inline(document), None).map_err(ApiError::Invalid)?;
    let hash = scenario.content_hash();
    let text = scenario.to_json_value().to_string();
    let now = now_ms();
    let inserted = write_tx!(ctx, |tx, _runtimes| {
        sqlx::query("INSERT OR IGNORE INTO scenarios (hash, name, document, created_at) VALUES (?, ?, ?, ?)")
            .bind(&hash)
            .bind(&name)
            .bind(&text)
            .bind(now)
            .execute(&mut *tx)
            .await?
            .rows_affected()
    })?;
    if inserted > 0 {
        tracing::info!(scenario = %name, %hash, bytes = text.len(), "scenario stored");
    }
    Ok(ScenarioStored {
        hash,
        name,
        created: inserted > 0,
    })
}

/// Validates and stores a job with its initial task; returns its id.
/// What a key's active jobs hold: how many, and the tasks they have yet
/// to finish.
#[derive(sqlx::FromRow)]
struct ActiveLoad {
    jobs: i64,
    remaining: i64,
}

const ACTIVE_LOAD_SQL: &str = concatcp!(
    "SELECT COUNT(*) AS jobs, COALESCE(SUM(iterations - tasks_finished), 0) AS remaining
     FROM jobs WHERE owner = ? AND status IN ",
    ACTIVE_JOB_STATUSES
);

/// Seconds a client over a job quota is told to wait: about a task's time
/// is too short to matter, a job's unknown; a minute keeps a retry loop
/// polite.
const QUOTA_RETRY_S: u64 = 60;

/// The per-key quotas of a submission, checked in its transaction: a key
/// cannot slip two jobs past its limit at once.
async fn check_quotas(
    ctx: &ApiContext,
    tx: &mut SqliteConnection,
    owner: &str,
    iterations: u64,
) -> ApiResult<()> {
    let c = &ctx.config;
    let load: ActiveLoad = sqlx::query_as(ACTIVE_LOAD_SQL)
        .bind(owner)
        .fetch_one(&mut *tx)
        .await?;
    if count(load.jobs) >= c.quota_running_jobs {
        return Err(ApiError::TooMany {
            message: format!(
                "key {owner} has {} queued or running jobs, its quota; submit again when one ends",
                load.jobs
            ),
            retry_after_s: QUOTA_RETRY_S,
        });
    }
    let after = count(load.remaining).saturating_add(iterations);
    if after > c.quota_queued_iterations {
        return Err(ApiError::TooMany {
            message: format!(
                "key {owner}'s active jobs have {} tasks to run; {iterations} more would pass its quota of {}",
                load.remaining, c.quota_queued_iterations
            ),
            retry_after_s: QUOTA_RETRY_S,
        });
    }
    Ok(())
}

pub async fn create(ctx: &ApiContext, body: &[u8], caller: &Caller) -> ApiResult<String> {
    let owner = caller.owner();
    // Quotas bind client keys; admins and `auth = "none"` are exempt.
    let quota_owner = owner.filter(|_| !caller.sees_all());
    let stored = stored_scenario(ctx, body).await?;
    let (scenario, name, settings) = read_submission(
        body,
        ctx.config.max_iterations,
        ctx.config.max_attempts,
        stored.as_ref(),
    )?;
    if quota_owner.is_some() && settings.iterations > ctx.config.quota_iterations_per_job {
        return Err(ApiError::invalid(
            "settings.iterations",
            settings.iterations,
            format!(
                "exceeds this key's quota of {} iterations per job",
                ctx.config.quota_iterations_per_job
            ),
        ));
    }
    let hash = scenario.content_hash();
    let document = scenario.to_json_value().to_string();
    let id = uuid::Uuid::new_v4().to_string();
    let now = now_ms();
    let initial = serde_json::to_string(&TaskSpec::Initial {
        objective: Objective::MinFuel,
    })?;
    write_tx!(ctx, |tx, _runtimes| {
        if let Some(owner) = quota_owner {
            check_quotas(ctx, tx, owner, settings.iterations).await?;
        }
        sqlx::query("INSERT OR IGNORE INTO scenarios (hash, name, document, created_at) VALUES (?, ?, ?, ?)")
            .bind(&hash)
            .bind(&name)
            .bind(&document)
            .bind(now)
            .execute(&mut *tx)
            .await?;
        sqlx::query(INSERT_JOB_SQL)
            .bind(&id)
            .bind(&hash)
            .bind(owner)
            .bind(settings.iterations as i64)
            .bind(settings.sampler)
            .bind(settings.seed as i64)
            .bind(settings.max_attempts as i64)
            .bind(now)
            .bind(settings.target_gap)
            .execute(&mut *tx)
            .await?;
        sqlx::query(INSERT_INITIAL_TASK_SQL)
            .bind(&id)
            .bind(&initial)
            .bind(now)
            .execute(&mut *tx)
            .await?;
    })?;
    ctx.store.work_available.notify_waiters();
    tracing::info!(job = %id, scenario = %name, iterations = settings.iterations, "job submitted");
    Ok(id)
}

/// A row of `jobs` with its scenario's name.
#[derive(sqlx::FromRow)]
struct JobRow {
    id: String,
    status: JobStatus,
    message: Option<String>,
    scenario_hash: String,
    scenario_name: String,
    iterations: i64,
    sampler: SamplerKind,
    seed: i64,
    max_attempts: i64,
    target_gap: Option<f64>,
    tasks_created: i64,
    tasks_finished: i64,
    accepted: i64,
    dead: i64,
    volume: f64,
    gap: Option<f64>,
    created_at: i64,
    started_at: Option<i64>,
    finished_at: Option<i64>,
    updated_at: i64,
}

#[derive(sqlx::FromRow)]
struct OutcomeCount {
    outcome: Option<Outcome>,
    n: i64,
}

#[derive(sqlx::FromRow)]
struct StateCount {
    state: TaskState,
    n: i64,
}

const OUTCOME_COUNTS_SQL: &str = concatcp!(
    "SELECT outcome, COUNT(*) AS n FROM tasks WHERE job_id = ? AND state = ",
    TaskState::Done.sql(),
    " GROUP BY outcome"
);
const OUTSTANDING_COUNTS_SQL: &str = concatcp!(
    "SELECT state, COUNT(*) AS n FROM tasks WHERE job_id = ? AND state IN (",
    TaskState::Queued.sql(),
    ", ",
    TaskState::Leased.sql(),
    ") GROUP BY state"
);

fn count(n: i64) -> u64 {
    n.max(0) as u64
}

/// Status and progress of one job, as `GET /v1/jobs/{id}` shows it.
pub async fn view(pool: &SqlitePool, id: &str) -> ApiResult<Job> {
    let mut conn = pool.acquire().await?;
    view_in(&mut conn, id).await
}

/// [`view`] on one connection (or in a transaction).
async fn view_in(conn: &mut SqliteConnection, id: &str) -> ApiResult<Job> {
    let row: JobRow = sqlx::query_as(
        "SELECT j.id, j.status, j.message, j.scenario_hash, s.name AS scenario_name, j.iterations,
                j.sampler, j.seed, j.max_attempts, j.target_gap, j.tasks_created, j.tasks_finished, j.accepted,
                j.dead, j.volume, j.gap, j.created_at, j.started_at, j.finished_at, j.updated_at
         FROM jobs j JOIN scenarios s ON s.hash = j.scenario_hash WHERE j.id = ?",
    )
    .bind(id)
    .fetch_optional(&mut *conn)
    .await?
    .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
    let outcomes: Vec<OutcomeCount> = sqlx::query_as(OUTCOME_COUNTS_SQL)
        .bind(id)
        .fetch_all(&mut *conn)
        .await?;
    let mut rejected = RejectedCounts::default();
    for OutcomeCount { outcome, n } in outcomes {
        if let Some(slot) = outcome.and_then(|o| rejected.slot_mut(o)) {
            *slot += count(n);
        }
    }
    let rejected_total = rejected.total();
    let states: Vec<StateCount> = sqlx::query_as(OUTSTANDING_COUNTS_SQL)
        .bind(id)
        .fetch_all(&mut *conn)
        .await?;
    let (mut queued, mut in_flight) = (0, 0);
    for StateCount { state, n } in states {
        match state {
            TaskState::Queued => queued = count(n),
            TaskState::Leased => in_flight = count(n),
            _ => {}
        }
    }
    let target = row.iterations;
    let done = row.tasks_finished;
    let now = now_ms();
    let eta_seconds = match (row.status, row.started_at) {
        (JobStatus::Running, Some(start)) if done > 0 && now > start => {
            let per_task_s = (now - start) as f64 / 1000.0 / done as f64;
            Some(per_task_s * (target - done) as f64)
        }
        _ => None,
    };
    Ok(Job {
        links: JobLinks::of(&row.id),
        id: row.id,
        status: row.status,
        message: row.message,
        scenario: ScenarioRef {
            hash: row.scenario_hash,
            name: row.scenario_name,
        },
        settings: JobSettings {
            iterations: count(target),
            sampler: row.sampler,
            seed: count(row.seed),
            max_attempts: row.max_attempts.clamp(0, i64::from(u32::MAX)) as u32,
            target_gap: row.target_gap,
        },
        progress: JobProgress {
            target: count(target),
            done: count(done),
            created: count(row.tasks_created),
            accepted: count(row.accepted),
            rejected,
            rejected_total,
            dead: count(row.dead),
            queued,
            in_flight,
            fraction: if target > 0 {
                done as f64 / target as f64
            } else {
                0.0
            },
        },
        volume: row.volume,
        gap: row.gap,
        created_at: rfc3339(row.created_at),
        started_at: row.started_at.map(rfc3339),
        finished_at: row.finished_at.map(rfc3339),
        updated_at: rfc3339(row.updated_at),
        eta_seconds,
        eta: eta_seconds.map(|s| rfc3339(now + (s * 1000.0) as i64)),
    })
}

/// One page of jobs, newest first.
/// A page of jobs, newest first, of `status` (all if `None`) and, with
/// `owner`, of that key only.
pub async fn list(
    pool: &SqlitePool,
    offset: u64,
    limit: u64,
    status: Option<JobStatus>,
    owner: Option<&str>,
) -> ApiResult<JobPage> {
    let ids: Vec<String> = sqlx::query_scalar(
        "SELECT id FROM jobs WHERE (?1 IS NULL OR status = ?1) AND (?4 IS NULL OR owner = ?4)
         ORDER BY seq DESC LIMIT ?2 OFFSET ?3",
    )
    .bind(status)
    .bind(limit.min(i64::MAX as u64) as i64)
    .bind(offset.min(i64::MAX as u64) as i64)
    .bind(owner)
    .fetch_all(pool)
    .await?;
    let total: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM jobs WHERE (?1 IS NULL OR status = ?1) AND (?2 IS NULL OR owner = ?2)",
    )
    .bind(status)
    .bind(owner)
    .fetch_one(pool)
    .await?;
    let mut items = Vec::with_capacity(ids.len());
    for id in ids {
        match view(pool, &id).await {
            Ok(v) => items.push(v),
            // Deleted between the two queries.
            Err(ApiError::NotFound(_)) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(JobPage {
        items,
        total: count(total),
        offset,
        limit,
    })
}

const CANCEL_JOB_SQL: &str = concatcp!(
    "UPDATE jobs SET status = ",
    JobStatus::Cancelled.sql(),
    ", finished_at = ?1, updated_at = ?1 WHERE id = ?2"
);
const CANCEL_QUEUED_TASKS_SQL: &str = concatcp!(
    "UPDATE tasks SET state = ",
    TaskState::Cancelled.sql(),
    ", finished_at = ? WHERE job_id = ? AND state = ",
    TaskState::Queued.sql()
);

async fn status_of(conn: impl sqlx::SqliteExecutor<'_>, id: &str) -> ApiResult<JobStatus> {
    sqlx::query_scalar("SELECT status FROM jobs WHERE id = ?")
        .bind(id)
        .fetch_optional(conn)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("job {id}")))
}

pub async fn cancel(ctx: &ApiContext, id: &str) -> ApiResult<JobStatus> {
    let now = now_ms();
    let status = write_tx!(ctx, |tx, runtimes| {
        let status = status_of(&mut *tx, id).await?;
        if status.is_active() {
            sqlx::query(CANCEL_JOB_SQL)
                .bind(now)
                .bind(id)
                .execute(&mut *tx)
                .await?;
            sqlx::query(CANCEL_QUEUED_TASKS_SQL)
                .bind(now)
                .bind(id)
                .execute(&mut *tx)
                .await?;
            runtimes.remove(id);
            JobStatus::Cancelled
        } else if status == JobStatus::Cancelled {
            status
        } else {
            return Err(ApiError::conflict(
                ConflictReason::JobFinished,
                format!("the job is already {status}"),
            ));
        }
    })?;
    ctx.store.snapshots.finish(id);
    Ok(status)
}

pub async fn delete(ctx: &ApiContext, id: &str) -> ApiResult<()> {
    write_tx!(ctx, |tx, runtimes| {
        let deleted = sqlx::query("DELETE FROM jobs WHERE id = ?")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        if deleted.rows_affected() == 0 {
            return Err(ApiError::NotFound(format!("job {id}")));
        }
        runtimes.remove(id);
    })?;
    ctx.store.snapshots.remove(id);
    Ok(())
}

/// A job's stored state as a reader builds its snapshot.
#[derive(sqlx::FromRow)]
struct SnapshotJobRow {
    status: JobStatus,
    tasks_finished: i64,
    gap: Option<f64>,
}

#[derive(sqlx::FromRow)]
struct StoredPoint {
    x: f64,
    y: f64,
    z: f64,
}

/// The job's latest snapshot: the one published (no store read: a
/// deleted job's snapshots are removed after its commit, and a rebuild
/// begun before that is never kept), or else one built here from the
/// stored points, on the reader pool and off the async threads, and kept
/// (an active job's writer replaces it after its next result).
pub(crate) async fn snapshot(ctx: &ApiContext, id: &str) -> ApiResult<Arc<JobSnapshot>> {
    if let Some(s) = ctx.store.snapshots.get(id) {
        return Ok(s);
    }
    let removals = ctx.store.snapshots.removal_count();
    // One read transaction: the points and the counters agree.
    let mut tx = ctx.store.reader.begin().await?;
    let job: SnapshotJobRow =
        sqlx::query_as("SELECT status, tasks_finished, gap FROM jobs WHERE id = ?")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
    let points: Vec<StoredPoint> =
        sqlx::query_as("SELECT x, y, z FROM points WHERE job_id = ? ORDER BY pid")
            .bind(id)
            .fetch_all(&mut *tx)
            .await?;
    tx.rollback().await?;
    let results = count(job.tasks_finished);
    let gap = job.gap;
    let built = tokio::task::spawn_blocking(move || {
        let points: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let certified = CertifiedHull::of_points(&points);
        let shape = Arc::new(HullShape::of(&certified));
        JobSnapshot::new(results, points.len() as u64, certified.volume(), gap, shape)
    })
    .await
    .map_err(|e| ApiError::Internal(anyhow::anyhow!("hull rebuild of job {id}: {e}")))?;
    let built = Arc::new(built);
    // A newer one (the writer's, or the final one of a job that ended
    // meanwhile) wins.
    ctx.store
        .snapshots
        .keep_rebuilt(id, built.clone(), job.status.is_active(), removals);
    Ok(built)
}

/// The current hull: vertices (with the pids certifying them), facets,
/// volume and the sampler's gap estimate.
pub async fn hull_json(ctx: &ApiContext, id: &str) -> ApiResult<Bytes> {
    snapshot(ctx, id)
        .await?
        .hull_body(id)
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("hull of job {id} as JSON: {e}")))
}

pub async fn hull_obj(ctx: &ApiContext, id: &str) -> ApiResult<String> {
    Ok(snapshot(ctx, id).await?.shape.obj.clone())
}

/// A row of `points` with the warm start of its task.
#[derive(sqlx::FromRow)]
struct PointRow {
    pid: i64,
    task_id: i64,
    x: f64,
    y: f64,
    z: f64,
    warm_point: Option<i64>,
    created_at: i64,
    worker_id: Option<String>,
    build: Option<String>,
    attempt: Option<i64>,
    scp_iterations: Option<i64>,
    solve_s: Option<f64>,
    landing_miss_m: Option<f64>,
    worst_path: Option<String>,
    worst_path_relative: Option<f64>,
}

const POINT_COLUMNS: &str = "p.pid, p.task_id, p.x, p.y, p.z, t.warm_point, p.created_at,
    p.worker_id, p.build, p.attempt, p.scp_iterations, p.solve_s, p.landing_miss_m,
    p.worst_path, p.worst_path_relative";
const POINT_PAGE_SQL: &str = concatcp!(
    "SELECT ",
    POINT_COLUMNS,
    " FROM points p JOIN tasks t ON t.id = p.task_id
     WHERE p.job_id = ? AND p.pid >= ? AND p.pid < ? ORDER BY p.pid"
);
const ALL_POINTS_SQL: &str = concatcp!(
    "SELECT ",
    POINT_COLUMNS,
    " FROM points p JOIN tasks t ON t.id = p.task_id WHERE p.job_id = ? ORDER BY p.pid"
);

impl PointRow {
    fn into_point(self, shape: &HullShape) -> Point {
        // Rows stored before provenance was kept have none of it.
        let provenance = match (self.worker_id, self.build, self.attempt) {
            (Some(worker_id), Some(build), Some(attempt)) => Some(PointProvenance {
                worker_id,
                build,
                attempt: attempt.clamp(0, u32::MAX as i64) as u32,
                scp_iterations: self.scp_iterations.map_or(0, count),
                solve_s: self.solve_s.unwrap_or(0.0),
                landing_miss_m: self.landing_miss_m,
                worst_path: self.worst_path,
                worst_path_relative: self.worst_path_relative,
            }),
            _ => None,
        };
        Point {
            pid: count(self.pid),
            task_id: self.task_id,
            point: [self.x, self.y, self.z],
            on_hull: shape.is_vertex(count(self.pid)),
            warm_point: self.warm_point.map(count),
            created_at: rfc3339(self.created_at),
            provenance,
        }
    }
}

/// A page of the points the job's snapshot holds, with that count as the
/// total: the page, its `on_hull` flags and the total agree, even while
/// the writer moves on. Point ids run 0, 1, 2... within a job, so a page is
/// a range of the primary key (no OFFSET scan, no COUNT).
pub async fn points(
    ctx: &ApiContext,
    id: &str,
    offset: u64,
    limit: u64,
) -> ApiResult<(Vec<Point>, u64)> {
    let snapshot = snapshot(ctx, id).await?;
    let total = snapshot.points;
    let end = offset.saturating_add(limit).min(total);
    let as_sql = |v: u64| v.min(i64::MAX as u64) as i64;
    let rows: Vec<PointRow> = sqlx::query_as(POINT_PAGE_SQL)
        .bind(id)
        .bind(as_sql(offset))
        .bind(as_sql(end))
        .fetch_all(&ctx.store.reader)
        .await?;
    let shape = &snapshot.shape;
    let items = rows.into_iter().map(|r| r.into_point(shape)).collect();
    Ok((items, total))
}

/// The points as `points.csv` (the columns of `ignition reach`).
pub fn points_csv(rows: &[Point]) -> String {
    let points: Vec<ReportPoint> = rows.iter().map(ReportPoint::from).collect();
    report::points_csv(&points)
}

#[derive(sqlx::FromRow)]
struct VolumeRow {
    pid: i64,
    tasks_finished: i64,
    volume: f64,
    gap: Option<f64>,
    at: i64,
}

const VOLUME_HISTORY_SQL: &str =
    "SELECT pid, tasks_finished, volume, gap, at FROM volume_history WHERE job_id = ? ORDER BY pid";

pub async fn volume_history(pool: &SqlitePool, id: &str) -> ApiResult<VolumeHistory> {
    ensure_job(pool, id).await?;
    let rows: Vec<VolumeRow> = sqlx::query_as(VOLUME_HISTORY_SQL)
        .bind(id)
        .fetch_all(pool)
        .await?;
    Ok(VolumeHistory {
        job_id: id.to_string(),
        items: rows
            .into_iter()
            .map(|r| VolumeRecord {
                pid: count(r.pid),
                tasks_finished: count(r.tasks_finished),
                volume: r.volume,
                gap: r.gap,
                at: rfc3339(r.at),
            })
            .collect(),
    })
}

/// The job's result bundle (`ignition_shared::bundle`) as a gzipped tar:
/// the job, its points with their provenance, the hull they make, the
/// volume history and the certificate of every hull vertex, all read in
/// one transaction so that they agree while the job runs on.
pub async fn bundle(ctx: &ApiContext, id: &str) -> ApiResult<Vec<u8>> {
    let mut tx = ctx.store.reader.begin().await?;
    let job = view_in(&mut tx, id).await?;
    let document: String = sqlx::query_scalar("SELECT document FROM scenarios WHERE hash = ?")
        .bind(&job.scenario.hash)
        .fetch_one(&mut *tx)
        .await?;
    let rows: Vec<PointRow> = sqlx::query_as(ALL_POINTS_SQL)
        .bind(id)
        .fetch_all(&mut *tx)
        .await?;
    let history: Vec<VolumeRow> = sqlx::query_as(VOLUME_HISTORY_SQL)
        .bind(id)
        .fetch_all(&mut *tx)
        .await?;
    let coords: Vec<[f64; 3]> = rows.iter().map(|r| [r.x, r.y, r.z]).collect();
    let certified = tokio::task::spawn_blocking(move || CertifiedHull::of_points(&coords))
        .await
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("hull of job {id}: {e}")))?;
    let shape = HullShape::of(&certified);
    let mut certificates = BTreeMap::new();
    for v in &shape.vertices {
        let text: String =
            sqlx::query_scalar("SELECT trajectory FROM points WHERE job_id = ? AND pid = ?")
                .bind(id)
                .bind(v.pid as i64)
                .fetch_one(&mut *tx)
                .await?;
        let certificate: Trajectory = serde_json::from_str(&text)?;
        certificates.insert(v.pid as usize, certificate);
    }
    tx.rollback().await?;
    let scenario = Scenario::from_json_value(&serde_json::from_str(&document)?)
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("stored scenario of job {id}: {e}")))?;
    let t0 = history.first().map(|v| v.at).unwrap_or(0);
    let report = ReachReport {
        points: rows
            .into_iter()
            .map(|r| ReportPoint::from(&r.into_point(&shape)))
            .collect(),
        hull: ReportHull {
            volume_m3: certified.volume(),
            gap: job.gap,
            vertices: shape.vertices.iter().map(|v| v.pid as usize).collect(),
            facets: shape.facets.iter().map(|f| f.map(|v| v as usize)).collect(),
        },
        volume_history: history
            .iter()
            .map(|v| ReportVolume {
                tasks_finished: count(v.tasks_finished) as usize,
                points: count(v.pid) as usize + 1,
                volume_m3: v.volume,
                gap: v.gap,
                wall_s: (v.at - t0) as f64 / 1000.0,
            })
            .collect(),
        tasks: Vec::new(),
        certificates,
    };
    let p = &job.progress;
    let rejected = &p.rejected;
    let counts = ManifestCounts {
        tasks_finished: p.done,
        accepted: p.accepted,
        rejected: rejected
            .by_outcome()
            .into_iter()
            .map(|(o, n)| (o.as_str().to_string(), n))
            .collect(),
        dead: p.dead,
        points: 0,
        hull_vertices: 0,
        certificates: 0,
    };
    let input_job = ManifestJob {
        id: job.id.clone(),
        status: job.status.as_str().to_string(),
        created_at: job.created_at.clone(),
        finished_at: job.finished_at.clone(),
    };
    let settings = ManifestSettings {
        iterations: job.settings.iterations,
        sampler: job.settings.sampler.name().to_string(),
        seed: job.settings.seed,
        threads: None,
        lookahead: None,
        max_attempts: Some(job.settings.max_attempts),
        target_gap: job.settings.target_gap,
    };
    let producer = ctx.config.build.clone();
    let scenario_hash = job.scenario.hash.clone();
    let id = id.to_string();
    tokio::task::spawn_blocking(move || {
        let report = report.validated().map_err(anyhow::Error::from)?;
        let bundle = Bundle::assemble(BundleInput {
            report: &report,
            scenario: &scenario,
            scenario_hash,
            job: Some(input_job),
            settings,
            counts,
            producer,
        })?;
        Ok::<_, anyhow::Error>(bundle.to_tar_gz(&format!("ignition-job-{id}"))?)
    })
    .await
    .map_err(|e| ApiError::Internal(anyhow::anyhow!("bundle: {e}")))?
    .map_err(ApiError::Internal)
}

/// The stored certificate of point `pid`, as the worker posted it.
pub async fn trajectory(pool: &SqlitePool, id: &str, pid: i64) -> ApiResult<String> {
    ensure_job(pool, id).await?;
    sqlx::query_scalar("SELECT trajectory FROM points WHERE job_id = ? AND pid = ?")
        .bind(id)
        .bind(pid)
        .fetch_optional(pool)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("point {pid} of job {id}")))
}

/// Point `pid`'s certificate flown again with the job's scenario, sampled
/// for charts ([`ignition_shared::profile`]).
pub async fn profile(ctx: &ApiContext, id: &str, pid: i64) -> ApiResult<FlightProfile> {
    let text = trajectory(&ctx.store.reader, id, pid).await?;
    let document: String = sqlx::query_scalar(
        "SELECT s.document FROM jobs j JOIN scenarios s ON s.hash = j.scenario_hash WHERE j.id = ?",
    )
    .bind(id)
    .fetch_optional(&ctx.store.reader)
    .await?
    // Deleted since its point was read.
    .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
    let id = id.to_string();
    tokio::task::spawn_blocking(move || {
        let internal = |what: &str, e: &dyn std::fmt::Display| {
            ApiError::Internal(anyhow::anyhow!("{what} of job {id} point {pid}: {e}"))
        };
        let value: serde_json::Value =
            serde_json::from_str(&document).map_err(|e| internal("stored scenario", &e))?;
        let scenario =
            Scenario::from_json_value(&value).map_err(|e| internal("stored scenario", &e))?;
        let mission = Mission::new(&scenario).map_err(|e| internal("scenario", &e))?;
        let certificate: Trajectory =
            serde_json::from_str(&text).map_err(|e| internal("certificate", &e))?;
        flight_profile(&mission, &certificate).map_err(|e| match e {
            ProfileError::Unfit(_) => ApiError::Conflict {
                reason: ConflictReason::UnusableCertificate,
                message: format!("point {pid} of job {id}: {e}"),
            },
            ProfileError::Verify(e) => internal("re-integration", &e),
        })
    })
    .await
    .map_err(|e| ApiError::Internal(anyhow::anyhow!("profile task: {e}")))?
}

async fn ensure_job(pool: &SqlitePool, id: &str) -> ApiResult<()> {
    status_of(pool, id).await.map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn settings_errors_list_every_bad_field() {
        let v = json!({"iterations": 0, "sampler": "grid", "seed": -1, "max_attempts": 3, "colour": "red"});
        let errors = settings_errors(&v, 1000);
        let mut fields: Vec<&str> = errors.iter().map(|e| e.field.as_str()).collect();
        fields.sort();
        assert_eq!(
            fields,
            [
                "settings.colour",
                "settings.iterations",
                "settings.sampler",
                "settings.seed"
            ]
        );
    }

    #[test]
    fn settings_default_and_parse() {
        let s = check_settings(&JobSettingsRequest::default(), 1000, 4).unwrap();
        assert_eq!(
            s,
            JobSettings {
                iterations: DEFAULT_ITERATIONS,
                sampler: DEFAULT_SAMPLER,
                seed: 0,
                max_attempts: 4,
                target_gap: None,
            }
        );
        let request = JobSettingsRequest {
            iterations: Some(7),
            sampler: Some(SamplerKind::Random),
            seed: Some(9),
            max_attempts: None,
            target_gap: Some(0.01),
        };
        let s = check_settings(&request, 1000, 4).unwrap();
        assert_eq!(
            (s.iterations, s.sampler, s.seed, s.target_gap),
            (7, SamplerKind::Random, 9, Some(0.01))
        );
        for bad in [0.0, -0.5, f64::INFINITY, f64::NAN] {
            let request = JobSettingsRequest {
                target_gap: Some(bad),
                ..JobSettingsRequest::default()
            };
            let errors = check_settings(&request, 1000, 4).unwrap_err();
            assert_eq!(errors[0].field, "settings.target_gap", "{bad}");
        }
        let request = JobSettingsRequest {
            iterations: Some(1001),
            ..JobSettingsRequest::default()
        };
        assert!(check_settings(&request, 1000, 4).is_err());
    }

    #[test]
    fn a_submission_names_every_bad_field() {
        let body = json!({"scenario": {"bundled": "mars"}, "settings": {"iterations": 0, "sampler": "grid"}, "colour": 1});
        let Err(ApiError::Invalid(errors)) =
            read_submission(body.to_string().as_bytes(), 1000, 3, None)
        else {
            panic!("accepted");
        };
        let fields: Vec<&str> = errors.iter().map(|e| e.field.as_str()).collect();
        assert_eq!(
            fields,
            [
                "colour",
                "scenario.bundled",
                "settings.iterations",
                "settings.sampler"
            ]
        );
    }
}
