//! End to end with the real solver: `ignition serve` plus `ignition work`
//! processes on the fast 3-DoF lander scenario, on 127.0.0.1 with a temp
//! SQLite file. Processes are killed with SIGKILL (no cleanup runs) or
//! stopped with SIGTERM (graceful: exit status 0).

mod service_support;

use serde_json::{json, Value};
use service_support::*;
use std::collections::HashSet;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_ignition");

/// A port that was free a moment ago (the restart test needs the same
/// address twice, so port 0 will not do).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn write_config(dir: &Path, port: u16) -> std::path::PathBuf {
    let path = dir.join("server.toml");
    std::fs::write(
        &path,
        format!(
            "bind = \"127.0.0.1:{port}\"\ndatabase = {:?}\nworker_token = \"{TOKEN}\"\nlease_seconds = 4\nsweep_interval_ms = 200\nworker_timeout_seconds = 10\n",
            dir.join("service.sqlite").display().to_string()
        ),
    )
    .unwrap();
    path
}

struct Proc(Child);

impl Proc {
    fn sigkill(mut self) {
        self.0.kill().unwrap();
        self.0.wait().unwrap();
    }

    /// SIGTERM, then the exit status (bounded wait).
    /// Blocks the calling thread; the tests run on a multi-thread runtime so
    /// that a server inside the test process keeps answering meanwhile.
    fn sigterm(mut self, timeout: Duration) -> std::process::ExitStatus {
        // SAFETY: kill(2) on our own child's pid has no memory effects.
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
                "process did not stop after SIGTERM"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn serve(config: &Path) -> (Proc, String) {
    let mut child = Command::new(BIN)
        .args(["serve", "--config"])
        .arg(config)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("ignition serve starts");
    let url = read_listening_line(&mut child, Duration::from_secs(60));
    let server = Proc(child);
    (server, url.expect("ignition serve prints its address"))
}

fn work(url: &str, id: &str) -> Proc {
    Proc(
        Command::new(BIN)
            .args([
                "work",
                "--server",
                url,
                "--token",
                TOKEN,
                "--threads",
                "1",
                "--worker-id",
                id,
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("ignition work starts"),
    )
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

/// The finished job's invariants: pids 0..n, one point per task at most,
/// counts in agreement.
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_workers_finish_a_lander_job() {
    let dir = temp_dir("e2e-three");
    let (_server, url) = serve(&write_config(&dir, 0));
    let workers: Vec<Proc> = (0..3).map(|i| work(&url, &format!("w{i}"))).collect();
    let c = Client::new(&url);
    let id = c
        .submit(json!({"iterations": 12, "sampler": "facet", "seed": 1}))
        .await;
    let job = c
        .wait_job(&id, Duration::from_secs(600), |j| {
            j["status"] != "queued" && j["status"] != "running"
        })
        .await;
    check_finished(&c, &id, &job).await;
    for w in workers {
        assert!(
            w.sigterm(Duration::from_secs(60)).success(),
            "SIGTERM is a clean exit"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_completes_after_a_worker_is_sigkilled_mid_task() {
    let dir = temp_dir("e2e-worker-kill");
    let (_server, url) = serve(&write_config(&dir, 0));
    let mut workers: Vec<Proc> = (0..3).map(|i| work(&url, &format!("w{i}"))).collect();
    let c = Client::new(&url);
    let id = c.submit(json!({"iterations": 12, "seed": 2})).await;
    c.wait_job(&id, Duration::from_secs(300), |j| {
        j["progress"]["accepted"].as_i64() >= Some(1)
            && j["progress"]["in_flight"].as_i64() >= Some(3)
    })
    .await;
    workers.remove(0).sigkill();
    let job = c
        .wait_job(&id, Duration::from_secs(600), |j| j["status"] != "running")
        .await;
    check_finished(&c, &id, &job).await;
    assert_eq!(
        job["progress"]["dead"], 0,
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
    let dir = temp_dir("e2e-server-kill");
    let config = write_config(&dir, free_port());
    let (server, url) = serve(&config);
    let workers: Vec<Proc> = (0..3).map(|i| work(&url, &format!("w{i}"))).collect();
    let c = Client::new(&url);
    let id = c.submit(json!({"iterations": 12, "seed": 3})).await;
    c.wait_job(&id, Duration::from_secs(300), |j| {
        j["progress"]["done"].as_i64() >= Some(3)
    })
    .await;
    let before = points(&c, &id).await;
    server.sigkill();
    tokio::time::sleep(Duration::from_secs(1)).await;
    let (_server, url2) = serve(&config);
    assert_eq!(url, url2);
    let job = c
        .wait_job(&id, Duration::from_secs(600), |j| j["status"] != "running")
        .await;
    let after = check_finished(&c, &id, &job).await;
    for p in &before {
        assert!(after.contains(p), "point {p:?} lost in the restart");
    }
    for w in workers {
        assert!(w.sigterm(Duration::from_secs(60)).success());
    }
}
