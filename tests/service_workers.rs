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
