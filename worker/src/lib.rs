//! The pull worker behind `ignition work`: each of its threads claims a task
//! from the server, fetches (once) the scenario it names, runs it through an
//! [`Executor`] while heartbeating its lease, and posts the result. Requests
//! are retried with capped exponential backoff, so a worker rides through
//! server restarts. On shutdown it stops claiming, lets running tasks finish
//! (for `shutdown_grace_seconds`, then cancels them and releases their
//! leases) and returns.

pub mod config;
pub mod solver;
pub mod tls;

pub use config::{ConfigError, WorkerConfig};
pub use solver::SolverExecutor;

use ignition_shared::config_layer::ExposeSecret;
use ignition_shared::protocol::{
    AttemptRequest, ClaimRequest, ClaimResponse, ClaimedTask, ConflictReason, ErrorBody,
    HeartbeatResponse, ReleaseResponse, ResultRequest, ResultResponse, ScenarioDocument,
};
use ignition_shared::scenario::Scenario;
use ignition_shared::wire::{ExpansionTask, TaskResult};
use reqwest::StatusCode;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::HashMap;
use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;

/// Runs one task. Implementations poll `cancel` and return early (any
/// outcome) once it is set: the job was cancelled or the worker is stopping.
pub trait Executor: Send + Sync {
    fn execute(&self, scenario: &Scenario, task: &ExpansionTask, cancel: &AtomicBool)
        -> TaskResult;
}

/// A task as the server leases it.
pub type LeasedTask = ClaimedTask;

/// Resolves on SIGTERM or SIGINT (Ctrl-C).
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = term.recv() => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// Why a request did not get a usable answer.
enum Failure {
    /// Worth retrying: connection refused, timeout, 5xx.
    Transient(String),
    /// The server refused for good (4xx): retrying cannot help.
    Refused(StatusCode, String),
}

struct Shared {
    config: WorkerConfig,
    worker_id: String,
    threads: u32,
    client: reqwest::Client,
    executor: Arc<dyn Executor>,
    scenarios: Mutex<HashMap<String, Arc<Scenario>>>,
    /// True once shutdown began: no new claims.
    stopping: watch::Receiver<bool>,
    /// Set when the grace period ran out: running tasks are cancelled and
    /// their leases released.
    abandon: AtomicBool,
    running: Mutex<HashMap<i64, Arc<AtomicBool>>>,
    /// When a slot last had a task (claimed or running).
    last_busy: Mutex<std::time::Instant>,
    /// Set when the server refused this build: every slot stops claiming,
    /// and the worker exits with this message.
    incompatible: Mutex<Option<String>>,
}

/// Works for the server in `config` until `shutdown` resolves, then drains.
pub async fn run(
    config: WorkerConfig,
    executor: Arc<dyn Executor>,
    shutdown: impl Future<Output = ()> + Send,
) -> anyhow::Result<()> {
    config.validate()?;
    let threads = config.effective_threads();
    let worker_id = config.effective_worker_id();
    let client = tls::client_builder("ca_file", Some(&config.ca_file))?
        .timeout(Duration::from_millis(
            config.request_timeout_ms + config.claim_wait_ms,
        ))
        .connect_timeout(Duration::from_millis(config.request_timeout_ms.min(10_000)))
        .tcp_nodelay(true)
        .build()?;
    let (stop_tx, stop_rx) = watch::channel(false);
    let shared = Arc::new(Shared {
        config,
        worker_id,
        threads,
        client,
        executor,
        scenarios: Mutex::new(HashMap::new()),
        stopping: stop_rx,
        abandon: AtomicBool::new(false),
        running: Mutex::new(HashMap::new()),
        last_busy: Mutex::new(std::time::Instant::now()),
        incompatible: Mutex::new(None),
    });
    tracing::info!(
        worker = %shared.worker_id,
        threads,
        server = %shared.config.server,
        build = %shared.config.build.describe(),
        "worker started"
    );
    let mut slots = tokio::task::JoinSet::new();
    for _ in 0..threads {
        slots.spawn(slot(shared.clone()));
    }
    tokio::pin!(shutdown);
    tokio::select! {
        _ = &mut shutdown => {}
        _ = idle_timeout(&shared) => {
            tracing::info!(
                idle_exit_seconds = shared.config.idle_exit_seconds,
                "no task for the idle limit"
            );
        }
        _ = async { while slots.join_next().await.is_some() {} } => {
            return refusal(&shared);
        }
    }
    tracing::info!("shutting down: no new claims, finishing running tasks");
    let _ = stop_tx.send(true);
    let grace = Duration::from_secs(shared.config.shutdown_grace_seconds);
    let drained =
        tokio::time::timeout(grace, async { while slots.join_next().await.is_some() {} }).await;
    if drained.is_err() {
        tracing::warn!("grace period over: cancelling running tasks and releasing their leases");
        shared.abandon.store(true, Ordering::SeqCst);
        for cancel in lock(&shared.running).values() {
            cancel.store(true, Ordering::SeqCst);
        }
        while slots.join_next().await.is_some() {}
    }
    tracing::info!("worker stopped");
    refusal(&shared)
}

