//! The task queue: claims, heartbeats, results and releases of the work
//! protocol, the expired-lease sweeper, and the making of expansion tasks
//! from each job's hull. Every operation is one `BEGIN IMMEDIATE`
//! transaction on the writer connection; the job runtimes (hull, sampler)
//! change inside it and are dropped if it fails, so memory never runs ahead
//! of the database.

use crate::http::error::{ApiError, ApiResult, FieldError};
use crate::http::ApiContext;
use crate::runtime::JobRuntime;
use crate::store::{now_ms, rfc3339, Batch, Writer};
use ignition_shared::trajectory::Trajectory;
use ignition_shared::wire::{ExpansionTask, Outcome, TaskResult, TaskSpec};
use serde::Serialize;
use sqlx::{Row, SqliteConnection};
use std::collections::{HashMap, HashSet};
use std::time::Duration;

/// A leased task as a worker receives it.
#[derive(Debug, Serialize)]
pub struct ClaimedTask {
    pub task_id: i64,
    pub job_id: String,
    /// 1 for the first claim of the task, 2 after one expired lease, ...
    pub attempt: u32,
    pub attempt_token: String,
    pub lease_deadline: String,
    pub lease_seconds: u64,
    pub scenario_hash: String,
    pub task: ExpansionTask,
}

/// The answer to a posted result.
#[derive(Debug, Serialize)]
pub struct ResultAck {
    pub applied: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<&'static str>,
    /// pid of the stored point, for an applied accepted result.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point_id: Option<i64>,
    pub job_status: String,
}

/// The answer to a heartbeat.
#[derive(Debug, Serialize)]
pub struct HeartbeatAck {
    pub cancelled: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lease_deadline: Option<String>,
}

fn conflict(reason: &'static str, message: impl Into<String>) -> ApiError {
    ApiError::Conflict {
        reason,
        message: message.into(),
    }
}

/// Runs `op` in one `BEGIN IMMEDIATE` transaction on the writer; on any
/// failure the transaction rolls back and the runtimes are dropped.
macro_rules! write_tx {
    ($ctx:expr, |$tx:ident, $runtimes:ident| $body:block) => {{
        let mut guard = $ctx.store.writer().await;
        let $crate::store::Writer { conn, runtimes, .. } = &mut *guard;
        let outcome: $crate::http::error::ApiResult<_> = async {
            let mut tx = sqlx::Connection::begin_with(&mut *conn, "BEGIN IMMEDIATE").await?;
            let value = {
                let $tx: &mut sqlx::SqliteConnection = &mut tx;
                let $runtimes: &mut std::collections::HashMap<String, $crate::runtime::JobRuntime> =
                    runtimes;
                $body
            };
            tx.commit().await?;
            Ok(value)
        }
        .await;
        if outcome.is_err() {
            runtimes.clear();
        }
        outcome
    }};
}
pub(crate) use write_tx;

async fn runtime<'a>(
    tx: &mut SqliteConnection,
    runtimes: &'a mut HashMap<String, JobRuntime>,
    job_id: &str,
) -> ApiResult<&'a mut JobRuntime> {
    if !runtimes.contains_key(job_id) {
        let loaded = JobRuntime::load(tx, job_id).await?;
        runtimes.insert(job_id.to_string(), loaded);
    }
    Ok(runtimes.get_mut(job_id).expect("inserted above"))
}

/// Marks the job done once every task it will run has finished.
async fn finish_if_complete(tx: &mut SqliteConnection, job_id: &str, now: i64) -> ApiResult<()> {
    sqlx::query(
        "UPDATE jobs SET status = 'done', finished_at = ?1, updated_at = ?1
         WHERE id = ?2 AND status IN ('queued', 'running') AND tasks_finished >= iterations",
    )
    .bind(now)
    .bind(job_id)
    .execute(&mut *tx)
    .await?;
    Ok(())
}

const FAIL_JOB_SQL: &str =
    "UPDATE jobs SET status = 'failed', message = ?, finished_at = ?, updated_at = ?
     WHERE id = ? AND status IN ('queued', 'running')";
const CANCEL_QUEUED_SQL: &str =
    "UPDATE tasks SET state = 'cancelled' WHERE job_id = ? AND state = 'queued'";

