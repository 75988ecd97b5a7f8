//! Jobs: submission (scenario and settings validation), status and progress
//! views, cancellation, deletion, and the result views (hull, points,
//! volume history, trajectories).

use crate::http::error::{ApiError, ApiResult, FieldError};
use crate::http::ApiContext;
use crate::queue::write_tx;
use crate::runtime::{parse_sampler, JobRuntime, SAMPLER_NAMES};
use crate::store::{now_ms, rfc3339, Writer};
use ignition_shared::scenario::{Scenario, ScenarioError};
use ignition_shared::wire::{Objective, Outcome, TaskSpec};
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use sqlx::{Row, SqlitePool};
use std::collections::HashSet;

/// Body of `POST /v1/jobs`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateJob {
    /// A scenario object, or `{"bundled": NAME}`.
    pub scenario: Value,
    #[serde(default)]
    pub settings: Value,
}

/// Validated job settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JobSettings {
    /// Tasks the job runs, the initial min-fuel solve included.
    pub iterations: u64,
    pub sampler: String,
    pub seed: u64,
    pub max_attempts: u32,
}

pub const DEFAULT_ITERATIONS: u64 = 100;
pub const DEFAULT_SAMPLER: &str = "facet";
const MAX_ATTEMPTS_LIMIT: u64 = 100;

fn parse_settings(
    value: &Value,
    max_iterations: u64,
    default_attempts: u32,
) -> Result<JobSettings, Vec<FieldError>> {
    let mut settings = JobSettings {
        iterations: DEFAULT_ITERATIONS.min(max_iterations),
        sampler: DEFAULT_SAMPLER.into(),
        seed: 0,
        max_attempts: default_attempts,
    };
    let empty = Map::new();
    let map = match value {
        Value::Null => &empty,
        Value::Object(map) => map,
        other => {
            return Err(vec![FieldError::new(
                "settings",
                other,
                "must be an object",
            )]);
        }
    };
    let mut errors = Vec::new();
    let integer =
        |key: &str, v: &Value, lo: u64, hi: u64, errors: &mut Vec<FieldError>| -> Option<u64> {
            match v.as_u64() {
                Some(n) if (lo..=hi).contains(&n) => Some(n),
                _ => {
                    errors.push(FieldError::new(
                        format!("settings.{key}"),
                        v,
                        format!("must be an integer from {lo} to {hi}"),
                    ));
                    None
                }
            }
        };
    for (key, v) in map {
        match key.as_str() {
            "iterations" => {
                if let Some(n) = integer(key, v, 1, max_iterations, &mut errors) {
                    settings.iterations = n;
                }
            }
            "seed" => {
                if let Some(n) = integer(key, v, 0, i64::MAX as u64, &mut errors) {
                    settings.seed = n;
                }
            }
            "max_attempts" => {
                if let Some(n) = integer(key, v, 1, MAX_ATTEMPTS_LIMIT, &mut errors) {
                    settings.max_attempts = n as u32;
                }
            }
            "sampler" => match v.as_str().filter(|s| parse_sampler(s).is_some()) {
                Some(s) => settings.sampler = s.into(),
                None => errors.push(FieldError::new(
                    "settings.sampler",
                    v,
                    format!("must be one of {}", SAMPLER_NAMES.join(", ")),
                )),
            },
            _ => errors.push(FieldError::new(
                format!("settings.{key}"),
                v,
                "unknown setting (known: iterations, sampler, seed, max_attempts)",
            )),
        }
    }
    if errors.is_empty() {
        Ok(settings)
    } else {
        Err(errors)
    }
}

/// The scenario of a submission and the name it is listed under.
fn parse_scenario(value: &Value) -> Result<(Scenario, String), Vec<FieldError>> {
    let Value::Object(map) = value else {
        return Err(vec![FieldError::new(
            "scenario",
            value,
            "must be a scenario object or {\"bundled\": NAME}",
        )]);
    };
    if let Some(name) = map.get("bundled") {
        if map.len() != 1 {
            return Err(vec![FieldError::new(
                "scenario",
                "",
                "`bundled` names a scenario and takes no other keys",
            )]);
        }
        let Some(name) = name.as_str() else {
            return Err(vec![FieldError::new(
                "scenario.bundled",
                name,
                "must be a string",
            )]);
        };
        return match Scenario::bundled(name) {
            Some(s) => Ok((s, name.to_string())),
            None => Err(vec![FieldError::new(
                "scenario.bundled",
                name,
                "no bundled scenario has this name",
            )]),
        };
    }
    // A table directory names files on the server's disk: a client must not
    // make the server (or its workers) read arbitrary paths.
    if let Some(dir) = value.get("tables").and_then(|t| t.get("dir")) {
        if !dir.is_null() {
            return Err(vec![FieldError::new(
                "scenario.tables.dir",
                dir.to_string(),
                "inline scenarios must use the embedded tables; a server-side path is not accepted",
            )]);
        }
    }
    match Scenario::from_json_value(value) {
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
        Err(other) => Err(vec![FieldError::new("scenario", "", other.to_string())]),
    }
}

