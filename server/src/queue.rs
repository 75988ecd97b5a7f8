//! The task queue: claims, heartbeats, results and releases of the work
//! protocol, the expired-lease sweeper, and the making of expansion tasks
//! from each job's hull. Every operation is one `BEGIN IMMEDIATE`
//! transaction on the writer connection; the job runtimes (hull, sampler)
//! change inside it and are dropped if it fails, so memory never runs ahead
//! of the database.

use crate::http::error::{ApiError, ApiResult, FieldError};
use crate::http::ApiContext;
use crate::runtime::{JobRuntime, NewTask};
use crate::store::{now_ms, rfc3339, Batch, Writer};
use const_format::concatcp;
use ignition_shared::protocol::{
    ClaimedTask, ConflictReason, HeartbeatResponse, JobStatus, ResultResponse, TaskState,
    ACTIVE_JOB_STATUSES,
};
use ignition_shared::trajectory::{CertificateShape, Trajectory, TrajectoryError, TrajectoryShape};
use ignition_shared::wire::{ExpansionTask, Outcome, TaskResult, TaskSpec};
use sqlx::{FromRow, SqliteConnection};
use std::collections::{HashMap, HashSet};
use std::time::Duration;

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

/// The job's runtime, loaded from the database when missing. A loaded
/// runtime holds only committed results (no caller has written one yet in
/// its transaction), so its snapshot is published for readers at once.
async fn runtime<'a>(
    ctx: &ApiContext,
    tx: &mut SqliteConnection,
    runtimes: &'a mut HashMap<String, JobRuntime>,
    job_id: &str,
) -> ApiResult<&'a mut JobRuntime> {
    if !runtimes.contains_key(job_id) {
        let mut loaded = JobRuntime::load(tx, job_id).await?;
        let results = loaded.reach.results() as u64;
        let gap = loaded.gap();
        ctx.store
            .snapshots
            .publish(job_id, loaded.snapshot(results, gap, None));
        runtimes.insert(job_id.to_string(), loaded);
    }
    Ok(runtimes.get_mut(job_id).expect("inserted above"))
}

/// Marks the job done once every task it will run has finished.
async fn finish_if_complete(tx: &mut SqliteConnection, job_id: &str, now: i64) -> ApiResult<()> {
    sqlx::query(FINISH_IF_COMPLETE_SQL)
        .bind(now)
        .bind(job_id)
        .execute(&mut *tx)
        .await?;
    Ok(())
}

const FINISH_IF_COMPLETE_SQL: &str = concatcp!(
    "UPDATE jobs SET status = ",
    JobStatus::Done.sql(),
    ", finished_at = ?1, updated_at = ?1
     WHERE id = ?2 AND status IN ",
    ACTIVE_JOB_STATUSES,
    " AND tasks_finished >= iterations"
);
const FAIL_JOB_SQL: &str = concatcp!(
    "UPDATE jobs SET status = ",
    JobStatus::Failed.sql(),
    ", message = ?, finished_at = ?, updated_at = ?
     WHERE id = ? AND status IN ",
    ACTIVE_JOB_STATUSES
);
const CANCEL_QUEUED_SQL: &str = concatcp!(
    "UPDATE tasks SET state = ",
    TaskState::Cancelled.sql(),
    " WHERE job_id = ? AND state = ",
    TaskState::Queued.sql()
);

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

/// A lease past its deadline, with what decides its fate.
#[derive(FromRow)]
struct ExpiredLease {
    task_id: i64,
    job_id: String,
    attempts: i64,
    max_attempts: i64,
    job_status: JobStatus,
    seq: i64,
}

// The state stays a literal: the partial index on leased tasks serves only
// statements that spell it.
const EXPIRED_LEASES_SQL: &str = concatcp!(
    "SELECT t.id AS task_id, t.job_id, t.attempts, j.max_attempts, j.status AS job_status, t.seq
     FROM tasks t JOIN jobs j ON j.id = t.job_id
     WHERE t.state = ",
    TaskState::Leased.sql(),
    " AND t.lease_deadline < ?"
);
const CANCEL_TASK_SQL: &str = concatcp!(
    "UPDATE tasks SET state = ",
    TaskState::Cancelled.sql(),
    ", finished_at = ? WHERE id = ?"
);
const DEAD_TASK_SQL: &str = concatcp!(
    "UPDATE tasks SET state = ",
    TaskState::Dead.sql(),
    ", message = ?, finished_at = ? WHERE id = ?"
);
const REQUEUE_TASK_SQL: &str = concatcp!(
    "UPDATE tasks SET state = ",
    TaskState::Queued.sql(),
    ", worker_id = NULL WHERE id = ?"
);