pub(crate) async fn fail_job(
    tx: &mut SqliteConnection,
    job_id: &str,
    message: &str,
    now: i64,
) -> ApiResult<()> {
    sqlx::query(FAIL_JOB_SQL)
        .bind(message)
        .bind(now)
        .bind(now)
        .bind(job_id)
        .execute(&mut *tx)
        .await?;
    sqlx::query(CANCEL_QUEUED_SQL)
        .bind(job_id)
        .execute(&mut *tx)
        .await?;
    Ok(())
}

/// [`fail_job`] as part of a batch.
fn push_fail_job(batch: &mut Batch, job_id: &str, message: &str, now: i64) {
    batch
        .sql(FAIL_JOB_SQL)
        .bind(message.to_string())
        .bind(now)
        .bind(now)
        .bind(job_id.to_string());
    batch.sql(CANCEL_QUEUED_SQL).bind(job_id.to_string());
}

/// Returns leases past their deadline to the queue (attempt + 1 at the next
/// claim), or declares their tasks dead after the job's max attempts.
/// Returns how many leases it took back.
async fn requeue_expired(ctx: &ApiContext, tx: &mut SqliteConnection, now: i64) -> ApiResult<u64> {
    let rows = sqlx::query(
        "SELECT t.id, t.job_id, t.attempts, j.max_attempts, j.status, t.seq
         FROM tasks t JOIN jobs j ON j.id = t.job_id
         WHERE t.state = 'leased' AND t.lease_deadline < ?",
    )
    .bind(now)
    .fetch_all(&mut *tx)
    .await?;
    let rescued = rows.len() as u64;
    for row in rows {
        let task_id: i64 = row.get(0);
        let job_id: String = row.get(1);
        let attempts: i64 = row.get(2);
        let max_attempts: i64 = row.get(3);
        let status: String = row.get(4);
        let seq: i64 = row.get(5);
        if status != "queued" && status != "running" {
            sqlx::query("UPDATE tasks SET state = 'cancelled', finished_at = ? WHERE id = ?")
                .bind(now)
                .bind(task_id)
                .execute(&mut *tx)
                .await?;
        } else if attempts >= max_attempts {
            let message = format!("lease expired on each of {attempts} attempts");
            sqlx::query(
                "UPDATE tasks SET state = 'dead', message = ?, finished_at = ? WHERE id = ?",
            )
            .bind(&message)
            .bind(now)
            .bind(task_id)
            .execute(&mut *tx)
            .await?;
            sqlx::query(
                "UPDATE jobs SET dead = dead + 1, tasks_finished = tasks_finished + 1, updated_at = ?
                 WHERE id = ?",
            )
            .bind(now)
            .bind(&job_id)
            .execute(&mut *tx)
            .await?;
            if seq == 0 {
                fail_job(tx, &job_id, &format!("initial solve: {message}"), now).await?;
            } else {
                finish_if_complete(tx, &job_id, now).await?;
            }
            ctx.metrics.dead_tasks.inc();
        } else {
            sqlx::query("UPDATE tasks SET state = 'queued', worker_id = NULL WHERE id = ?")
                .bind(task_id)
                .execute(&mut *tx)
                .await?;
        }
    }
    ctx.metrics.rescued_leases.add(rescued);
    Ok(rescued)
}

/// Tasks each job keeps queued or leased: enough for every thread of every
/// connected worker (times the outstanding factor), at least one.
fn desired_outstanding(ctx: &ApiContext) -> i64 {
    let (_, threads) = ctx.store.connected();
    (ctx.config.outstanding_factor as i64 * threads as i64).max(1)
}

/// Makes expansion tasks for every active job that has a point to expand
/// from, up to the desired number outstanding and never past its target.
async fn top_up(
    ctx: &ApiContext,
    tx: &mut SqliteConnection,
    runtimes: &mut HashMap<String, JobRuntime>,
    now: i64,
) -> ApiResult<u64> {
    let jobs: Vec<(String, i64, i64, i64)> = sqlx::query_as(
        "SELECT id, iterations, tasks_created, tasks_finished FROM jobs
         WHERE status IN ('queued', 'running') AND accepted > 0 AND tasks_created < iterations",
    )
    .fetch_all(&mut *tx)
    .await?;
    let mut created = 0;
    for (job_id, iterations, tasks_created, tasks_finished) in jobs {
        created += top_up_job(
            ctx,
            tx,
            runtimes,
            &job_id,
            iterations,
            tasks_created,
            tasks_finished,
            now,
        )
        .await?;
    }
    Ok(created)
}