/// Validates and stores a job with its initial task; returns its id.
pub async fn create(ctx: &ApiContext, body: CreateJob) -> ApiResult<String> {
    let scenario = parse_scenario(&body.scenario);
    let settings = parse_settings(
        &body.settings,
        ctx.config.max_iterations,
        ctx.config.max_attempts,
    );
    let ((scenario, name), settings) = match (scenario, settings) {
        (Ok(s), Ok(t)) => (s, t),
        (s, t) => {
            let mut errors = s.err().unwrap_or_default();
            errors.extend(t.err().unwrap_or_default());
            return Err(ApiError::Invalid(errors));
        }
    };
    let hash = scenario.content_hash();
    let document = scenario.to_json_value().to_string();
    let id = uuid::Uuid::new_v4().to_string();
    let now = now_ms();
    let initial = serde_json::to_string(&TaskSpec::Initial {
        objective: Objective::MinFuel,
    })?;
    write_tx!(ctx, |tx, _runtimes| {
        sqlx::query("INSERT OR IGNORE INTO scenarios (hash, name, document, created_at) VALUES (?, ?, ?, ?)")
            .bind(&hash)
            .bind(&name)
            .bind(&document)
            .bind(now)
            .execute(&mut *tx)
            .await?;
        sqlx::query(
            "INSERT INTO jobs (id, seq, scenario_hash, iterations, sampler, seed, max_attempts, status,
                               tasks_created, created_at, updated_at)
             VALUES (?1, (SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs), ?2, ?3, ?4, ?5, ?6, 'queued', 1, ?7, ?7)",
        )
        .bind(&id)
        .bind(&hash)
        .bind(settings.iterations as i64)
        .bind(&settings.sampler)
        .bind(settings.seed as i64)
        .bind(settings.max_attempts as i64)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        sqlx::query("INSERT INTO tasks (job_id, seq, spec, state, created_at, planned_after) VALUES (?, 0, ?, 'queued', ?, 0)")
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

/// Status and progress of one job, as `GET /v1/jobs/{id}` shows it.
pub async fn view(pool: &SqlitePool, id: &str) -> ApiResult<Value> {
    let row = sqlx::query(
        "SELECT j.id, j.status, j.message, j.scenario_hash, s.name, j.iterations, j.sampler, j.seed,
                j.max_attempts, j.tasks_created, j.tasks_finished, j.accepted, j.dead, j.volume, j.gap,
                j.created_at, j.started_at, j.finished_at, j.updated_at
         FROM jobs j JOIN scenarios s ON s.hash = j.scenario_hash WHERE j.id = ?",
    )
    .bind(id)
    .fetch_optional(pool)
    .await?
    .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
    let mut rejected = Map::new();
    for outcome in Outcome::ALL.iter().filter(|o| **o != Outcome::Accepted) {
        rejected.insert(outcome.as_str().into(), 0.into());
    }
    let outcomes = sqlx::query(
        "SELECT outcome, COUNT(*) FROM tasks WHERE job_id = ? AND state = 'done' GROUP BY outcome",
    )
    .bind(id)
    .fetch_all(pool)
    .await?;
    let mut rejected_total = 0i64;
    for o in outcomes {
        let outcome: Option<String> = o.get(0);
        let n: i64 = o.get(1);
        match outcome {
            Some(name) if name != Outcome::Accepted.as_str() => {
                rejected_total += n;
                rejected.insert(name, n.into());
            }
            _ => {}
        }
    }
    let states = sqlx::query("SELECT state, COUNT(*) FROM tasks WHERE job_id = ? AND state IN ('queued', 'leased') GROUP BY state")
        .bind(id)
        .fetch_all(pool)
        .await?;
    let (mut queued, mut in_flight) = (0i64, 0i64);
    for s in states {
        let state: String = s.get(0);
        let n: i64 = s.get(1);
        if state == "queued" {
            queued = n;
        } else {
            in_flight = n;
        }
    }
    let status: String = row.get(1);
    let target: i64 = row.get(5);
    let done: i64 = row.get(10);
    let started_at: Option<i64> = row.get(16);
    let finished_at: Option<i64> = row.get(17);
    let now = now_ms();
    let eta_seconds = match (status.as_str(), started_at) {
        ("running", Some(start)) if done > 0 && now > start => {
            let per_task_s = (now - start) as f64 / 1000.0 / done as f64;
            Some(per_task_s * (target - done) as f64)
        }
        _ => None,
    };
    let time = |ms: Option<i64>| ms.map(rfc3339);
    let id: String = row.get(0);
    Ok(json!({
        "id": id,
        "status": status,
        "message": row.get::<Option<String>, _>(2),
        "scenario": { "hash": row.get::<String, _>(3), "name": row.get::<String, _>(4) },
        "settings": {
            "iterations": target,
            "sampler": row.get::<String, _>(6),
            "seed": row.get::<i64, _>(7),
            "max_attempts": row.get::<i64, _>(8),
        },
        "progress": {
            "target": target,
            "done": done,
            "created": row.get::<i64, _>(9),
            "accepted": row.get::<i64, _>(11),
            "rejected": rejected,
            "rejected_total": rejected_total,
            "dead": row.get::<i64, _>(12),
            "queued": queued,
            "in_flight": in_flight,
            "fraction": if target > 0 { done as f64 / target as f64 } else { 0.0 },
        },
        "volume": row.get::<f64, _>(13),
        "gap": row.get::<Option<f64>, _>(14),
        "created_at": rfc3339(row.get(15)),
        "started_at": time(started_at),
        "finished_at": time(finished_at),
        "updated_at": rfc3339(row.get(18)),
        "eta_seconds": eta_seconds,
        "eta": eta_seconds.map(|s| rfc3339(now + (s * 1000.0) as i64)),
        "links": {
            "self": format!("/v1/jobs/{id}"),
            "hull": format!("/v1/jobs/{id}/hull"),
            "points": format!("/v1/jobs/{id}/points"),
            "volume_history": format!("/v1/jobs/{id}/volume-history"),
        },
    }))
}

/// One page of jobs, newest first.
pub async fn list(
    pool: &SqlitePool,
    offset: u64,
    limit: u64,
    status: Option<&str>,
) -> ApiResult<Value> {
    let ids: Vec<String> = sqlx::query_scalar(
        "SELECT id FROM jobs WHERE (?1 IS NULL OR status = ?1) ORDER BY seq DESC LIMIT ?2 OFFSET ?3",
    )
    .bind(status)
    .bind(limit as i64)
    .bind(offset as i64)
    .fetch_all(pool)
    .await?;
    let total: i64 =
        sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE (?1 IS NULL OR status = ?1)")
            .bind(status)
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
    Ok(json!({ "items": items, "total": total, "offset": offset, "limit": limit }))
}

pub async fn cancel(ctx: &ApiContext, id: &str) -> ApiResult<String> {
    let now = now_ms();
    let status = write_tx!(ctx, |tx, runtimes| {
        let status: String = sqlx::query_scalar("SELECT status FROM jobs WHERE id = ?")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
        match status.as_str() {
            "queued" | "running" => {
                sqlx::query(
                    "UPDATE jobs SET status = 'cancelled', finished_at = ?1, updated_at = ?1 WHERE id = ?2",
                )
                .bind(now)
                .bind(id)
                .execute(&mut *tx)
                .await?;
                sqlx::query("UPDATE tasks SET state = 'cancelled', finished_at = ? WHERE job_id = ? AND state = 'queued'")
                    .bind(now)
                    .bind(id)
                    .execute(&mut *tx)
                    .await?;
                runtimes.remove(id);
                "cancelled".to_string()
            }
            "cancelled" => status,
            _ => {
                return Err(ApiError::Conflict {
                    reason: "job_finished",
                    message: format!("the job is already {status}"),
                })
            }
        }
    })?;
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
    })
}