/// Returns leases past their deadline to the queue (attempt + 1 at the next
/// claim), or declares their tasks dead after the job's max attempts.
/// Returns how many leases it took back.
async fn requeue_expired(ctx: &ApiContext, tx: &mut SqliteConnection, now: i64) -> ApiResult<u64> {
    let rows: Vec<ExpiredLease> = sqlx::query_as(EXPIRED_LEASES_SQL)
        .bind(now)
        .fetch_all(&mut *tx)
        .await?;
    let rescued = rows.len() as u64;
    for ExpiredLease {
        task_id,
        job_id,
        attempts,
        max_attempts,
        job_status,
        seq,
    } in rows
    {
        if !job_status.is_active() {
            sqlx::query(CANCEL_TASK_SQL)
                .bind(now)
                .bind(task_id)
                .execute(&mut *tx)
                .await?;
        } else if attempts >= max_attempts {
            let message = format!("lease expired on each of {attempts} attempts");
            sqlx::query(DEAD_TASK_SQL)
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
            sqlx::query(REQUEUE_TASK_SQL)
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

/// An active job with a point to expand from and tasks still to make.
#[derive(FromRow)]
struct ExpandableJob {
    id: String,
    iterations: i64,
    tasks_created: i64,
    tasks_finished: i64,
}

const EXPANDABLE_JOBS_SQL: &str = concatcp!(
    "SELECT id, iterations, tasks_created, tasks_finished FROM jobs
     WHERE status IN ",
    ACTIVE_JOB_STATUSES,
    " AND accepted > 0 AND tasks_created < iterations"
);

/// Makes expansion tasks for every active job that has a point to expand
/// from, up to the desired number outstanding and never past its target.
async fn top_up(
    ctx: &ApiContext,
    tx: &mut SqliteConnection,
    runtimes: &mut HashMap<String, JobRuntime>,
    now: i64,
) -> ApiResult<u64> {
    let jobs: Vec<ExpandableJob> = sqlx::query_as(EXPANDABLE_JOBS_SQL)
        .fetch_all(&mut *tx)
        .await?;
    let mut created = 0;
    for ExpandableJob {
        id: job_id,
        iterations,
        tasks_created,
        tasks_finished,
    } in jobs
    {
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
    let rt = runtime(ctx, tx, runtimes, job_id).await?;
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
) -> Vec<NewTask> {
    let outstanding = tasks_created - tasks_finished;
    let n = (desired_outstanding(ctx) - outstanding).min(iterations - tasks_created);
    (0..n.max(0)).map_while(|_| rt.next_task()).collect()
}

async fn insert_tasks(
    tx: &mut SqliteConnection,
    job_id: &str,
    first_seq: i64,
    planned_after: i64,
    made: &[NewTask],
    now: i64,
) -> ApiResult<()> {
    let mut batch = Batch::default();
    push_tasks(&mut batch, job_id, first_seq, planned_after, made, now)?;
    batch.run(tx).await?;
    Ok(())
}

const TASK_VALUES_SQL: &str = concatcp!("(?, ?, ?, ?, ?, ", TaskState::Queued.sql(), ", ?, ?)");

/// The INSERT of `made` (seq from `first_seq` on, planned when the job had
/// finished `planned_after` tasks) as one statement of `batch`; nothing when
/// `made` is empty.
fn push_tasks(
    batch: &mut Batch,
    job_id: &str,
    first_seq: i64,
    planned_after: i64,
    made: &[NewTask],
    now: i64,
) -> ApiResult<()> {
    if made.is_empty() {
        return Ok(());
    }
    // Rows per statement, far below SQLite's limit on bound values.
    const ROWS: usize = 500;
    for (c, chunk) in made.chunks(ROWS).enumerate() {
        let mut sql = String::from(
            "INSERT INTO tasks (job_id, seq, spec, warm_point, warm_blend, state, created_at, planned_after) VALUES ",
        );
        for i in 0..chunk.len() {
            sql.push_str(if i == 0 { "" } else { ", " });
            sql.push_str(TASK_VALUES_SQL);
        }
        batch.sql(&sql);
        for (i, task) in chunk.iter().enumerate() {
            let blend = match &task.warm_blend {
                Some(parts) => Some(serde_json::to_string(parts)?),
                None => None,
            };
            batch
                .bind(job_id.to_string())
                .bind(first_seq + (c * ROWS + i) as i64)
                .bind(serde_json::to_string(&task.spec)?)
                .bind(task.warm_point as i64)
                .bind(blend)
                .bind(now)
                .bind(planned_after);
        }
    }
    Ok(())
}

/// Drops the in-memory state of jobs that are no longer active (finished,
/// failed, cancelled or deleted); their last snapshots move to the bounded
/// cache of finished jobs.
async fn evict_inactive(
    ctx: &ApiContext,
    tx: &mut SqliteConnection,
    runtimes: &mut HashMap<String, JobRuntime>,
) -> ApiResult<()> {
    const ACTIVE_JOBS_SQL: &str =
        concatcp!("SELECT id FROM jobs WHERE status IN ", ACTIVE_JOB_STATUSES);
    let active: HashSet<String> = sqlx::query_scalar(ACTIVE_JOBS_SQL)
        .fetch_all(&mut *tx)
        .await?
        .into_iter()
        .collect();
    runtimes.retain(|id, _| active.contains(id));
    ctx.store.snapshots.finish_all_but(&active);
    Ok(())
}

/// One pass of the sweeper: expired leases back to the queue, queues topped
/// up, the state of inactive jobs dropped.
pub async fn sweep(ctx: &ApiContext) -> ApiResult<u64> {
    let now = now_ms();
    let (rescued, created) = write_tx!(ctx, |tx, runtimes| {
        let rescued = requeue_expired(ctx, tx, now).await?;
        let created = top_up(ctx, tx, runtimes, now).await?;
        evict_inactive(ctx, tx, runtimes).await?;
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

/// A queued task of an active job, with the certificate it warm-starts
/// from.
#[derive(FromRow)]
struct QueuedTask {
    id: i64,
    job_id: String,
    spec: String,
    warm_point: Option<i64>,
    warm_blend: Option<String>,
    attempts: i64,
    scenario_hash: String,
    job_status: JobStatus,
    warm_trajectory: Option<String>,
}

/// Queued tasks of active jobs, oldest first.
const QUEUED_SQL: &str = concatcp!(
    "SELECT t.id, t.job_id, t.spec, t.warm_point, t.warm_blend, t.attempts, j.scenario_hash, j.status AS job_status,
            p.trajectory AS warm_trajectory
     FROM tasks t JOIN jobs j ON j.id = t.job_id
     LEFT JOIN points p ON p.job_id = t.job_id AND p.pid = t.warm_point
     WHERE t.state = ",
    TaskState::Queued.sql(),
    " AND j.status IN ",
    ACTIVE_JOB_STATUSES,
    " ORDER BY t.id LIMIT ?"
);
const BEGIN_QUEUED_SQL: &str = concatcp!("BEGIN IMMEDIATE;\n", QUEUED_SQL);

/// The queued tasks a claim of `limit` gets; `begin` sends the
/// transaction's `BEGIN IMMEDIATE` along with the query.
async fn queued(
    conn: &mut SqliteConnection,
    limit: u32,
    begin: bool,
) -> ApiResult<Vec<QueuedTask>> {
    let sql = if begin { BEGIN_QUEUED_SQL } else { QUEUED_SQL };
    Ok(sqlx::query_as(sql)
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

const LEASE_TASK_SQL: &str = concatcp!(
    "UPDATE tasks SET state = ",
    TaskState::Leased.sql(),
    ", attempts = attempts + 1, attempt_token = ?, worker_id = ?, leased_at = ?, lease_deadline = ?
     WHERE id = ?"
);
const START_JOB_SQL: &str = concatcp!(
    "UPDATE jobs SET status = ",
    JobStatus::Running.sql(),
    ", started_at = COALESCE(started_at, ?), updated_at = ?
     WHERE id = ? AND status = ",
    JobStatus::Queued.sql()
);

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
    for QueuedTask {
        id: task_id,
        job_id,
        spec,
        warm_point,
        warm_blend,
        attempts,
        scenario_hash,
        job_status,
        warm_trajectory,
    } in rows
    {
        let token = uuid::Uuid::new_v4().to_string();
        let lease_deadline = now + lease_ms;
        batch
            .sql(LEASE_TASK_SQL)
            .bind(token.clone())
            .bind(worker_id.to_string())
            .bind(now)
            .bind(lease_deadline)
            .bind(task_id);
        if job_status == JobStatus::Queued && !started.contains(&job_id) {
            batch
                .sql(START_JOB_SQL)
                .bind(now)
                .bind(now)
                .bind(job_id.clone());
            started.push(job_id.clone());
        }
        let warm_start = match (warm_point, warm_trajectory, warm_blend) {
            (Some(_), _, Some(blend)) => {
                Some(blended_warm_start(&mut *conn, task_id, &job_id, &blend).await?)
            }
            (Some(_), Some(text), None) => Some(serde_json::from_str::<Trajectory>(&text)?),
            (Some(pid), None, None) => {
                return Err(ApiError::Internal(anyhow::anyhow!(
                    "task {task_id} warm-starts from missing point {pid}"
                )))
            }
            (None, _, _) => None,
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

/// A stored point's certificate.
#[derive(FromRow)]
struct StoredCertificate {
    pid: i64,
    trajectory: String,
}

/// The warm start of a task that blends certificates (`blend`, its
/// stored `[pid, weight]` pairs), from the job's stored points, read in
/// one query.
async fn blended_warm_start(
    conn: &mut SqliteConnection,
    task_id: i64,
    job_id: &str,
    blend: &str,
) -> ApiResult<Trajectory> {
    let parts: Vec<(i64, f64)> = serde_json::from_str(blend)?;
    let mut query = sqlx::QueryBuilder::new("SELECT pid, trajectory FROM points WHERE job_id = ");
    query.push_bind(job_id).push(" AND pid IN (");
    let mut pids = query.separated(", ");
    for &(pid, _) in &parts {
        pids.push_bind(pid);
    }
    query.push(")");
    let rows: Vec<StoredCertificate> = query.build_query_as().fetch_all(&mut *conn).await?;
    let mut certificates = Vec::with_capacity(parts.len());
    for &(pid, weight) in &parts {
        let Some(stored) = rows.iter().find(|r| r.pid == pid) else {
            return Err(ApiError::Internal(anyhow::anyhow!(
                "task {task_id} warm-starts from missing point {pid}"
            )));
        };
        certificates.push((
            serde_json::from_str::<Trajectory>(&stored.trajectory)?,
            weight,
        ));
    }
    let parts: Vec<(&Trajectory, f64)> = certificates.iter().map(|(t, w)| (t, *w)).collect();
    Trajectory::blend(&parts)
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("task {task_id}: warm start: {e}")))
}

/// The lease row a heartbeat, result or release refers to.
#[derive(FromRow)]
struct Lease {
    job_id: String,
    state: TaskState,
    #[sqlx(rename = "attempt_token")]
    token: Option<String>,
    #[sqlx(rename = "lease_deadline")]
    deadline: Option<i64>,
    leased_at: Option<i64>,
    worker_id: Option<String>,
    /// Claims of the task so far, this one included.
    attempts: i64,
    seq: i64,
    spec: String,
    job_status: JobStatus,
    iterations: i64,
    target_gap: Option<f64>,
    tasks_created: i64,
    tasks_finished: i64,
}

const LEASE_SQL: &str =
    "SELECT t.job_id, t.state, t.attempt_token, t.lease_deadline, t.leased_at, t.worker_id,
        t.attempts, t.seq, t.spec, j.status AS job_status, j.iterations, j.target_gap,
        j.tasks_created, j.tasks_finished
 FROM tasks t JOIN jobs j ON j.id = t.job_id WHERE t.id = ?";
const BEGIN_LEASE_SQL: &str = concatcp!("BEGIN IMMEDIATE;\n", LEASE_SQL);

/// The lease of `task_id`; `begin` sends the transaction's
/// `BEGIN IMMEDIATE` along with the query.
async fn lease(tx: &mut SqliteConnection, task_id: i64, begin: bool) -> ApiResult<Lease> {
    let sql = if begin { BEGIN_LEASE_SQL } else { LEASE_SQL };
    sqlx::query_as(sql)
        .bind(task_id)
        .fetch_all(&mut *tx)
        .await?
        .pop()
        .ok_or_else(|| ApiError::NotFound(format!("task {task_id}")))
}

impl Lease {
    /// Why `token` does not hold this lease now, if it does not.
    fn refusal(&self, token: &str, now: i64) -> Option<ApiError> {
        if self.token.as_deref() != Some(token) {
            return Some(ApiError::conflict(
                ConflictReason::StaleAttempt,
                "the attempt token is not the task's current one",
            ));
        }
        if !self.job_status.is_active() {
            return Some(ApiError::conflict(
                ConflictReason::JobFinished,
                format!("the job is {}", self.job_status),
            ));
        }
        match self.state {
            TaskState::Leased if self.deadline.is_some_and(|d| d < now) => {
                Some(ApiError::conflict(
                    ConflictReason::LeaseExpired,
                    "the lease expired before this request",
                ))
            }
            TaskState::Leased => None,
            TaskState::Queued => Some(ApiError::conflict(
                ConflictReason::LeaseExpired,
                "the lease expired and the task was requeued",
            )),
            other => Some(ApiError::conflict(
                ConflictReason::TaskFinished,
                format!("the task is {other}"),
            )),
        }
    }
}

pub async fn heartbeat(
    ctx: &ApiContext,
    task_id: i64,
    token: &str,
) -> ApiResult<HeartbeatResponse> {
    let now = now_ms();
    let lease_ms = ctx.config.lease_seconds as i64 * 1000;
    write_tx!(ctx, |tx, _runtimes| {
        let lease = lease(tx, task_id, false).await?;
        if let Some(worker) = &lease.worker_id {
            ctx.store.worker_seen(worker, None);
        }
        if lease.token.as_deref() == Some(token)
            && (!lease.job_status.is_active() || lease.state == TaskState::Cancelled)
        {
            HeartbeatResponse {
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
            HeartbeatResponse {
                cancelled: false,
                lease_deadline: Some(rfc3339(deadline)),
            }
        }
    })
}

const RELEASE_SQL: &str = concatcp!(
    "UPDATE tasks SET state = ",
    TaskState::Queued.sql(),
    ", attempts = attempts - 1, attempt_token = NULL, worker_id = NULL WHERE id = ?"
);

/// Gives a lease back without using up an attempt (a worker shutting down).
pub async fn release(ctx: &ApiContext, task_id: i64, token: &str) -> ApiResult<()> {
    let now = now_ms();
    write_tx!(ctx, |tx, _runtimes| {
        let lease = lease(tx, task_id, false).await?;
        if let Some(refusal) = lease.refusal(token, now) {
            return Err(refusal);
        }
        sqlx::query(RELEASE_SQL)
            .bind(task_id)
            .execute(&mut *tx)
            .await?;
    })?;
    ctx.store.work_available.notify_waiters();
    Ok(())
}

/// Checks a posted result against the task before anything is stored: the
/// server trusts nothing beyond what it can check.
pub fn validate_result(
    spec: &TaskSpec,
    certificate: Option<&CertificateShape>,
    result: &TaskResult,
) -> Result<(), Vec<FieldError>> {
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
    if let Some(n) = result.support_normal {
        let length = ignition_shared::scalar::norm(n);
        if !matches!(spec, TaskSpec::Ray { .. }) {
            errors.push(FieldError::new(
                "result.support_normal",
                format!("{n:?}"),
                "only a ray task reports a supporting normal",
            ));
        } else if !(length.is_finite() && (length - 1.0).abs() <= 1e-6) {
            errors.push(FieldError::new(
                "result.support_normal",
                format!("{n:?}"),
                "must be a finite unit vector",
            ));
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
            (Some(p), Some(traj)) => validate_trajectory(p, traj, certificate, &mut errors),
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

/// The certificate of an accepted result: the job's shape (or, without
/// one, consistent with itself), times on the grid, ending at the point.
fn validate_trajectory(
    point: &[f64; 3],
    traj: &Trajectory,
    certificate: Option<&CertificateShape>,
    errors: &mut Vec<FieldError>,
) {
    let width = |rows: &[Vec<f64>]| rows.first().map_or(0, Vec::len);
    let checked = match certificate {
        Some(shape) => shape.check(traj),
        None => traj.validate(&TrajectoryShape {
            nx: traj.x0.len(),
            n_thrust: width(&traj.thrust),
            n_fins: width(&traj.fins),
        }),
    };
    if let Err(TrajectoryError::Field { field, reason }) = checked {
        errors.push(FieldError::new(
            format!("result.trajectory.{field}"),
            "",
            reason,
        ));
        return;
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
/// Records `result` of the claim `token`, computed by the build labelled
/// `build` (stored with an accepted point).
pub async fn submit_result(
    ctx: &ApiContext,
    task_id: i64,
    token: &str,
    result: TaskResult,
    build: &str,
) -> ApiResult<ResultResponse> {
    let now = now_ms();
    let mut writer = ctx.store.writer().await;
    let ack = result_in(ctx, &mut writer, task_id, token, &result, build, now).await;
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
    build: &str,
    now: i64,
) -> ApiResult<Result<ResultResponse, ApiError>> {
    writer.unfinished = true;
    let lease = lease(&mut writer.conn, task_id, true).await?;
    if let Some(worker) = &lease.worker_id {
        ctx.store.worker_seen(worker, None);
    }
    if lease.token.as_deref() == Some(token) && lease.state == TaskState::Done {
        Batch::default().commit(writer).await?;
        return Ok(Ok(ResultResponse {
            applied: false,
            reason: Some(ConflictReason::AlreadyRecorded),
            point_id: None,
            job_status: lease.job_status,
        }));
    }
    if let Some(refusal) = lease.refusal(token, now) {
        if matches!(
            refusal,
            ApiError::Conflict {
                reason: ConflictReason::LeaseExpired,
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
    let Writer { conn, runtimes, .. } = &mut *writer;
    let shape = runtime(ctx, conn, runtimes, &lease.job_id)
        .await?
        .certificate;
    validate_result(&spec, shape.as_ref(), result).map_err(ApiError::Invalid)?;
    Ok(Ok(apply_result(
        ctx, writer, task_id, &lease, &spec, result, build, now,
    )
    .await?))
}

const RECORD_RESULT_SQL: &str = concatcp!(
    "UPDATE tasks SET state = ",
    TaskState::Done.sql(),
    ", outcome = ?, message = ?, support_value = ?, normal_x = ?, normal_y = ?, normal_z = ?,
            scp_iterations = ?, wall_s = ?, finished_at = ?, finish_seq = ?
     WHERE id = ?"
);
const COUNT_RESULT_SQL: &str = concatcp!(
    "UPDATE jobs SET tasks_finished = tasks_finished + 1, accepted = accepted + ?, volume = ?, gap = ?,
            updated_at = ?, tasks_created = tasks_created + ?,
            status = CASE WHEN ? = 1 AND status IN ",
    ACTIVE_JOB_STATUSES,
    " THEN ",
    JobStatus::Done.sql(),
    " ELSE status END,
            finished_at = CASE WHEN ? = 1 AND status IN ",
    ACTIVE_JOB_STATUSES,
    " THEN ? ELSE finished_at END
     WHERE id = ?
     RETURNING status"
);

/// What the job's counter update returns.
#[derive(FromRow)]
struct CountedResult {
    status: JobStatus,
}

#[allow(clippy::too_many_arguments)]
async fn apply_result(
    ctx: &ApiContext,
    writer: &mut Writer,
    task_id: i64,
    lease: &Lease,
    spec: &TaskSpec,
    result: &TaskResult,
    build: &str,
    now: i64,
) -> ApiResult<ResultResponse> {
    let job_id = lease.job_id.as_str();
    let message: Option<String> = result
        .message
        .as_ref()
        .map(|m| m.chars().take(4000).collect());
    let finished = lease.tasks_finished + 1;
    let mut batch = Batch::default();
    batch
        .sql(RECORD_RESULT_SQL)
        .bind(result.outcome)
        .bind(message.clone())
        .bind(result.support_value)
        .bind(result.support_normal.map(|n| n[0]))
        .bind(result.support_normal.map(|n| n[1]))
        .bind(result.support_normal.map(|n| n[2]))
        .bind(result.stats.scp_iterations as i64)
        .bind(result.stats.wall_s)
        .bind(now)
        .bind(finished)
        .bind(task_id);
    // Loaded (when missing) before this result's writes are sent, so a
    // fresh load does not already hold this result.
    let Writer { conn, runtimes, .. } = &mut *writer;
    let rt = runtime(ctx, conn, runtimes, job_id).await?;
    let applied = rt.apply(spec, result);
    let accepted = result.outcome == Outcome::Accepted;
    let point = match (applied.pid, result.ignition_point, &result.trajectory) {
        (Some(pid), Some(p), Some(traj)) => Some((pid as i64, p, serde_json::to_string(traj)?)),
        _ => None,
    };
    let volume = applied.volume;
    let gap = Some(applied.gap).filter(|g| g.is_finite());
    let initial_failed = lease.seq == 0 && !accepted;
    let gap_reached = lease
        .target_gap
        .is_some_and(|target| gap.is_some_and(|g| g <= target));
    let completes = !initial_failed && (finished >= lease.iterations || gap_reached);
    // Tasks to make now, from the hull with this point in it.
    let made = if initial_failed || completes {
        Vec::new()
    } else {
        plan_tasks(ctx, rt, lease.iterations, lease.tasks_created, finished)
    };
    // One statement for the job's counters, hull numbers, new tasks and,
    // when this was its last task, its completion.
    batch
        .sql(COUNT_RESULT_SQL)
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
                "INSERT INTO points (job_id, pid, task_id, x, y, z, trajectory, created_at,
                    worker_id, build, attempt, scp_iterations, solve_s, landing_miss_m,
                    worst_path, worst_path_relative)
                 VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(job_id.to_string())
            .bind(pid)
            .bind(task_id)
            .bind(p[0])
            .bind(p[1])
            .bind(p[2])
            .bind(traj)
            .bind(now)
            .bind(lease.worker_id.clone())
            .bind(build.to_string())
            .bind(lease.attempts)
            .bind(result.stats.scp_iterations as i64)
            .bind(result.stats.wall_s)
            .bind(result.stats.landing_miss_m)
            .bind(result.stats.worst_path.clone())
            .bind(result.stats.worst_path_relative);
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
    if completes && finished < lease.iterations {
        // Done early (the target gap): what is queued will not run, and a
        // leased task's result is refused as for a finished job.
        batch.sql(CANCEL_QUEUED_SQL).bind(job_id.to_string());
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
    // Committed: readers may see it now.
    if let Some(rt) = writer.runtimes.get_mut(job_id) {
        let snapshots = &ctx.store.snapshots;
        let shape = if applied.hull_grew {
            None
        } else {
            snapshots.shape(job_id)
        };
        snapshots.publish(job_id, rt.snapshot(finished as u64, gap, shape));
    }
    let mut job_status = match rows.first() {
        Some(row) => CountedResult::from_row(row)?.status,
        None => return Err(ApiError::Internal(anyhow::anyhow!("job {job_id} vanished"))),
    };
    if initial_failed {
        job_status = JobStatus::Failed;
    }
    if !job_status.is_active() {
        writer.runtimes.remove(job_id);
        ctx.store.snapshots.finish(job_id);
    }
    if let Some(leased_at) = lease.leased_at {
        ctx.metrics
            .task_latency
            .observe((now - leased_at).max(0) as f64 / 1000.0);
    }
    ctx.metrics.results_applied.inc();
    Ok(ResultResponse {
        applied: true,
        reason: None,
        point_id: point_id.map(|pid: i64| pid as u64),
        job_status,
    })
}