/// Tops up one active job from its counters: every task of an active job
/// that is not finished is queued or leased, so created - finished is what
/// is outstanding.
#[allow(clippy::too_many_arguments)]
async fn top_up_job(
    ctx: &ApiContext,
    tx: &mut SqliteConnection,
    runtimes: &mut HashMap<String, JobRuntime>,
    job_id: &str,
    iterations: i64,
    tasks_created: i64,
    tasks_finished: i64,
    now: i64,
) -> ApiResult<u64> {
    let rt = runtime(tx, runtimes, job_id).await?;
    let made = plan_tasks(ctx, rt, iterations, tasks_created, tasks_finished);
    if made.is_empty() {
        return Ok(0);
    }
    insert_tasks(tx, job_id, tasks_created, tasks_finished, &made, now).await?;
    sqlx::query("UPDATE jobs SET tasks_created = tasks_created + ?, updated_at = ? WHERE id = ?")
        .bind(made.len() as i64)
        .bind(now)
        .bind(job_id)
        .execute(&mut *tx)
        .await?;
    Ok(made.len() as u64)
}

/// The tasks a job should get now: up to the desired number outstanding,
/// never past its target.
fn plan_tasks(
    ctx: &ApiContext,
    rt: &mut JobRuntime,
    iterations: i64,
    tasks_created: i64,
    tasks_finished: i64,
) -> Vec<(TaskSpec, Option<u64>)> {
    let outstanding = tasks_created - tasks_finished;
    let n = (desired_outstanding(ctx) - outstanding).min(iterations - tasks_created);
    (0..n.max(0)).map_while(|_| rt.next_task()).collect()
}

async fn insert_tasks(
    tx: &mut SqliteConnection,
    job_id: &str,
    first_seq: i64,
    planned_after: i64,
    made: &[(TaskSpec, Option<u64>)],
    now: i64,
) -> ApiResult<()> {
    let mut batch = Batch::default();
    push_tasks(&mut batch, job_id, first_seq, planned_after, made, now)?;
    batch.run(tx).await?;
    Ok(())
}

/// The INSERT of `made` (seq from `first_seq` on, planned when the job had
/// finished `planned_after` tasks) as one statement of `batch`; nothing when
/// `made` is empty.
fn push_tasks(
    batch: &mut Batch,
    job_id: &str,
    first_seq: i64,
    planned_after: i64,
    made: &[(TaskSpec, Option<u64>)],
    now: i64,
) -> ApiResult<()> {
    if made.is_empty() {
        return Ok(());
    }
    // Rows per statement, far below SQLite's limit on bound values.
    const ROWS: usize = 500;
    for (c, chunk) in made.chunks(ROWS).enumerate() {
        let mut sql = String::from(
            "INSERT INTO tasks (job_id, seq, spec, warm_point, state, created_at, planned_after) VALUES ",
        );
        for i in 0..chunk.len() {
            sql.push_str(if i == 0 { "" } else { ", " });
            sql.push_str("(?, ?, ?, ?, 'queued', ?, ?)");
        }
        batch.sql(&sql);
        for (i, (spec, warm_point)) in chunk.iter().enumerate() {
            batch
                .bind(job_id.to_string())
                .bind(first_seq + (c * ROWS + i) as i64)
                .bind(serde_json::to_string(spec)?)
                .bind(warm_point.map(|p| p as i64))
                .bind(now)
                .bind(planned_after);
        }
    }
    Ok(())
}

/// Drops the in-memory state of jobs that are no longer active (finished,
/// failed, cancelled or deleted): a finished job's hull is rebuilt from its
/// points when it is read, and is not kept.
async fn evict_inactive(
    tx: &mut SqliteConnection,
    runtimes: &mut HashMap<String, JobRuntime>,
) -> ApiResult<()> {
    if runtimes.is_empty() {
        return Ok(());
    }
    let active: HashSet<String> =
        sqlx::query_scalar("SELECT id FROM jobs WHERE status IN ('queued', 'running')")
            .fetch_all(&mut *tx)
            .await?
            .into_iter()
            .collect();
    runtimes.retain(|id, _| active.contains(id));
    Ok(())
}