/// Runs `f` on the job's runtime: the live one of an active job, or one
/// rebuilt from its points for a finished job (not kept).
async fn with_runtime<T>(
    ctx: &ApiContext,
    id: &str,
    f: impl FnOnce(&mut JobRuntime) -> T,
) -> ApiResult<T> {
    let status: String = sqlx::query_scalar("SELECT status FROM jobs WHERE id = ?")
        .bind(id)
        .fetch_optional(&ctx.store.reader)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
    let mut guard = ctx.store.writer().await;
    let Writer { conn, runtimes, .. } = &mut *guard;
    if let Some(rt) = runtimes.get_mut(id) {
        return Ok(f(rt));
    }
    let mut rt = JobRuntime::load(conn, id).await?;
    let value = f(&mut rt);
    if status == "queued" || status == "running" {
        runtimes.insert(id.to_string(), rt);
    }
    Ok(value)
}

/// The current hull: vertices (with the pids certifying them), facets,
/// volume and the sampler's gap estimate.
pub async fn hull_json(ctx: &ApiContext, id: &str) -> ApiResult<Value> {
    with_runtime(ctx, id, |rt| {
        let gap = rt.gap();
        let vertices: Vec<Value> = rt
            .vertex_pids()
            .into_iter()
            .map(|pid| json!({ "pid": pid, "point": rt.points()[pid as usize] }))
            .collect();
        json!({
            "job_id": id,
            "points": rt.points().len(),
            "volume": rt.volume(),
            "gap": gap,
            "vertices": vertices,
            "facets": rt.facet_pids(),
            "summary": rt.hull().summary(),
            "estimate_note": "the hull of certified points: an estimate of the reachable set, neither an inner nor an outer bound",
        })
    })
    .await
}