/// The worker's exit: an error when the server refused its build.
fn refusal(shared: &Shared) -> anyhow::Result<()> {
    match lock(&shared.incompatible).clone() {
        Some(why) => Err(anyhow::anyhow!("the server refused this worker: {why}")),
        None => Ok(()),
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The server's reason when it refused this worker's build (409
/// `incompatible_worker`); the slots then stop for good.
fn refused_build(shared: &Shared, status: StatusCode, text: &str) -> bool {
    if status != StatusCode::CONFLICT {
        return false;
    }
    let Ok(body) = serde_json::from_str::<ErrorBody>(text) else {
        return false;
    };
    if body.reason != Some(ConflictReason::IncompatibleWorker) {
        return false;
    }
    let mut slot = lock(&shared.incompatible);
    if slot.is_none() {
        tracing::error!(reason = %body.message, "the server refused this worker's build; no more claims");
        *slot = Some(body.message);
    }
    true
}

fn mark_busy(shared: &Shared) {
    *lock(&shared.last_busy) = std::time::Instant::now();
}

/// Resolves once no task has been claimed or running for
/// `idle_exit_seconds`; never if that is 0.
async fn idle_timeout(shared: &Shared) {
    if shared.config.idle_exit_seconds == 0 {
        return std::future::pending().await;
    }
    let limit = Duration::from_secs(shared.config.idle_exit_seconds);
    loop {
        tokio::time::sleep(Duration::from_millis(250)).await;
        let busy = !lock(&shared.running).is_empty();
        if busy {
            mark_busy(shared);
        } else if lock(&shared.last_busy).elapsed() >= limit {
            return;
        }
    }
}

fn stopping(shared: &Shared) -> bool {
    *shared.stopping.borrow() || lock(&shared.incompatible).is_some()
}

/// Sleeps `d`, or less if shutdown begins.
async fn pause(shared: &Shared, d: Duration) {
    let mut rx = shared.stopping.clone();
    tokio::select! {
        _ = tokio::time::sleep(d) => {}
        _ = rx.wait_for(|s| *s) => {}
    }
}

/// One thread's loop: claim one task, run it, report it.
async fn slot(shared: Arc<Shared>) {
    let mut failures = 0u32;
    while !stopping(&shared) {
        let body = ClaimRequest {
            worker_id: shared.worker_id.clone(),
            capacity: 1,
            threads: Some(shared.threads),
            wait_ms: shared.config.claim_wait_ms,
            build: Some(shared.config.build.clone()),
        };
        // A shutdown abandons a claim that is waiting for work, so the
        // worker does not sit out the long-poll. The server leases nothing
        // while it waits; a lease made in the instant of shutdown goes back
        // to the queue when it expires.
        let claim = post::<ClaimResponse>(&shared, "/v1/tasks/claim", &body);
        let mut shutdown = shared.stopping.clone();
        let answer = tokio::select! {
            answer = claim => answer,
            _ = shutdown.wait_for(|s| *s) => break,
        };
        let tasks = match answer {
            Ok(r) => {
                failures = 0;
                r.tasks
            }
            Err(Failure::Transient(e)) => {
                failures += 1;
                let delay = shared.config.backoff(failures);
                tracing::warn!(error = %e, retry_in_ms = delay.as_millis() as u64, "claim failed");
                pause(&shared, delay).await;
                continue;
            }
            Err(Failure::Refused(status, e)) => {
                if refused_build(&shared, status, &e) {
                    break;
                }
                failures += 1;
                let delay = shared.config.backoff(failures);
                tracing::error!(%status, error = %e, "claim refused (wrong token?)");
                pause(&shared, delay).await;
                continue;
            }
        };
        if !tasks.is_empty() {
            mark_busy(&shared);
        }
        for task in tasks {
            if stopping(&shared) {
                release(&shared, &task).await;
            } else {
                run_task(&shared, task).await;
            }
        }
    }
}

async fn run_task(shared: &Arc<Shared>, leased: LeasedTask) {
    let scenario = match scenario(shared, &leased.scenario_hash).await {
        Some(s) => s,
        None => {
            release(shared, &leased).await;
            return;
        }
    };
    let cancel = Arc::new(AtomicBool::new(false));
    // Set when the server says the task should stop (job cancelled, lease lost).
    let server_stop = Arc::new(AtomicBool::new(false));
    lock(&shared.running).insert(leased.task_id, cancel.clone());
    let (done_tx, done_rx) = watch::channel(false);
    let heartbeats = tokio::spawn(heartbeat_loop(
        shared.clone(),
        leased.task_id,
        leased.attempt_token.clone(),
        Duration::from_millis(
            shared
                .config
                .heartbeat_interval_ms
                .min(leased.lease_seconds * 1000 / 3)
                .max(100),
        ),
        cancel.clone(),
        server_stop.clone(),
        done_rx,
    ));
    let executor = shared.executor.clone();
    let task = leased.task.clone();
    let flag = cancel.clone();
    let started = std::time::Instant::now();
    let outcome =
        tokio::task::spawn_blocking(move || executor.execute(&scenario, &task, &flag)).await;
    let _ = done_tx.send(true);
    let _ = heartbeats.await;
    mark_busy(shared);
    lock(&shared.running).remove(&leased.task_id);
    let result = match outcome {
        Ok(r) => r,
        Err(e) => {
            tracing::error!(task = leased.task_id, error = %e, "executor panicked; leaving the lease to expire");
            return;
        }
    };
    if server_stop.load(Ordering::SeqCst) {
        tracing::info!(
            task = leased.task_id,
            "task stopped by the server; result dropped"
        );
        return;
    }
    if shared.abandon.load(Ordering::SeqCst) {
        release(shared, &leased).await;
        return;
    }
    tracing::debug!(
        task = leased.task_id,
        outcome = result.outcome.as_str(),
        secs = started.elapsed().as_secs_f64(),
        "task finished"
    );
    post_result(shared, &leased, result).await;
}

async fn heartbeat_loop(
    shared: Arc<Shared>,
    task_id: i64,
    token: String,
    period: Duration,
    cancel: Arc<AtomicBool>,
    server_stop: Arc<AtomicBool>,
    mut done: watch::Receiver<bool>,
) {
    let path = format!("/v1/tasks/{task_id}/heartbeat");
    let body = AttemptRequest {
        attempt_token: token,
    };
    loop {
        tokio::select! {
            _ = tokio::time::sleep(period) => {}
            _ = done.wait_for(|d| *d) => return,
        }
        match post::<HeartbeatResponse>(&shared, &path, &body).await {
            Ok(r) if r.cancelled => {
                tracing::info!(task_id, "job cancelled: stopping the task");
                server_stop.store(true, Ordering::SeqCst);
                cancel.store(true, Ordering::SeqCst);
                return;
            }
            Ok(_) => {}
            Err(Failure::Refused(status, e)) => {
                tracing::warn!(task_id, %status, error = %e, "lease lost: stopping the task");
                server_stop.store(true, Ordering::SeqCst);
                cancel.store(true, Ordering::SeqCst);
                return;
            }
            Err(Failure::Transient(e)) => {
                tracing::warn!(task_id, error = %e, "heartbeat failed; will retry")
            }
        }
    }
}

/// Posts a result until the server answers for good. A refusal (stale or
/// expired lease) is final: the server has given the task to someone else.
async fn post_result(shared: &Shared, leased: &LeasedTask, result: TaskResult) {
    let path = format!("/v1/tasks/{}/result", leased.task_id);
    let body = ResultRequest {
        attempt_token: leased.attempt_token.clone(),
        result,
        build: Some(shared.config.build.clone()),
    };
    // Past the lease (plus the time a restarted server needs) the result is
    // refused anyway.
    let give_up = std::time::Instant::now() + Duration::from_secs(leased.lease_seconds * 2 + 30);
    let mut failures = 0;
    loop {
        match post::<ResultResponse>(shared, &path, &body).await {
            Ok(ack) => {
                tracing::debug!(
                    task = leased.task_id,
                    applied = ack.applied,
                    job_status = %ack.job_status,
                    "result posted"
                );
                return;
            }
            Err(Failure::Refused(status, e)) => {
                if refused_build(shared, status, &e) {
                    // The lease still holds: give it back, so that a worker
                    // of the server's build gets the task at once, without
                    // using up an attempt.
                    release(shared, leased).await;
                } else {
                    tracing::warn!(task = leased.task_id, %status, error = %e, "result refused");
                }
                return;
            }
            Err(Failure::Transient(e)) => {
                failures += 1;
                if std::time::Instant::now() > give_up {
                    tracing::error!(task = leased.task_id, error = %e, "giving up on posting the result");
                    return;
                }
                let delay = shared.config.backoff(failures);
                tracing::warn!(task = leased.task_id, error = %e, retry_in_ms = delay.as_millis() as u64, "posting the result failed");
                tokio::time::sleep(delay).await;
            }
        }
    }
}

async fn release(shared: &Shared, leased: &LeasedTask) {
    let path = format!("/v1/tasks/{}/release", leased.task_id);
    let body = AttemptRequest {
        attempt_token: leased.attempt_token.clone(),
    };
    match post::<ReleaseResponse>(shared, &path, &body).await {
        Ok(_) => tracing::info!(task = leased.task_id, "lease released"),
        Err(Failure::Refused(_, e)) | Err(Failure::Transient(e)) => {
            tracing::warn!(task = leased.task_id, error = %e, "release failed; the lease will expire")
        }
    }
}

/// The scenario of `hash`, from the cache or the server (retried until it
/// answers; None if it does not know the hash or shutdown begins).
async fn scenario(shared: &Shared, hash: &str) -> Option<Arc<Scenario>> {
    if let Some(s) = lock(&shared.scenarios).get(hash) {
        return Some(s.clone());
    }
    let url = shared.config.server_url(&format!("/v1/scenarios/{hash}"));
    let mut failures = 0;
    loop {
        let fetched: Result<ScenarioDocument, Failure> = async {
            let response = shared
                .client
                .get(&url)
                .bearer_auth(shared.config.token.expose_secret())
                .send()
                .await
                .map_err(|e| Failure::Transient(e.to_string()))?;
            decode(response).await
        }
        .await;
        match fetched {
            Ok(doc) => match Scenario::from_json_value(&serde_json::Value::Object(doc.0)) {
                Ok(s) => {
                    if s.content_hash() != hash {
                        tracing::warn!(hash, got = %s.content_hash(), "scenario hash differs after a round trip");
                    }
                    let s = Arc::new(s);
                    lock(&shared.scenarios).insert(hash.to_string(), s.clone());
                    return Some(s);
                }
                Err(e) => {
                    tracing::error!(hash, error = %e, "the server's scenario does not parse");
                    return None;
                }
            },
            Err(Failure::Refused(status, e)) => {
                tracing::error!(hash, %status, error = %e, "scenario unavailable");
                return None;
            }
            Err(Failure::Transient(e)) => {
                failures += 1;
                if stopping(shared) {
                    return None;
                }
                let delay = shared.config.backoff(failures);
                tracing::warn!(hash, error = %e, "fetching the scenario failed; will retry");
                tokio::time::sleep(delay).await;
            }
        }
    }
}

async fn post<T: DeserializeOwned>(
    shared: &Shared,
    path: &str,
    body: &impl Serialize,
) -> Result<T, Failure> {
    let response = shared
        .client
        .post(shared.config.server_url(path))
        .bearer_auth(shared.config.token.expose_secret())
        .json(body)
        .send()
        .await
        .map_err(|e| Failure::Transient(e.to_string()))?;
    decode(response).await
}

async fn decode<T: DeserializeOwned>(response: reqwest::Response) -> Result<T, Failure> {
    let status = response.status();
    if status.is_success() {
        return response
            .json::<T>()
            .await
            .map_err(|e| Failure::Transient(format!("unreadable answer: {e}")));
    }
    let text = response.text().await.unwrap_or_default();
    if status.is_server_error() || status == StatusCode::TOO_MANY_REQUESTS {
        Err(Failure::Transient(format!("{status}: {text}")))
    } else {
        Err(Failure::Refused(status, text))
    }
}