/// One pass of the sweeper: expired leases back to the queue, queues topped
/// up, the state of inactive jobs dropped.
pub async fn sweep(ctx: &ApiContext) -> ApiResult<u64> {
    let now = now_ms();
    let (rescued, created) = write_tx!(ctx, |tx, runtimes| {
        let rescued = requeue_expired(ctx, tx, now).await?;
        let created = top_up(ctx, tx, runtimes, now).await?;
        evict_inactive(tx, runtimes).await?;
        (rescued, created)
    })?;
    if rescued + created > 0 {
        ctx.store.work_available.notify_waiters();
    }
    Ok(rescued)
}

/// Runs the sweeper until the process ends.
pub async fn run_sweeper(ctx: ApiContext) {
    let period = Duration::from_millis(ctx.config.sweep_interval_ms);
    loop {
        tokio::time::sleep(period).await;
        if let Err(e) = sweep(&ctx).await {
            tracing::warn!(error = %e, "lease sweep failed");
        }
    }
}

/// Leases up to `capacity` queued tasks to `worker_id`, waiting up to
/// `wait` for work to appear when none is queued.
pub async fn claim(
    ctx: &ApiContext,
    worker_id: &str,
    capacity: u32,
    threads: Option<u32>,
    wait: Duration,
) -> ApiResult<Vec<ClaimedTask>> {
    let deadline = tokio::time::Instant::now() + wait;
    loop {
        ctx.store.worker_seen(worker_id, threads.or(Some(capacity)));
        // Registered before looking, so a wake-up between the look and the
        // wait is not lost.
        let notified = ctx.store.work_available.notified();
        tokio::pin!(notified);
        notified.as_mut().enable();
        let claimed = claim_once(ctx, worker_id, capacity).await?;
        if !claimed.is_empty() || tokio::time::Instant::now() >= deadline {
            return Ok(claimed);
        }
        let _ = tokio::time::timeout_at(deadline, notified).await;
    }
}

/// Queued tasks of active jobs, oldest first.
macro_rules! queued_sql {
    () => {
        "SELECT t.id, t.job_id, t.spec, t.warm_point, t.attempts, j.scenario_hash, j.status, p.trajectory
         FROM tasks t JOIN jobs j ON j.id = t.job_id
         LEFT JOIN points p ON p.job_id = t.job_id AND p.pid = t.warm_point
         WHERE t.state = 'queued' AND j.status IN ('queued', 'running')
         ORDER BY t.id LIMIT ?"
    };
}

/// The queued tasks a claim of `limit` gets; `begin` sends the
/// transaction's `BEGIN IMMEDIATE` along with the query.
async fn queued(
    conn: &mut SqliteConnection,
    limit: u32,
    begin: bool,
) -> ApiResult<Vec<sqlx::sqlite::SqliteRow>> {
    let sql = if begin {
        concat!("BEGIN IMMEDIATE;\n", queued_sql!())
    } else {
        queued_sql!()
    };
    Ok(sqlx::query(sql)
        .bind(limit as i64)
        .fetch_all(&mut *conn)
        .await?)
}

async fn claim_once(
    ctx: &ApiContext,
    worker_id: &str,
    capacity: u32,
) -> ApiResult<Vec<ClaimedTask>> {
    let now = now_ms();
    let check_leases = ctx.store.due_for_lease_check(now);
    let mut writer = ctx.store.writer().await;
    let claimed = claim_in(ctx, &mut writer, worker_id, capacity, now, check_leases).await;
    if claimed.is_err() {
        writer.settle().await;
    }
    drop(writer);
    let claimed = claimed?;
    ctx.metrics.claimed_tasks.add(claimed.len() as u64);
    Ok(claimed)
}

