//! End to end with the real solver: `ignition serve` plus `ignition work`
//! processes on the fast 3-DoF lander scenario, on 127.0.0.1 with a temp
//! SQLite file. Processes are killed with SIGKILL (no cleanup runs) or
//! stopped with SIGTERM (graceful: exit status 0).

use crate::support::*;
use ignition_shared::protocol::{JobSettingsRequest, SamplerKind};
use std::time::Duration;

async fn app(name: &str) -> TestApp {
    TestApp::spawn(name, Launch::Process, |cfg| {
        cfg.lease_seconds = 4;
        cfg.sweep_interval_ms = 200;
        cfg.worker_timeout_seconds = 10;
    })
    .await
}

fn cli_workers(app: &TestApp) -> Vec<ChildProcess> {
    (0..3)
        .map(|i| ChildProcess::cli_worker(&app.url, &format!("w{i}")))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_workers_finish_a_lander_job() {
    let app = app("e2e-three").await;
    let workers = cli_workers(&app);
    let c = &app.api;
    let id = c
        .submit(JobSettingsRequest {
            iterations: Some(12),
            sampler: Some(SamplerKind::Facet),
            seed: Some(1),
            ..Default::default()
        })
        .await;
    let job = c.wait_job(&id, Duration::from_secs(600), finished).await;
    c.check_finished(&id, &job).await;
    for w in workers {
        assert!(
            w.sigterm(Duration::from_secs(60)).success(),
            "SIGTERM is a clean exit"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_completes_after_a_worker_is_sigkilled_mid_task() {
    let app = app("e2e-worker-kill").await;
    let mut workers = cli_workers(&app);
    let c = &app.api;
    let id = c
        .submit(JobSettingsRequest {
            seed: Some(2),
            ..settings(12)
        })
        .await;
    c.wait_job(&id, Duration::from_secs(300), |j| {
        j.progress.accepted >= 1 && j.progress.in_flight >= 3
    })
    .await;
    workers.remove(0).sigkill();
    let job = c
        .wait_job(&id, Duration::from_secs(600), |j| {
            j.status != ignition_shared::protocol::JobStatus::Running
        })
        .await;
    c.check_finished(&id, &job).await;
    assert_eq!(
        job.progress.dead, 0,
        "a killed worker costs one lease, not the task"
    );
    let (_, _, metrics) = c.get_text("/metrics", None).await;
    assert!(
        !metrics.contains("ignition_rescued_leases_total 0\n"),
        "the killed worker's lease was rescued"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_completes_after_the_server_is_sigkilled_and_restarted() {
    let mut app = app("e2e-server-kill").await;
    let workers = cli_workers(&app);
    let id = app
        .api
        .submit(JobSettingsRequest {
            seed: Some(3),
            ..settings(12)
        })
        .await;
    app.api
        .wait_job(&id, Duration::from_secs(300), |j| j.progress.done >= 3)
        .await;
    let before = app.api.point_ids(&id).await;
    app.kill_server();
    tokio::time::sleep(Duration::from_secs(1)).await;
    app.restart_server().await;
    let c = &app.api;
    let job = c
        .wait_job(&id, Duration::from_secs(600), |j| {
            j.status != ignition_shared::protocol::JobStatus::Running
        })
        .await;
    let after = c.check_finished(&id, &job).await;
    for p in &before {
        assert!(after.contains(p), "point {p:?} lost in the restart");
    }
    for w in workers {
        assert!(w.sigterm(Duration::from_secs(60)).success());
    }
}
