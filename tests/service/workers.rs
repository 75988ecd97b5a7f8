//! Worker processes running the real solver (`ignition_worker::run` with
//! `SolverExecutor`) against a server, on the fast 3-DoF
//! lander scenario: a job finishes with three workers; it still finishes
//! when a worker is SIGKILLed mid-task; it still finishes, with no point lost
//! or duplicated, when the server is SIGKILLed and restarted. Workers are
//! this test binary re-run as a child (the `child_worker_process` entry).

use crate::support::*;
use ignition_server::ServerConfig;
use ignition_shared::protocol::{JobSettingsRequest, JobStatus, SamplerKind};
use ignition_worker::SolverExecutor;
use std::sync::Arc;
use std::time::Duration;

#[test]
#[ignore = "runs only as a child worker process of another test"]
fn child_worker_process() {
    child_worker_main();
}

fn short_leases(cfg: &mut ServerConfig) {
    cfg.lease_seconds = 3;
    cfg.sweep_interval_ms = 200;
    cfg.worker_timeout_seconds = 10;
}

fn workers(app: &TestApp, n: usize) -> Vec<ChildProcess> {
    (0..n)
        .map(|i| ChildProcess::test_worker(&app.url, &format!("w{i}")))
        .collect()
}

fn seeded(iterations: u64, seed: u64) -> JobSettingsRequest {
    JobSettingsRequest {
        seed: Some(seed),
        ..settings(iterations)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_worker_processes_finish_a_lander_job_and_stop_on_sigterm() {
    let app = TestApp::spawn("workers-three", Launch::InProcess, short_leases).await;
    let workers = workers(&app, 3);
    let c = &app.api;
    let id = c
        .submit(JobSettingsRequest {
            sampler: Some(SamplerKind::Facet),
            ..seeded(12, 1)
        })
        .await;
    let job = c.wait_job(&id, Duration::from_secs(600), finished).await;
    c.check_finished(&id, &job).await;
    let (_, _, metrics) = c.get_text("/metrics", None).await;
    assert!(
        metrics.contains("ignition_connected_workers 3"),
        "{metrics}"
    );
    for w in workers {
        assert!(
            w.sigterm(Duration::from_secs(30)).success(),
            "SIGTERM is a clean exit"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_finishes_after_a_worker_process_is_sigkilled_mid_task() {
    let app = TestApp::spawn("workers-kill", Launch::InProcess, short_leases).await;
    let mut workers = workers(&app, 3);
    let c = &app.api;
    let id = c.submit(seeded(12, 2)).await;
    c.wait_job(&id, Duration::from_secs(300), |j| {
        finished(j) || (j.progress.accepted >= 1 && j.progress.in_flight >= 3)
    })
    .await;
    workers.remove(0).sigkill();
    let job = c.wait_job(&id, Duration::from_secs(600), finished).await;
    c.check_finished(&id, &job).await;
    assert_eq!(
        job.progress.dead, 0,
        "a killed worker costs a lease, not the task"
    );
    let (_, _, metrics) = c.get_text("/metrics", None).await;
    assert!(
        !metrics.contains("ignition_rescued_leases_total 0\n"),
        "the killed worker's lease was rescued:\n{metrics}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_finishes_after_the_server_process_is_sigkilled_and_restarted() {
    let mut app = TestApp::spawn("workers-server-kill", Launch::Process, short_leases).await;
    let workers = workers(&app, 3);
    let id = app.api.submit(seeded(12, 3)).await;
    app.api
        .wait_job(&id, Duration::from_secs(300), |j| {
            finished(j) || j.progress.done >= 3
        })
        .await;
    let before = app.api.point_ids(&id).await;
    app.kill_server();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    app.restart_server().await;
    let c = &app.api;
    let job = c.wait_job(&id, Duration::from_secs(600), finished).await;
    let after = c.check_finished(&id, &job).await;
    for p in &before {
        assert!(after.contains(p), "point {p:?} lost in the restart");
    }
    for w in workers {
        assert!(w.sigterm(Duration::from_secs(30)).success());
    }
}

/// The volume after each accepted result of a local engine run (one thread,
/// the dual sampler, whose ray planes travel from the worker through the
/// database to the server's state machine and its replay) on the lander: (results finished, volume). `iterations` counts the
/// initial solve, as a job's `iterations` does (the engine's do not).
fn engine_volume_history(iterations: usize, seed: u64) -> Vec<(u64, f64)> {
    use ignition_shared::mission::Mission;
    use ignition_shared::reach::engine::{run_reach, ReachConfig};
    use ignition_shared::scenario::Scenario;
    use ignition_shared::wire::Objective;
    let mission = Mission::new(&Scenario::bundled("lander-3dof").unwrap()).unwrap();
    let local = run_reach(
        &mission,
        &ReachConfig {
            iterations: iterations - 1,
            sampler: SamplerKind::Dual,
            seed,
            threads: 1,
            objective: Objective::MinFuel,
            lookahead: Some(1),
            target_gap: None,
        },
        &mut |_, _| {},
    )
    .unwrap();
    // The server records the history at accepted points; the engine after
    // every result.
    local
        .volume_history
        .iter()
        .zip(&local.records)
        .filter(|(_, r)| r.hull_id.is_some())
        .map(|(v, _)| (v.iteration as u64 + 1, v.volume_m3))
        .collect()
}

fn assert_same_history(engine: &[(u64, f64)], server: &[(u64, f64)]) {
    assert_eq!(engine.len(), server.len(), "{engine:?}\n{server:?}");
    for (e, s) in engine.iter().zip(server) {
        assert_eq!(e.0, s.0, "result order");
        assert_eq!(e.1.to_bits(), s.1.to_bits(), "volume after result {}", e.0);
    }
}

const SAME_HISTORY_ITERATIONS: u64 = 24;

fn same_history_job() -> JobSettingsRequest {
    JobSettingsRequest {
        sampler: Some(SamplerKind::Dual),
        ..seeded(SAME_HISTORY_ITERATIONS, 3)
    }
}

/// The local engine and a live server with one worker thread drive the same
/// state machine: with one task outstanding at a time (the engine's rounds
/// of one), the same seed gives the same tasks, so the same solves, and the
/// same volume history to the last bit.
#[test]
fn local_engine_and_server_give_the_same_volume_history_bit_for_bit() {
    let from_engine = engine_volume_history(SAME_HISTORY_ITERATIONS as usize, 3);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let from_server = rt.block_on(async {
        let app = TestApp::spawn("same-history", Launch::InProcess, |cfg| {
            cfg.outstanding_factor = 1;
        })
        .await;
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let worker = tokio::spawn(ignition_worker::run(
            app.worker_config("only"),
            Arc::new(SolverExecutor::new()),
            async {
                let _ = stop_rx.await;
            },
        ));
        let id = app.api.submit(same_history_job()).await;
        app.api
            .wait_job(&id, Duration::from_secs(300), |j| {
                j.status == JobStatus::Done
            })
            .await;
        let history = app.api.volume_history(&id).await;
        let _ = stop_tx.send(());
        worker.await.unwrap().unwrap();
        history
    });
    assert_same_history(&from_engine, &from_server);
}

/// A server SIGKILLed mid-job restores the job's state by replaying its
/// stored events, plans the same tasks again, and so ends with the volume
/// history of an uninterrupted local run, bit for bit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn server_restarted_from_sqlite_resumes_to_the_same_state() {
    let from_engine =
        tokio::task::spawn_blocking(|| engine_volume_history(SAME_HISTORY_ITERATIONS as usize, 3))
            .await
            .unwrap();
    let mut app = TestApp::spawn("same-history-restart", Launch::Process, |cfg| {
        short_leases(cfg);
        cfg.outstanding_factor = 1;
    })
    .await;
    let worker = ChildProcess::test_worker(&app.url, "only");
    let id = app.api.submit(same_history_job()).await;
    app.api
        .wait_job(&id, Duration::from_secs(300), |j| {
            finished(j) || j.progress.done >= 10
        })
        .await;
    app.kill_server();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    app.restart_server().await;
    let c = &app.api;
    let job = c.wait_job(&id, Duration::from_secs(600), finished).await;
    c.check_finished(&id, &job).await;
    assert_same_history(&from_engine, &c.volume_history(&id).await);
    assert!(worker.sigterm(Duration::from_secs(30)).success());
}

/// A dual job with a target gap ends early, done, once the gap is reached;
/// what was queued is cancelled. The gap of a dual job is finite only
/// because every accepted ray's plane (its multipliers' normal, posted by
/// the worker) bounds the outer estimate. A bad target is a 422 naming the
/// field, and nothing is created.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_target_gap_ends_a_dual_job_early() {
    let app = TestApp::spawn("target-gap", Launch::InProcess, |_| {}).await;
    let c = &app.api;
    for bad in [
        serde_json::json!(0.0),
        serde_json::json!(-1.0),
        serde_json::json!("small"),
    ] {
        let (status, body) = c
            .post(
                "/v1/jobs",
                &serde_json::json!({"scenario": {"bundled": "lander-3dof"}, "settings": {"target_gap": bad}}),
                None,
            )
            .await;
        assert_eq!(status, reqwest::StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert_eq!(body["fields"][0]["field"], "settings.target_gap", "{body}");
    }
    let (_, list) = c.get("/v1/jobs").await;
    assert_eq!(list["total"], 0, "{list}");
    let target = 0.05;
    let id = c
        .submit(JobSettingsRequest {
            target_gap: Some(target),
            ..seeded(400, 2)
        })
        .await;
    app.run_worker_until_idle("only").await;
    let job = c.job(&id).await;
    assert_eq!(job.status, JobStatus::Done, "{job:#?}");
    assert_eq!(
        job.settings.sampler,
        SamplerKind::Dual,
        "the default sampler"
    );
    assert_eq!(job.settings.target_gap, Some(target));
    let gap = job.gap.expect("a finite gap");
    assert!(gap <= target, "gap {gap}");
    assert!(
        job.progress.done < 400 && job.progress.done > 20,
        "{:#?}",
        job.progress
    );
    assert_eq!(job.progress.queued, 0, "{:#?}", job.progress);
    println!("target gap job: gap {gap}, {:?}", job.progress);
}