/// A claim as one transaction in two round trips to the SQLite thread
/// (three when it looks for expired leases, more when it tops queues up).
async fn claim_in(
    ctx: &ApiContext,
    writer: &mut Writer,
    worker_id: &str,
    capacity: u32,
    now: i64,
    check_leases: bool,
) -> ApiResult<Vec<ClaimedTask>> {
    let lease_ms = ctx.config.lease_seconds as i64 * 1000;
    writer.unfinished = true;
    let Writer { conn, runtimes, .. } = &mut *writer;
    let mut rows = if check_leases {
        sqlx::raw_sql("BEGIN IMMEDIATE").execute(&mut *conn).await?;
        requeue_expired(ctx, conn, now).await?;
        queued(conn, capacity, false).await?
    } else {
        queued(conn, capacity, true).await?
    };
    // Results top the queues up; a claim does too when it finds them
    // short (a new worker, or the first expansion of a job).
    if rows.len() < capacity as usize && top_up(ctx, conn, runtimes, now).await? > 0 {
        rows = queued(conn, capacity, false).await?;
    }
    let mut batch = Batch::default();
    let mut started: Vec<String> = Vec::new();
    let mut claimed = Vec::with_capacity(rows.len());
    for row in rows {
        let task_id: i64 = row.get(0);
        let job_id: String = row.get(1);
        let spec: String = row.get(2);
        let warm_point: Option<i64> = row.get(3);
        let attempts: i64 = row.get(4);
        let scenario_hash: String = row.get(5);
        let job_status: String = row.get(6);
        let token = uuid::Uuid::new_v4().to_string();
        let lease_deadline = now + lease_ms;
        batch
            .sql(
                "UPDATE tasks SET state = 'leased', attempts = attempts + 1, attempt_token = ?,
                        worker_id = ?, leased_at = ?, lease_deadline = ?
                 WHERE id = ?",
            )
            .bind(token.clone())
            .bind(worker_id.to_string())
            .bind(now)
            .bind(lease_deadline)
            .bind(task_id);
        if job_status == "queued" && !started.contains(&job_id) {
            batch
                .sql(
                    "UPDATE jobs SET status = 'running', started_at = COALESCE(started_at, ?), updated_at = ?
                     WHERE id = ? AND status = 'queued'",
                )
                .bind(now)
                .bind(now)
                .bind(job_id.clone());
            started.push(job_id.clone());
        }
        let warm_text: Option<String> = row.get(7);
        let warm_start = match (warm_point, warm_text) {
            (Some(_), Some(text)) => Some(serde_json::from_str::<Trajectory>(&text)?),
            (Some(pid), None) => {
                return Err(ApiError::Internal(anyhow::anyhow!(
                    "task {task_id} warm-starts from missing point {pid}"
                )))
            }
            (None, _) => None,
        };
        claimed.push(ClaimedTask {
            task_id,
            job_id,
            attempt: attempts as u32 + 1,
            attempt_token: token,
            lease_deadline: rfc3339(lease_deadline),
            lease_seconds: ctx.config.lease_seconds,
            scenario_hash,
            task: ExpansionTask {
                spec: serde_json::from_str(&spec)?,
                warm_start,
                warm_point: warm_point.map(|p| p as u64),
            },
        });
    }
    batch.commit(writer).await?;
    Ok(claimed)
}

/// The lease row a heartbeat, result or release refers to.
struct Lease {
    job_id: String,
    state: String,
    token: Option<String>,
    deadline: Option<i64>,
    leased_at: Option<i64>,
    worker_id: Option<String>,
    seq: i64,
    spec: String,
    job_status: String,
    iterations: i64,
    tasks_created: i64,
    tasks_finished: i64,
}

macro_rules! lease_sql {
    () => {
        "SELECT t.job_id, t.state, t.attempt_token, t.lease_deadline, t.leased_at, t.worker_id,
                t.seq, t.spec, j.status, j.iterations, j.tasks_created, j.tasks_finished
         FROM tasks t JOIN jobs j ON j.id = t.job_id WHERE t.id = ?"
    };
}

/// The lease of `task_id`; `begin` sends the transaction's
/// `BEGIN IMMEDIATE` along with the query.
async fn lease(tx: &mut SqliteConnection, task_id: i64, begin: bool) -> ApiResult<Lease> {
    let sql = if begin {
        concat!("BEGIN IMMEDIATE;\n", lease_sql!())
    } else {
        lease_sql!()
    };
    let row = sqlx::query(sql)
        .bind(task_id)
        .fetch_all(&mut *tx)
        .await?
        .pop()
        .ok_or_else(|| ApiError::NotFound(format!("task {task_id}")))?;
    Ok(Lease {
        job_id: row.get(0),
        state: row.get(1),
        token: row.get(2),
        deadline: row.get(3),
        leased_at: row.get(4),
        worker_id: row.get(5),
        seq: row.get(6),
        spec: row.get(7),
        job_status: row.get(8),
        iterations: row.get(9),
        tasks_created: row.get(10),
        tasks_finished: row.get(11),
    })
}

impl Lease {
    fn job_active(&self) -> bool {
        self.job_status == "queued" || self.job_status == "running"
    }

