//! Helpers of the service tests: temp databases, servers (in-process or as
//! a child process that can be SIGKILLed), a worker-side HTTP client, and
//! results with the real trajectory shape.
#![allow(dead_code)]

use ignition_server::ServerConfig;
use ignition_shared::trajectory::{Trajectory, FORMAT};
use ignition_shared::wire::{Outcome, SolveStats, TaskResult};
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

pub const TOKEN: &str = "test-token";

/// A fresh directory under the system temp dir.
pub fn temp_dir(name: &str) -> PathBuf {
    static N: AtomicU64 = AtomicU64::new(0);
    let dir = std::env::temp_dir().join(format!(
        "ignition-service-{name}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn config(dir: &std::path::Path) -> ServerConfig {
    ServerConfig {
        bind: "127.0.0.1:0".into(),
        database: dir.join("service.sqlite"),
        worker_token: TOKEN.into(),
        ..ServerConfig::default()
    }
}

/// Starts the server inside this process; returns its base URL.
pub async fn start(config: ServerConfig) -> String {
    let (addr, _handle) = ignition_server::spawn(config).await.expect("server starts");
    format!("http://{addr}")
}

/// Env var that turns this test binary into a server process (see
/// `child_server_process` in the test files).
pub const CHILD_CONFIG_ENV: &str = "IGNITION_TEST_CHILD_SERVER_CONFIG";

/// The server running in a child process: the test binary itself, re-run
/// with the ignored `child_server_process` test selected.
pub struct ServerProcess {
    pub child: Child,
    pub url: String,
}

impl ServerProcess {
    pub fn start(config: &ServerConfig, dir: &std::path::Path) -> ServerProcess {
        let path = dir.join("server.toml");
        std::fs::write(&path, toml::to_string(config).unwrap()).unwrap();
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "child_server_process",
                "--ignored",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(CHILD_CONFIG_ENV, &path)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("server process starts");
        match read_listening_line(&mut child, Duration::from_secs(30)) {
            Some(url) => ServerProcess { child, url },
            None => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("the server process did not print its address");
            }
        }
    }

    /// SIGKILL: no shutdown code runs.
    pub fn kill(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Reads the child's stdout up to `listening on http://ADDR`; the rest of
/// its output is drained on a thread so the pipe never fills.
pub fn read_listening_line(child: &mut Child, timeout: Duration) -> Option<String> {
    let stdout = child.stdout.take().expect("piped stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut sent = false;
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if !sent {
                // The test harness may print its own text before it on the line.
                if let Some((_, rest)) = line.split_once("listening on ") {
                    let _ = tx.send(rest.trim().to_string());
                    sent = true;
                }
            }
        }
    });
    rx.recv_timeout(timeout).ok()
}

/// Runs the server when this binary was started as a child server.
pub fn child_server_main() {
    let Ok(path) = std::env::var(CHILD_CONFIG_ENV) else {
        return;
    };
    let config = ServerConfig::load(Some(std::path::Path::new(&path)), &[]).unwrap();
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        ignition_server::serve(config, async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await
        .unwrap();
    });
}

/// HTTP client of the tests, acting as user and as worker.
#[derive(Clone)]
pub struct Client {
    pub http: reqwest::Client,
    pub url: String,
}

impl Client {
    pub fn new(url: &str) -> Client {
        Client {
            http: reqwest::Client::builder()
                .timeout(Duration::from_secs(30))
                .build()
                .unwrap(),
            url: url.to_string(),
        }
    }

    pub async fn get(&self, path: &str) -> (StatusCode, Value) {
        let r = self
            .http
            .get(format!("{}{path}", self.url))
            .send()
            .await
            .unwrap();
        let status = r.status();
        let text = r.text().await.unwrap();
        (
            status,
            serde_json::from_str(&text).unwrap_or(Value::String(text)),
        )
    }

    pub async fn get_text(&self, path: &str, accept: Option<&str>) -> (StatusCode, String, String) {
        let mut req = self.http.get(format!("{}{path}", self.url));
        if let Some(a) = accept {
            req = req.header("accept", a);
        }
        let r = req.send().await.unwrap();
        let status = r.status();
        let ct = r
            .headers()
            .get("content-type")
            .map(|v| v.to_str().unwrap().to_string())
            .unwrap_or_default();
        (status, ct, r.text().await.unwrap())
    }

    pub async fn post(&self, path: &str, body: &Value, token: Option<&str>) -> (StatusCode, Value) {
        self.post_raw(path, body.to_string(), token).await
    }

    pub async fn post_raw(
        &self,
        path: &str,
        body: String,
        token: Option<&str>,
    ) -> (StatusCode, Value) {
        let mut req = self
            .http
            .post(format!("{}{path}", self.url))
            .header("content-type", "application/json")
            .body(body);
        if let Some(t) = token {
            req = req.bearer_auth(t);
        }
        let r = req.send().await.unwrap();
        let status = r.status();
        let text = r.text().await.unwrap();
        (
            status,
            serde_json::from_str(&text).unwrap_or(Value::String(text)),
        )
    }

