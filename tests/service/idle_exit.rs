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