    /// Why `token` does not hold this lease now, if it does not.
    fn refusal(&self, token: &str, now: i64) -> Option<ApiError> {
        if self.token.as_deref() != Some(token) {
            return Some(conflict(
                "stale_attempt",
                "the attempt token is not the task's current one",
            ));
        }
        if !self.job_active() {
            return Some(conflict(
                "job_finished",
                format!("the job is {}", self.job_status),
            ));
        }
        match self.state.as_str() {
            "leased" if self.deadline.is_some_and(|d| d < now) => Some(conflict(
                "lease_expired",
                "the lease expired before this request",
            )),
            "leased" => None,
            "queued" => Some(conflict(
                "lease_expired",
                "the lease expired and the task was requeued",
            )),
            other => Some(conflict("task_finished", format!("the task is {other}"))),
        }
    }
}

pub async fn heartbeat(ctx: &ApiContext, task_id: i64, token: &str) -> ApiResult<HeartbeatAck> {
    let now = now_ms();
    let lease_ms = ctx.config.lease_seconds as i64 * 1000;
    write_tx!(ctx, |tx, _runtimes| {
        let lease = lease(tx, task_id, false).await?;
        if let Some(worker) = &lease.worker_id {
            ctx.store.worker_seen(worker, None);
        }
        if lease.token.as_deref() == Some(token)
            && (!lease.job_active() || lease.state == "cancelled")
        {
            HeartbeatAck {
                cancelled: true,
                lease_deadline: None,
            }
        } else if let Some(refusal) = lease.refusal(token, now) {
            return Err(refusal);
        } else {
            let deadline = now + lease_ms;
            sqlx::query("UPDATE tasks SET lease_deadline = ? WHERE id = ?")
                .bind(deadline)
                .bind(task_id)
                .execute(&mut *tx)
                .await?;
            HeartbeatAck {
                cancelled: false,
                lease_deadline: Some(rfc3339(deadline)),
            }
        }
    })
}

/// Gives a lease back without using up an attempt (a worker shutting down).
pub async fn release(ctx: &ApiContext, task_id: i64, token: &str) -> ApiResult<()> {
    let now = now_ms();
    write_tx!(ctx, |tx, _runtimes| {
        let lease = lease(tx, task_id, false).await?;
        if let Some(refusal) = lease.refusal(token, now) {
            return Err(refusal);
        }
        sqlx::query(
            "UPDATE tasks SET state = 'queued', attempts = attempts - 1, attempt_token = NULL, worker_id = NULL
             WHERE id = ?",
        )
        .bind(task_id)
        .execute(&mut *tx)
        .await?;
    })?;
    ctx.store.work_available.notify_waiters();
    Ok(())
}

/// Checks a posted result against the task before anything is stored: the
/// server trusts nothing beyond what it can check.
pub fn validate_result(spec: &TaskSpec, result: &TaskResult) -> Result<(), Vec<FieldError>> {
    let mut errors = Vec::new();
    let finite3 = |p: &[f64; 3]| p.iter().all(|v| v.is_finite());
    if let Some(p) = &result.ignition_point {
        if !finite3(p) {
            errors.push(FieldError::new(
                "result.ignition_point",
                format!("{p:?}"),
                "must be finite",
            ));
        }
    }
    if !(result.stats.wall_s.is_finite() && result.stats.wall_s >= 0.0) {
        errors.push(FieldError::new(
            "result.stats.wall_s",
            result.stats.wall_s,
            "must be finite and >= 0",
        ));
    }
    if let Some(v) = result.support_value {
        if !v.is_finite() {
            errors.push(FieldError::new("result.support_value", v, "must be finite"));
        }
    }
    if result.outcome == Outcome::Accepted {
        match (&result.ignition_point, &result.trajectory) {
            (None, _) => errors.push(FieldError::new(
                "result.ignition_point",
                "null",
                "an accepted result needs its point",
            )),
            (_, None) => errors.push(FieldError::new(
                "result.trajectory",
                "null",
                "an accepted result needs its certificate",
            )),
            (Some(p), Some(traj)) => validate_trajectory(p, traj, &mut errors),
        }
        if matches!(spec, TaskSpec::Support { .. }) && result.support_value.is_none() {
            errors.push(FieldError::new(
                "result.support_value",
                "null",
                "an accepted support task reports its value",
            ));
        }
    }
    if errors.is_empty() {
        Ok(())
    } else {
        Err(errors)
    }
}