    pub async fn delete(&self, path: &str) -> StatusCode {
        self.http
            .delete(format!("{}{path}", self.url))
            .send()
            .await
            .unwrap()
            .status()
    }

    pub async fn submit(&self, settings: Value) -> String {
        let (status, body) = self
            .post(
                "/v1/jobs",
                &json!({ "scenario": { "bundled": "lander-3dof" }, "settings": settings }),
                None,
            )
            .await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
        body["id"].as_str().unwrap().to_string()
    }

    pub async fn claim(&self, worker: &str, capacity: u32) -> Vec<Value> {
        self.claim_wait(worker, capacity, 0).await
    }

    pub async fn claim_wait(&self, worker: &str, capacity: u32, wait_ms: u64) -> Vec<Value> {
        let (status, body) = self
            .post(
                "/v1/tasks/claim",
                &json!({ "worker_id": worker, "capacity": capacity, "wait_ms": wait_ms }),
                Some(TOKEN),
            )
            .await;
        assert_eq!(status, StatusCode::OK, "{body}");
        body["tasks"].as_array().unwrap().clone()
    }

    pub async fn result(&self, task: &Value, result: &TaskResult) -> (StatusCode, Value) {
        self.result_with_token(task, task["attempt_token"].as_str().unwrap(), result)
            .await
    }

    pub async fn result_with_token(
        &self,
        task: &Value,
        token: &str,
        result: &TaskResult,
    ) -> (StatusCode, Value) {
        let id = task["task_id"].as_i64().unwrap();
        self.post(
            &format!("/v1/tasks/{id}/result"),
            &json!({ "attempt_token": token, "result": result }),
            Some(TOKEN),
        )
        .await
    }

    pub async fn heartbeat(&self, task: &Value) -> (StatusCode, Value) {
        let id = task["task_id"].as_i64().unwrap();
        self.post(
            &format!("/v1/tasks/{id}/heartbeat"),
            &json!({ "attempt_token": task["attempt_token"] }),
            Some(TOKEN),
        )
        .await
    }

    pub async fn job(&self, id: &str) -> Value {
        let (status, body) = self.get(&format!("/v1/jobs/{id}")).await;
        assert_eq!(status, StatusCode::OK, "{body}");
        body
    }

    /// Polls the job until `done(job)` holds, failing after `timeout`.
    pub async fn wait_job(
        &self,
        id: &str,
        timeout: Duration,
        done: impl Fn(&Value) -> bool,
    ) -> Value {
        let start = Instant::now();
        loop {
            let job = self.job(id).await;
            if done(&job) {
                return job;
            }
            assert!(
                start.elapsed() < timeout,
                "job did not get there in {timeout:?}: {job:#}"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
}

/// A trajectory of the lander's shape (7 states, 3 thrust components, no
/// fins) whose ignition point is `p`.
pub fn trajectory(p: [f64; 3]) -> Trajectory {
    let nodes = 5;
    let (tau_a, tau_p) = (40.0, 40.0);
    let states: Vec<Vec<f64>> = (0..nodes)
        .map(|k| {
            let s = k as f64 / (nodes - 1) as f64;
            vec![
                2000.0 - 100.0 * s,
                p[0] * s,
                p[1] * s,
                p[2] * s,
                1.0,
                2.0,
                3.0,
            ]
        })
        .collect();
    Trajectory {
        format: FORMAT.into(),
        nodes,
        tau_a,
        tau_p,
        x0: states[0].clone(),
        t: Trajectory::node_times(nodes, tau_a, tau_p),
        states,
        thrust: vec![vec![0.0, 0.0, 0.5]; nodes],
        fins: vec![vec![]; nodes],
        ignition_point: p,
        extra: Default::default(),
    }
}

pub fn accepted(p: [f64; 3]) -> TaskResult {
    TaskResult {
        outcome: Outcome::Accepted,
        ignition_point: Some(p),
        trajectory: Some(trajectory(p)),
        support_value: None,
        stats: SolveStats {
            scp_iterations: 7,
            wall_s: 0.01,
            ..SolveStats::default()
        },
        message: None,
    }
}

/// An accepted result for a task of any spec: support tasks also report
/// their value along the direction.
pub fn accepted_for(task: &Value, p: [f64; 3]) -> TaskResult {
    let mut r = accepted(p);
    if let Some(d) = task["task"]["spec"]["direction"].as_array() {
        if task["task"]["spec"]["kind"] == "support" {
            let d: Vec<f64> = d.iter().map(|v| v.as_f64().unwrap()).collect();
            r.support_value = Some(d[0] * p[0] + d[1] * p[1] + d[2] * p[2]);
        }
    }
    r
}

pub fn rejected(outcome: Outcome) -> TaskResult {
    TaskResult {
        outcome,
        ignition_point: None,
        trajectory: None,
        support_value: None,
        stats: SolveStats::default(),
        message: Some("test rejection".into()),
    }
}
