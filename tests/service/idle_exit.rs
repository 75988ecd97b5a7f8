//! `idle_exit_seconds`: a worker with the real solver finishes a lander job,
//! then stops by itself once no task has come for the idle limit, without
//! any signal. A worker never exits while it has work.

use crate::support::*;
use ignition_shared::protocol::{JobSettingsRequest, JobStatus, SamplerKind};
use ignition_worker::{SolverExecutor, WorkerConfig};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_with_an_idle_limit_finishes_the_job_then_exits() {
    let app = spawn_app("idle-exit").await;
    let job = app
        .api
        .submit(JobSettingsRequest {
            iterations: Some(6),
            sampler: Some(SamplerKind::Facet),
            seed: Some(1),
            ..Default::default()
        })
        .await;
    let worker = WorkerConfig {
        claim_wait_ms: 500,
        heartbeat_interval_ms: 500,
        idle_exit_seconds: 2,
        ..app.worker_config("idle-exit")
    };
    let started = Instant::now();
    let run = ignition_worker::run(
        worker,
        Arc::new(SolverExecutor::with_threads(1).unwrap()),
        std::future::pending::<()>(),
    );
    tokio::time::timeout(Duration::from_secs(120), run)
        .await
        .expect("the worker stops by itself once idle")
        .unwrap();
    let ran = started.elapsed();
    let job = app.api.job(&job).await;
    assert_eq!(
        job.status,
        JobStatus::Done,
        "the worker left work behind: {job:#?}"
    );
    assert_eq!(job.progress.done, 6, "{job:#?}");
    assert!(
        ran >= Duration::from_secs(2),
        "exited before the idle limit: {ran:?}"
    );
}

/// Shutdown interrupts a claim that waits for work: a worker long-polling
/// for 10 s with nothing queued stops well within a second of the signal
/// (`ignition demo` stops this way once its job is done).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_interrupts_a_waiting_claim() {
    let app = spawn_app("shutdown-claim").await;
    let worker = WorkerConfig {
        claim_wait_ms: 10_000,
        ..app.worker_config("shutdown-claim")
    };
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let run = tokio::spawn(ignition_worker::run(
        worker,
        Arc::new(SolverExecutor::with_threads(1).unwrap()),
        async {
            let _ = stop_rx.await;
        },
    ));
    // Let the worker reach its long-poll: the server counts it connected.
    let connected = Instant::now();
    loop {
        let (_, _, metrics) = app.api.get_text("/metrics", None).await;
        if metrics.contains("ignition_connected_workers 1") {
            break;
        }
        assert!(
            connected.elapsed() < Duration::from_secs(10),
            "the worker never claimed:\n{metrics}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let stopped = Instant::now();
    stop_tx.send(()).unwrap();
    tokio::time::timeout(Duration::from_secs(5), run)
        .await
        .expect("the worker stops")
        .unwrap()
        .unwrap();
    let took = stopped.elapsed();
    assert!(
        took < Duration::from_secs(1),
        "shutdown waited out the claim: {took:?}"
    );
}