fn validate_trajectory(point: &[f64; 3], traj: &Trajectory, errors: &mut Vec<FieldError>) {
    let width = |rows: &[Vec<f64>]| rows.first().map_or(0, Vec::len);
    if let Err(e) = traj.validate(traj.x0.len(), width(&traj.thrust), width(&traj.fins)) {
        errors.push(FieldError::new("result.trajectory", "", e.to_string()));
        return;
    }
    if traj
        .states
        .first()
        .is_some_and(|row| row.len() != traj.x0.len())
    {
        errors.push(FieldError::new(
            "result.trajectory.states",
            "",
            "rows must be as long as x0",
        ));
    }
    if traj.t.len() != traj.nodes {
        errors.push(FieldError::new(
            "result.trajectory.t",
            traj.t.len(),
            format!("must hold one time per node ({})", traj.nodes),
        ));
    } else if traj.t.iter().any(|v| !v.is_finite()) || traj.t.windows(2).any(|w| w[1] < w[0]) {
        errors.push(FieldError::new(
            "result.trajectory.t",
            "",
            "times must be finite and non-decreasing",
        ));
    }
    let scale = point.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    // NaN is never close, so a non-finite point counts as far.
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * scale;
    let far = point
        .iter()
        .zip(traj.ignition_point.iter())
        .any(|(a, b)| !close(*a, *b));
    if far {
        errors.push(FieldError::new(
            "result.trajectory.ignition_point",
            format!("{:?}", traj.ignition_point),
            format!("differs from the result's ignition point {point:?}"),
        ));
    }
}

/// Applies a worker's result once: the task row, and for an accepted point
/// the points table, the hull and the volume history, all in one
/// transaction. A repeated or stale result changes nothing.
pub async fn submit_result(
    ctx: &ApiContext,
    task_id: i64,
    token: &str,
    result: TaskResult,
) -> ApiResult<ResultAck> {
    let now = now_ms();
    let mut writer = ctx.store.writer().await;
    let ack = result_in(ctx, &mut writer, task_id, token, &result, now).await;
    if ack.is_err() {
        writer.settle().await;
    }
    drop(writer);
    let ack = match ack? {
        Ok(ack) => ack,
        Err(refusal) => {
            ctx.store.work_available.notify_waiters();
            return Err(refusal);
        }
    };
    if ack.applied {
        ctx.store.work_available.notify_waiters();
    }
    Ok(ack)
}

/// A result as one transaction in two round trips to the SQLite thread:
/// the lease (with `BEGIN IMMEDIATE`), then every write and `COMMIT`.
/// `Ok(Err(refusal))`: refused, but after a committed requeue of expired
/// leases.
async fn result_in(
    ctx: &ApiContext,
    writer: &mut Writer,
    task_id: i64,
    token: &str,
    result: &TaskResult,
    now: i64,
) -> ApiResult<Result<ResultAck, ApiError>> {
    writer.unfinished = true;
    let lease = lease(&mut writer.conn, task_id, true).await?;
    if let Some(worker) = &lease.worker_id {
        ctx.store.worker_seen(worker, None);
    }
    if lease.token.as_deref() == Some(token) && lease.state == "done" {
        Batch::default().commit(writer).await?;
        return Ok(Ok(ResultAck {
            applied: false,
            reason: Some("already_recorded"),
            point_id: None,
            job_status: lease.job_status.clone(),
        }));
    }
    if let Some(refusal) = lease.refusal(token, now) {
        if matches!(
            refusal,
            ApiError::Conflict {
                reason: "lease_expired",
                ..
            }
        ) {
            let Writer { conn, runtimes, .. } = &mut *writer;
            requeue_expired(ctx, conn, now).await?;
            top_up(ctx, conn, runtimes, now).await?;
            // The requeue is committed even though the result is refused.
            Batch::default().commit(writer).await?;
            return Ok(Err(refusal));
        }
        return Err(refusal);
    }
    let spec: TaskSpec = serde_json::from_str(&lease.spec)?;
    validate_result(&spec, result).map_err(ApiError::Invalid)?;
    Ok(Ok(apply_result(
        ctx, writer, task_id, &lease, &spec, result, now,
    )
    .await?))
}

