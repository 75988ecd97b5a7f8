//! Worker processes running the real solver (`ignition_worker::run` with
//! `SolverExecutor`) against a server, on the fast 3-DoF
//! lander scenario: a job finishes with three workers; it still finishes
//! when a worker is SIGKILLed mid-task; it still finishes, with no point lost
//! or duplicated, when the server is SIGKILLed and restarted. Every process
//! is this test binary re-run as a child (the `child_*_process` entries), so
//! the tests need nothing but the libraries.

mod service_support;

use ignition_worker::{SolverExecutor, WorkerConfig};
use serde_json::{json, Value};
use service_support::*;
use std::collections::HashSet;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

const CHILD_WORKER_ENV: &str = "IGNITION_TEST_CHILD_WORKER";

#[test]
#[ignore = "runs only as the child server process of another test"]
fn child_server_process() {
    child_server_main();
}

#[test]
#[ignore = "runs only as a child worker process of another test"]
fn child_worker_process() {
    let Ok(spec) = std::env::var(CHILD_WORKER_ENV) else {
        return;
    };
    let (url, id) = spec.split_once(' ').unwrap();
    let config = WorkerConfig {
        server: url.into(),
        token: TOKEN.into(),
        threads: 1,
        worker_id: id.into(),
        backoff_initial_ms: 100,
        backoff_max_ms: 1000,
        heartbeat_interval_ms: 500,
        claim_wait_ms: 1000,
        ..WorkerConfig::default()
    };
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(ignition_worker::run(
        config,
        Arc::new(SolverExecutor::new()),
        ignition_worker::shutdown_signal(),
    ))
    .unwrap();
}

struct WorkerProcess(Child);

impl WorkerProcess {
    fn start(url: &str, id: &str) -> WorkerProcess {
        WorkerProcess(
            Command::new(std::env::current_exe().unwrap())
                .args([
                    "--exact",
                    "child_worker_process",
                    "--ignored",
                    "--test-threads=1",
                ])
                .env(CHILD_WORKER_ENV, format!("{url} {id}"))
                .stdout(Stdio::null())
                .stderr(Stdio::inherit())
                .spawn()
                .unwrap(),
        )
    }

    fn sigkill(mut self) {
        self.0.kill().unwrap();
        self.0.wait().unwrap();
    }