pub async fn hull_obj(ctx: &ApiContext, id: &str) -> ApiResult<String> {
    with_runtime(ctx, id, |rt| rt.hull().to_obj()).await
}

pub async fn vertex_pids(ctx: &ApiContext, id: &str) -> ApiResult<HashSet<u64>> {
    with_runtime(ctx, id, |rt| rt.vertex_pids().into_iter().collect()).await
}

/// One row of the points table as the API lists it.
#[derive(Debug, Serialize)]
pub struct PointRow {
    pub pid: i64,
    pub task_id: i64,
    pub point: [f64; 3],
    pub on_hull: bool,
    /// pid of the point whose trajectory warm-started the solve.
    pub warm_point: Option<i64>,
    pub created_at: String,
}

pub async fn points(
    ctx: &ApiContext,
    id: &str,
    offset: u64,
    limit: u64,
) -> ApiResult<(Vec<PointRow>, i64)> {
    let on_hull = vertex_pids(ctx, id).await?;
    let pool = &ctx.store.reader;
    let rows = sqlx::query(
        "SELECT p.pid, p.task_id, p.x, p.y, p.z, t.warm_point, p.created_at
         FROM points p JOIN tasks t ON t.id = p.task_id
         WHERE p.job_id = ? ORDER BY p.pid LIMIT ? OFFSET ?",
    )
    .bind(id)
    .bind(limit as i64)
    .bind(offset as i64)
    .fetch_all(pool)
    .await?;
    let total: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM points WHERE job_id = ?")
        .bind(id)
        .fetch_one(pool)
        .await?;
    let items = rows
        .into_iter()
        .map(|r| {
            let pid: i64 = r.get(0);
            PointRow {
                pid,
                task_id: r.get(1),
                point: [r.get(2), r.get(3), r.get(4)],
                on_hull: on_hull.contains(&(pid as u64)),
                warm_point: r.get(5),
                created_at: rfc3339(r.get(6)),
            }
        })
        .collect();
    Ok((items, total))
}

pub fn points_csv(rows: &[PointRow]) -> String {
    let mut out = String::from("pid,task_id,x,y,z,on_hull,warm_point,created_at\n");
    for r in rows {
        let warm = r.warm_point.map(|w| w.to_string()).unwrap_or_default();
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{}\n",
            r.pid, r.task_id, r.point[0], r.point[1], r.point[2], r.on_hull, warm, r.created_at
        ));
    }
    out
}

pub async fn volume_history(pool: &SqlitePool, id: &str) -> ApiResult<Value> {
    ensure_job(pool, id).await?;
    let rows = sqlx::query("SELECT pid, tasks_finished, volume, gap, at FROM volume_history WHERE job_id = ? ORDER BY pid")
        .bind(id)
        .fetch_all(pool)
        .await?;
    let items: Vec<Value> = rows
        .into_iter()
        .map(|r| {
            json!({
                "pid": r.get::<i64, _>(0),
                "tasks_finished": r.get::<i64, _>(1),
                "volume": r.get::<f64, _>(2),
                "gap": r.get::<Option<f64>, _>(3),
                "at": rfc3339(r.get(4)),
            })
        })
        .collect();
    Ok(json!({ "job_id": id, "items": items }))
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

async fn ensure_job(pool: &SqlitePool, id: &str) -> ApiResult<()> {
    let found: Option<i64> = sqlx::query_scalar("SELECT 1 FROM jobs WHERE id = ?")
        .bind(id)
        .fetch_optional(pool)
        .await?;
    found
        .map(|_| ())
        .ok_or_else(|| ApiError::NotFound(format!("job {id}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_errors_list_every_bad_field() {
        let v = json!({"iterations": 0, "sampler": "grid", "seed": -1, "max_attempts": 3, "colour": "red"});
        let errors = parse_settings(&v, 1000, 3).unwrap_err();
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
        let s = parse_settings(&Value::Null, 1000, 4).unwrap();
        assert_eq!(
            s,
            JobSettings {
                iterations: DEFAULT_ITERATIONS,
                sampler: DEFAULT_SAMPLER.into(),
                seed: 0,
                max_attempts: 4
            }
        );
        let s = parse_settings(
            &json!({"iterations": 7, "sampler": "random", "seed": 9}),
            1000,
            4,
        )
        .unwrap();
        assert_eq!((s.iterations, s.sampler.as_str(), s.seed), (7, "random", 9));
        assert!(parse_settings(&json!({"iterations": 1001}), 1000, 4).is_err());
    }
}