#[allow(clippy::too_many_arguments)]
async fn apply_result(
    ctx: &ApiContext,
    writer: &mut Writer,
    task_id: i64,
    lease: &Lease,
    spec: &TaskSpec,
    result: &TaskResult,
    now: i64,
) -> ApiResult<ResultAck> {
    let job_id = lease.job_id.as_str();
    let message: Option<String> = result
        .message
        .as_ref()
        .map(|m| m.chars().take(4000).collect());
    let finished = lease.tasks_finished + 1;
    let mut batch = Batch::default();
    batch
        .sql(
            "UPDATE tasks SET state = 'done', outcome = ?, message = ?, support_value = ?, scp_iterations = ?,
                    wall_s = ?, finished_at = ?, finish_seq = ?
             WHERE id = ?",
        )
        .bind(result.outcome.as_str())
        .bind(message.clone())
        .bind(result.support_value)
        .bind(result.stats.scp_iterations as i64)
        .bind(result.stats.wall_s)
        .bind(now)
        .bind(finished)
        .bind(task_id);
    // Loaded (when missing) before this result's writes are sent, so a
    // fresh load does not already hold this result.
    let Writer { conn, runtimes, .. } = &mut *writer;
    let rt = runtime(conn, runtimes, job_id).await?;
    let applied = rt.apply(
        spec,
        result.outcome,
        result.ignition_point,
        result.support_value,
    );
    let accepted = result.outcome == Outcome::Accepted;
    let point = match (applied.pid, result.ignition_point, &result.trajectory) {
        (Some(pid), Some(p), Some(traj)) => Some((pid as i64, p, serde_json::to_string(traj)?)),
        _ => None,
    };
    let volume = applied.volume;
    let gap = Some(applied.gap).filter(|g| g.is_finite());
    let initial_failed = lease.seq == 0 && !accepted;
    let completes = !initial_failed && finished >= lease.iterations;
    // Tasks to make now, from the hull with this point in it.
    let made = if initial_failed || completes {
        Vec::new()
    } else {
        plan_tasks(ctx, rt, lease.iterations, lease.tasks_created, finished)
    };
    // One statement for the job's counters, hull numbers, new tasks and,
    // when this was its last task, its completion.
    batch
        .sql(
            "UPDATE jobs SET tasks_finished = tasks_finished + 1, accepted = accepted + ?, volume = ?, gap = ?,
                    updated_at = ?, tasks_created = tasks_created + ?,
                    status = CASE WHEN ? = 1 AND status IN ('queued', 'running') THEN 'done' ELSE status END,
                    finished_at = CASE WHEN ? = 1 AND status IN ('queued', 'running') THEN ? ELSE finished_at END
             WHERE id = ?
             RETURNING status",
        )
        .bind(accepted as i64)
        .bind(volume)
        .bind(gap)
        .bind(now)
        .bind(made.len() as i64)
        .bind(completes as i64)
        .bind(completes as i64)
        .bind(now)
        .bind(job_id.to_string());
    push_tasks(
        &mut batch,
        job_id,
        lease.tasks_created,
        finished,
        &made,
        now,
    )?;
    let mut point_id = None;
    if let Some((pid, p, traj)) = point {
        batch
            .sql(
                "INSERT INTO points (job_id, pid, task_id, x, y, z, trajectory, created_at)
                 VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(job_id.to_string())
            .bind(pid)
            .bind(task_id)
            .bind(p[0])
            .bind(p[1])
            .bind(p[2])
            .bind(traj)
            .bind(now);
        batch
            .sql(
                "INSERT INTO volume_history (job_id, pid, tasks_finished, volume, gap, at)
                 VALUES (?, ?, ?, ?, ?, ?)",
            )
            .bind(job_id.to_string())
            .bind(pid)
            .bind(finished)
            .bind(volume)
            .bind(gap)
            .bind(now);
        point_id = Some(pid);
    }
    if initial_failed {
        let detail = message.as_deref().unwrap_or("no message");
        push_fail_job(
            &mut batch,
            job_id,
            &format!("initial solve {}: {detail}", result.outcome.as_str()),
            now,
        );
    }
    let rows = batch.commit(writer).await?;
    let mut job_status: String = rows
        .first()
        .map(|row| row.get(0))
        .ok_or_else(|| ApiError::Internal(anyhow::anyhow!("job {job_id} vanished")))?;
    if initial_failed {
        job_status = "failed".into();
    }
    if job_status != "queued" && job_status != "running" {
        writer.runtimes.remove(job_id);
    }
    if let Some(leased_at) = lease.leased_at {
        ctx.metrics
            .task_latency
            .observe((now - leased_at).max(0) as f64 / 1000.0);
    }
    ctx.metrics.results_applied.inc();
    Ok(ResultAck {
        applied: true,
        reason: None,
        point_id,
        job_status,
    })
}