    /// Blocks the calling thread; the tests run on a multi-thread runtime so
    /// that a server inside the test process keeps answering meanwhile.
    fn sigterm(mut self, timeout: Duration) -> std::process::ExitStatus {
        // SAFETY: kill(2) on our own child's pid touches no memory.
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGTERM);
        }
        let start = Instant::now();
        loop {
            if let Some(status) = self.0.try_wait().unwrap() {
                return status;
            }
            assert!(
                start.elapsed() < timeout,
                "worker did not stop after SIGTERM"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for WorkerProcess {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn lease_config(dir: &std::path::Path) -> ignition_server::ServerConfig {
    let mut cfg = config(dir);
    cfg.lease_seconds = 3;
    cfg.sweep_interval_ms = 200;
    cfg.worker_timeout_seconds = 10;
    cfg
}

async fn points(c: &Client, id: &str) -> Vec<(i64, i64)> {
    let (_, page) = c.get(&format!("/v1/jobs/{id}/points?limit=10000")).await;
    page["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["task_id"].as_i64().unwrap(), p["pid"].as_i64().unwrap()))
        .collect()
}

/// A finished job: every task counted, pids 0..n, one point per task at
/// most, counts in agreement.
async fn check_finished(c: &Client, id: &str, job: &Value) -> Vec<(i64, i64)> {
    assert_eq!(job["status"], "done", "{job:#}");
    let target = job["progress"]["target"].as_i64().unwrap();
    assert_eq!(job["progress"]["done"].as_i64().unwrap(), target);
    let pts = points(c, id).await;
    let pids: Vec<i64> = pts.iter().map(|p| p.1).collect();
    assert_eq!(pids, (0..pts.len() as i64).collect::<Vec<_>>());
    let tasks: HashSet<i64> = pts.iter().map(|p| p.0).collect();
    assert_eq!(tasks.len(), pts.len(), "a task yielded two points");
    assert_eq!(
        job["progress"]["accepted"].as_i64().unwrap(),
        pts.len() as i64
    );
    // The initial min-fuel point at least; how many expansions converge is
    // the solver's business, not the service's.
    assert!(!pts.is_empty(), "{job:#}");
    assert!(job["volume"].as_f64().unwrap() >= 0.0, "{job:#}");
    pts
}

fn finished(j: &Value) -> bool {
    j["status"] != "queued" && j["status"] != "running"
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_worker_processes_finish_a_lander_job_and_stop_on_sigterm() {
    let dir = temp_dir("workers-three");
    let url = start(lease_config(&dir)).await;
    let workers: Vec<WorkerProcess> = (0..3)
        .map(|i| WorkerProcess::start(&url, &format!("w{i}")))
        .collect();
    let c = Client::new(&url);
    let id = c
        .submit(json!({"iterations": 12, "sampler": "facet", "seed": 1}))
        .await;
    let job = c.wait_job(&id, Duration::from_secs(600), finished).await;
    check_finished(&c, &id, &job).await;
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
    let dir = temp_dir("workers-kill");
    let url = start(lease_config(&dir)).await;
    let mut workers: Vec<WorkerProcess> = (0..3)
        .map(|i| WorkerProcess::start(&url, &format!("w{i}")))
        .collect();
    let c = Client::new(&url);
    let id = c.submit(json!({"iterations": 12, "seed": 2})).await;
    c.wait_job(&id, Duration::from_secs(300), |j| {
        finished(j)
            || (j["progress"]["accepted"].as_i64() >= Some(1)
                && j["progress"]["in_flight"].as_i64() >= Some(3))
    })
    .await;
    workers.remove(0).sigkill();
    let job = c.wait_job(&id, Duration::from_secs(600), finished).await;
    check_finished(&c, &id, &job).await;
    assert_eq!(
        job["progress"]["dead"], 0,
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
    let dir = temp_dir("workers-server-kill");
    let mut cfg = lease_config(&dir);
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    cfg.bind = format!("127.0.0.1:{port}");
    let server = ServerProcess::start(&cfg, &dir);
    let workers: Vec<WorkerProcess> = (0..3)
        .map(|i| WorkerProcess::start(&server.url, &format!("w{i}")))
        .collect();
    let c = Client::new(&server.url);
    let id = c.submit(json!({"iterations": 12, "seed": 3})).await;
    c.wait_job(&id, Duration::from_secs(300), |j| {
        finished(j) || j["progress"]["done"].as_i64() >= Some(3)
    })
    .await;
    let before = points(&c, &id).await;
    server.kill();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let server = ServerProcess::start(&cfg, &dir);
    let job = c.wait_job(&id, Duration::from_secs(600), finished).await;
    let after = check_finished(&c, &id, &job).await;
    for p in &before {
        assert!(after.contains(p), "point {p:?} lost in the restart");
    }
    for w in workers {
        assert!(w.sigterm(Duration::from_secs(30)).success());
    }
    drop(server);
}

/// The volume after each accepted result of a local engine run (one thread)
/// on the lander: (results finished, volume). `iterations` counts the
/// initial solve, as a job's `iterations` does (the engine's do not).
fn engine_volume_history(iterations: usize, seed: u64) -> Vec<(u64, f64)> {
    use ignition_shared::mission::Mission;
    use ignition_shared::reach::engine::{run_reach, ReachConfig};
    use ignition_shared::reach::sampler::SamplerKind;
    use ignition_shared::scenario::Scenario;
    use ignition_shared::wire::Objective;
    let mission = Mission::new(&Scenario::bundled("lander-3dof").unwrap()).unwrap();
    let local = run_reach(
        &mission,
        &ReachConfig {
            iterations: iterations - 1,
            sampler: SamplerKind::Facet,
            seed,
            threads: 1,
            objective: Objective::MinFuel,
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

async fn served_volume_history(c: &Client, id: &str) -> Vec<(u64, f64)> {
    let (_, served) = c.get(&format!("/v1/jobs/{id}/volume-history")).await;
    served["items"]
        .as_array()
        .expect("volume history items")
        .iter()
        .map(|r| {
            (
                r["tasks_finished"].as_u64().unwrap(),
                r["volume"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn assert_same_history(engine: &[(u64, f64)], server: &[(u64, f64)]) {
    assert_eq!(engine.len(), server.len(), "{engine:?}\n{server:?}");
    for (e, s) in engine.iter().zip(server) {
        assert_eq!(e.0, s.0, "result order");
        assert_eq!(e.1.to_bits(), s.1.to_bits(), "volume after result {}", e.0);
    }
}

const SAME_HISTORY_ITERATIONS: usize = 24;

/// The local engine and a live server with one worker thread drive the same
/// state machine: with one task outstanding at a time (the engine's rounds
/// of one), the same seed gives the same tasks, so the same solves, and the
/// same volume history to the last bit.
#[test]
fn local_engine_and_server_give_the_same_volume_history_bit_for_bit() {
    let from_engine = engine_volume_history(SAME_HISTORY_ITERATIONS, 3);
    let dir = temp_dir("same-history");
    let mut config = config(&dir);
    config.outstanding_factor = 1;
    let rt = tokio::runtime::Runtime::new().unwrap();
    let from_server = rt.block_on(async {
        let url = start(config).await;
        let client = Client::new(&url);
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let worker = tokio::spawn(ignition_worker::run(
            WorkerConfig {
                server: url.clone(),
                token: TOKEN.into(),
                threads: 1,
                worker_id: "only".into(),
                claim_wait_ms: 1000,
                ..WorkerConfig::default()
            },
            Arc::new(SolverExecutor::new()),
            async {
                let _ = stop_rx.await;
            },
        ));
        let id = client
            .submit(json!({"iterations": SAME_HISTORY_ITERATIONS, "sampler": "facet", "seed": 3}))
            .await;
        client
            .wait_job(&id, Duration::from_secs(300), |j| j["status"] == "done")
            .await;
        let history = served_volume_history(&client, &id).await;
        let _ = stop_tx.send(());
        worker.await.unwrap().unwrap();
        history
    });
    assert_same_history(&from_engine, &from_server);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A server SIGKILLed mid-job restores the job's state by replaying its
/// stored events, plans the same tasks again, and so ends with the volume
/// history of an uninterrupted local run, bit for bit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn server_restarted_from_sqlite_resumes_to_the_same_state() {
    let from_engine =
        tokio::task::spawn_blocking(|| engine_volume_history(SAME_HISTORY_ITERATIONS, 3))
            .await
            .unwrap();
    let dir = temp_dir("same-history-restart");
    let mut cfg = lease_config(&dir);
    cfg.outstanding_factor = 1;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    cfg.bind = format!("127.0.0.1:{port}");
    let server = ServerProcess::start(&cfg, &dir);
    let worker = WorkerProcess::start(&server.url, "only");
    let c = Client::new(&server.url);
    let id = c
        .submit(json!({"iterations": SAME_HISTORY_ITERATIONS, "sampler": "facet", "seed": 3}))
        .await;
    c.wait_job(&id, Duration::from_secs(300), |j| {
        finished(j) || j["progress"]["done"].as_i64() >= Some(10)
    })
    .await;
    server.kill();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let server = ServerProcess::start(&cfg, &dir);
    let job = c.wait_job(&id, Duration::from_secs(600), finished).await;
    check_finished(&c, &id, &job).await;
    assert_same_history(&from_engine, &served_volume_history(&c, &id).await);
    assert!(worker.sigterm(Duration::from_secs(30)).success());
    drop(server);
}
