//! The one harness of the service tests: [`spawn_app`] starts a server on
//! a temp database (inside this process, or as an `ignition serve` child
//! process that can be SIGKILLed and restarted on the same port) and hands
//! back a [`TestApp`] with its URL, its temp dir and a typed client that
//! speaks the protocol types. Also: worker child processes, and results
//! with the real trajectory shape.

use ignition_server::ServerConfig;
use ignition_shared::protocol::{
    AttemptRequest, ClaimRequest, ClaimResponse, ClaimedTask, CreateJob, ErrorBody,
    HeartbeatResponse, Job, JobCancelled, JobCreated, JobSettingsRequest, ReleaseResponse,
    ResultRequest, ResultResponse, SamplerKind, ScenarioInput, TaskSpec,
};
use ignition_shared::trajectory::{Trajectory, FORMAT};
use ignition_shared::wire::{Outcome, SolveStats, TaskResult};
use ignition_worker::WorkerConfig;
use reqwest::StatusCode;
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

pub const TOKEN: &str = "test-token";

/// The `ignition` binary of this build.
pub const BIN: &str = env!("CARGO_BIN_EXE_ignition");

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

/// Where the server of a [`TestApp`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Launch {
    /// A task of this process's runtime.
    InProcess,
    /// An `ignition serve` child process: SIGKILL and restart it.
    Process,
}

/// A server on a temp database and a client for it.
pub struct TestApp {
    pub url: String,
    pub api: ApiClient,
    pub dir: PathBuf,
    pub config: ServerConfig,
    server: Server,
}

enum Server {
    InProcess(tokio::task::JoinHandle<anyhow::Result<()>>),
    Process(ChildProcess),
    Stopped,
}

/// A server inside this process with the default test settings.
pub async fn spawn_app(name: &str) -> TestApp {
    TestApp::spawn(name, Launch::InProcess, |_| {}).await
}

impl TestApp {
    /// Starts a server as `launch` says, with the test settings changed by
    /// `configure`.
    pub async fn spawn(
        name: &str,
        launch: Launch,
        configure: impl FnOnce(&mut ServerConfig),
    ) -> TestApp {
        let dir = temp_dir(name);
        // Without client keys unless a test asks for them (the keys tests).
        let mut config = ServerConfig {
            bind: "127.0.0.1:0".into(),
            database: dir.join("service.sqlite"),
            worker_token: TOKEN.into(),
            auth: ignition_server::config::AuthMode::None,
            ..ServerConfig::default()
        };
        if launch == Launch::Process {
            // A restart must come back on the same address.
            config.bind = format!("127.0.0.1:{}", free_port());
        }
        configure(&mut config);
        let (url, server) = start(&config, &dir, launch).await;
        TestApp {
            api: ApiClient::new(&url),
            url,
            dir,
            config,
            server,
        }
    }

    /// Stops the server at once: SIGKILL for a process (no shutdown code
    /// runs), abort for an in-process one.
    pub fn kill_server(&mut self) {
        match std::mem::replace(&mut self.server, Server::Stopped) {
            Server::InProcess(handle) => handle.abort(),
            Server::Process(child) => child.sigkill(),
            Server::Stopped => {}
        }
    }

    /// Stops a server process as `kill -TERM` does (its graceful shutdown
    /// runs); its exit status, or None if it is not a process or did not
    /// exit within `timeout`.
    pub fn terminate_server(&mut self, timeout: Duration) -> Option<ExitStatus> {
        match std::mem::replace(&mut self.server, Server::Stopped) {
            Server::Process(child) => Some(child.sigterm(timeout)),
            other => {
                self.server = other;
                None
            }
        }
    }

    /// Starts the server again on the same database and address.
    pub async fn restart_server(&mut self) {
        let launch = match self.server {
            Server::InProcess(_) => Launch::InProcess,
            Server::Process(_) => Launch::Process,
            Server::Stopped => Launch::Process,
        };
        self.kill_server();
        let (url, server) = start(&self.config, &self.dir, launch).await;
        assert!(
            launch == Launch::InProcess || url == self.url,
            "restarted on {url}, not {}",
            self.url
        );
        self.url = url;
        self.api = ApiClient::new(&self.url);
        self.server = server;
    }

    /// Settings of a worker of this server: one thread, quick retries.
    pub fn worker_config(&self, worker_id: &str) -> WorkerConfig {
        WorkerConfig {
            server: self.url.clone(),
            token: TOKEN.into(),
            threads: 1,
            worker_id: worker_id.into(),
            claim_wait_ms: 1000,
            ..WorkerConfig::default()
        }
    }
}

impl Drop for TestApp {
    fn drop(&mut self) {
        self.kill_server();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

async fn start(config: &ServerConfig, dir: &Path, launch: Launch) -> (String, Server) {
    match launch {
        Launch::InProcess => {
            let (addr, handle) = ignition_server::spawn(config.clone())
                .await
                .expect("server starts");
            (
                format!("{}://{addr}", config.scheme()),
                Server::InProcess(handle),
            )
        }
        Launch::Process => {
            let path = dir.join("server.toml");
            std::fs::write(&path, toml::to_string(config).unwrap()).unwrap();
            let mut child = Command::new(BIN)
                .args(["serve", "--config"])
                .arg(&path)
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit())
                .spawn()
                .expect("ignition serve starts");
            let url = read_listening_line(&mut child, Duration::from_secs(60));
            let child = ChildProcess(child);
            match url {
                Some(url) => (url, Server::Process(child)),
                None => {
                    child.sigkill();
                    panic!("ignition serve did not print its address");
                }
            }
        }
    }
}

/// A port that was free a moment ago.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Reads the child's stdout up to `listening on http(s)://ADDR`; the rest of
/// its output is drained on a thread so the pipe never fills.
fn read_listening_line(child: &mut Child, timeout: Duration) -> Option<String> {
    let stdout = child.stdout.take().expect("piped stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut sent = false;
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if !sent {
                if let Some((_, rest)) = line.split_once("listening on ") {
                    let _ = tx.send(rest.trim().to_string());
                    sent = true;
                }
            }
        }
    });
    rx.recv_timeout(timeout).ok()
}

/// A child process (server or worker), killed when dropped.
pub struct ChildProcess(pub Child);

impl ChildProcess {
    /// `ignition work` with one solver thread.
    pub fn cli_worker(url: &str, worker_id: &str) -> ChildProcess {
        ChildProcess(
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
                    worker_id,
                ])
                .stdout(Stdio::null())
                .stderr(Stdio::inherit())
                .spawn()
                .expect("ignition work starts"),
        )
    }

    /// This test binary re-run as a worker: the ignored
    /// `workers::child_worker_process` entry calls [`child_worker_main`].
    pub fn test_worker(url: &str, worker_id: &str) -> ChildProcess {
        ChildProcess(
            Command::new(std::env::current_exe().unwrap())
                .args([
                    "--exact",
                    "workers::child_worker_process",
                    "--ignored",
                    "--test-threads=1",
                ])
                .env(CHILD_WORKER_ENV, format!("{url} {worker_id}"))
                .stdout(Stdio::null())
                .stderr(Stdio::inherit())
                .spawn()
                .expect("worker process starts"),
        )
    }

    /// SIGKILL: no shutdown code runs.
    pub fn sigkill(mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }

    /// SIGTERM, then the exit status (bounded wait). Blocks the calling
    /// thread; the tests run on a multi-thread runtime so that a server
    /// inside the test process keeps answering meanwhile.
    pub fn sigterm(mut self, timeout: Duration) -> ExitStatus {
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
                "process did not stop after SIGTERM"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for ChildProcess {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Env var that turns this test binary into a worker process.
const CHILD_WORKER_ENV: &str = "IGNITION_TEST_CHILD_WORKER";

/// Runs the real solver as a worker when this binary was started by
/// [`ChildProcess::test_worker`].
pub fn child_worker_main() {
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
        std::sync::Arc::new(ignition_worker::SolverExecutor::new()),
        ignition_worker::shutdown_signal(),
    ))
    .unwrap();
}

/// An answer of the API: its status and the protocol type of its body,
/// or the error body.
#[derive(Debug)]
pub struct Reply<T> {
    pub status: StatusCode,
    pub body: Result<T, ErrorBody>,
}

impl<T: std::fmt::Debug> Reply<T> {
    /// The body of a success, failing the test otherwise.
    pub fn ok(self) -> T {
        match self.body {
            Ok(body) => body,
            Err(e) => panic!("{}: {e:?}", self.status),
        }
    }

    /// The body of a failure, failing the test otherwise.
    pub fn error(self) -> ErrorBody {
        match self.body {
            Ok(body) => panic!("{} is no failure: {body:?}", self.status),
            Err(e) => e,
        }
    }
}

/// HTTP client of the tests, acting as user and as worker, in the
/// protocol types; the raw methods send and read any JSON.
#[derive(Clone)]
pub struct ApiClient {
    pub http: reqwest::Client,
    pub url: String,
}

impl ApiClient {
    pub fn new(url: &str) -> ApiClient {
        ApiClient::trusting(url, None)
    }

    /// A client that verifies an https:// server against `ca_file` alone
    /// (else the system's roots), as workers and the CLI do.
    pub fn trusting(url: &str, ca_file: Option<&Path>) -> ApiClient {
        ApiClient {
            http: ignition_worker::tls::client_builder("ca_file", ca_file)
                .unwrap()
                .timeout(Duration::from_secs(30))
                .build()
                .unwrap(),
            url: url.to_string(),
        }
    }

    async fn decode<T: DeserializeOwned>(response: reqwest::Response) -> Reply<T> {
        let status = response.status();
        let text = response.text().await.unwrap();
        let body = if status.is_success() {
            Ok(serde_json::from_str(&text)
                .unwrap_or_else(|e| panic!("{status} body is not the protocol type: {e}: {text}")))
        } else {
            Err(serde_json::from_str(&text)
                .unwrap_or_else(|e| panic!("{status} body is no error body: {e}: {text}")))
        };
        Reply { status, body }
    }

    /// GET of a JSON route, in its protocol type.
    pub async fn get_as<T: DeserializeOwned>(&self, path: &str) -> Reply<T> {
        let r = self
            .http
            .get(format!("{}{path}", self.url))
            .send()
            .await
            .unwrap();
        Self::decode(r).await
    }

    /// POST of a protocol body.
    pub async fn post_as<T: DeserializeOwned>(
        &self,
        path: &str,
        body: &impl Serialize,
        token: Option<&str>,
    ) -> Reply<T> {
        let mut req = self.http.post(format!("{}{path}", self.url)).json(body);
        if let Some(t) = token {
            req = req.bearer_auth(t);
        }
        Self::decode(req.send().await.unwrap()).await
    }

    /// GET, the body as JSON (a string if it is none).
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

    /// GET, the body as text with its content type.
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

    /// POST of any JSON, the answer as JSON.
    pub async fn post(&self, path: &str, body: &Value, token: Option<&str>) -> (StatusCode, Value) {
        self.post_raw(path, body.to_string(), token).await
    }

    /// POST of any text as a JSON body.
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

    /// DELETE, the body as JSON (`null` if it is none).
    pub async fn delete_json(&self, path: &str) -> (StatusCode, Value) {
        let r = self
            .http
            .delete(format!("{}{path}", self.url))
            .send()
            .await
            .unwrap();
        let status = r.status();
        let text = r.text().await.unwrap();
        (status, serde_json::from_str(&text).unwrap_or(Value::Null))
    }

    pub async fn delete(&self, path: &str) -> StatusCode {
        self.http
            .delete(format!("{}{path}", self.url))
            .send()
            .await
            .unwrap()
            .status()
    }

    /// Submits a job on the bundled lander; returns its id.
    pub async fn submit(&self, settings: JobSettingsRequest) -> String {
        let created: JobCreated = self
            .post_as(
                "/v1/jobs",
                &CreateJob::bundled("lander-3dof", settings),
                None,
            )
            .await
            .ok();
        created.id
    }

    pub async fn job(&self, id: &str) -> Job {
        self.get_as(&format!("/v1/jobs/{id}")).await.ok()
    }

    pub async fn cancel(&self, id: &str) -> Reply<JobCancelled> {
        self.post_as(&format!("/v1/jobs/{id}/cancel"), &(), None)
            .await
    }

    /// Polls the job until `done(job)` holds, failing after `timeout`.
    pub async fn wait_job(&self, id: &str, timeout: Duration, done: impl Fn(&Job) -> bool) -> Job {
        let start = Instant::now();
        loop {
            let job = self.job(id).await;
            if done(&job) {
                return job;
            }
            assert!(
                start.elapsed() < timeout,
                "job did not get there in {timeout:?}: {job:#?}"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    pub async fn claim(&self, worker: &str, capacity: u32) -> Vec<ClaimedTask> {
        self.claim_wait(worker, capacity, 0).await
    }

    pub async fn claim_wait(&self, worker: &str, capacity: u32, wait_ms: u64) -> Vec<ClaimedTask> {
        let request = ClaimRequest {
            worker_id: worker.into(),
            capacity,
            threads: None,
            wait_ms,
            build: Some(ignition_shared::protocol::BuildInfo::library()),
        };
        let claimed: ClaimResponse = self
            .post_as("/v1/tasks/claim", &request, Some(TOKEN))
            .await
            .ok();
        claimed.tasks
    }

    pub async fn result(&self, task: &ClaimedTask, result: &TaskResult) -> Reply<ResultResponse> {
        self.result_with_token(task, &task.attempt_token, result)
            .await
    }

    pub async fn result_with_token(
        &self,
        task: &ClaimedTask,
        token: &str,
        result: &TaskResult,
    ) -> Reply<ResultResponse> {
        let body = ResultRequest {
            attempt_token: token.into(),
            result: result.clone(),
            build: Some(ignition_shared::protocol::BuildInfo::library()),
        };
        self.post_as(
            &format!("/v1/tasks/{}/result", task.task_id),
            &body,
            Some(TOKEN),
        )
        .await
    }

    pub async fn heartbeat(&self, task: &ClaimedTask) -> Reply<HeartbeatResponse> {
        self.post_as(
            &format!("/v1/tasks/{}/heartbeat", task.task_id),
            &attempt(task),
            Some(TOKEN),
        )
        .await
    }

    pub async fn release(&self, task: &ClaimedTask) -> Reply<ReleaseResponse> {
        self.post_as(
            &format!("/v1/tasks/{}/release", task.task_id),
            &attempt(task),
            Some(TOKEN),
        )
        .await
    }

    /// (task id, pid) of every stored point of the job.
    pub async fn point_ids(&self, id: &str) -> Vec<(i64, u64)> {
        let page: ignition_shared::protocol::PointPage = self
            .get_as(&format!("/v1/jobs/{id}/points?limit=10000"))
            .await
            .ok();
        page.items.iter().map(|p| (p.task_id, p.pid)).collect()
    }

    /// (tasks finished, volume) after each accepted point.
    pub async fn volume_history(&self, id: &str) -> Vec<(u64, f64)> {
        let history: ignition_shared::protocol::VolumeHistory = self
            .get_as(&format!("/v1/jobs/{id}/volume-history"))
            .await
            .ok();
        history
            .items
            .iter()
            .map(|r| (r.tasks_finished, r.volume))
            .collect()
    }

    /// A finished job's invariants: every task counted, pids 0..n, one
    /// point per task at most, counts in agreement. Returns its points.
    pub async fn check_finished(&self, id: &str, job: &Job) -> Vec<(i64, u64)> {
        assert_eq!(
            job.status,
            ignition_shared::protocol::JobStatus::Done,
            "{job:#?}"
        );
        assert_eq!(job.progress.done, job.progress.target);
        let pts = self.point_ids(id).await;
        let pids: Vec<u64> = pts.iter().map(|p| p.1).collect();
        assert_eq!(pids, (0..pts.len() as u64).collect::<Vec<_>>());
        let tasks: std::collections::HashSet<i64> = pts.iter().map(|p| p.0).collect();
        assert_eq!(tasks.len(), pts.len(), "a task yielded two points");
        assert_eq!(job.progress.accepted, pts.len() as u64);
        // The initial min-fuel point at least; how many expansions converge
        // is the solver's business, not the service's.
        assert!(!pts.is_empty(), "{job:#?}");
        assert!(job.volume >= 0.0, "{job:#?}");
        pts
    }
}

fn attempt(task: &ClaimedTask) -> AttemptRequest {
    AttemptRequest {
        attempt_token: task.attempt_token.clone(),
    }
}

/// The job no longer plans or runs tasks.
pub fn finished(job: &Job) -> bool {
    !job.status.is_active()
}

/// Settings of a submission.
pub fn settings(iterations: u64) -> JobSettingsRequest {
    JobSettingsRequest {
        iterations: Some(iterations),
        ..JobSettingsRequest::default()
    }
}

/// Nodes of the bundled lander scenario, the grid its certificates are on.
pub const LANDER_NODES: usize = 41;

/// A trajectory of the lander scenario's shape (41 nodes, 7 states, 6
/// controls all called thrust, no fins) whose ignition point is `p`.
pub fn trajectory(p: [f64; 3]) -> Trajectory {
    let nodes = LANDER_NODES;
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
        thrust: vec![vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.5]; nodes],
        fins: vec![vec![]; nodes],
        ignition_point: p,
        extra: Default::default(),
    }
}

/// This library's build as JSON, for hand-written work-protocol bodies.
pub fn build() -> Value {
    serde_json::to_value(ignition_shared::protocol::BuildInfo::library()).unwrap()
}

pub fn accepted(p: [f64; 3]) -> TaskResult {
    TaskResult {
        outcome: Outcome::Accepted,
        ignition_point: Some(p),
        trajectory: Some(trajectory(p)),
        support_value: None,
        support_normal: None,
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
pub fn accepted_for(task: &ClaimedTask, p: [f64; 3]) -> TaskResult {
    let mut r = accepted(p);
    if let TaskSpec::Support { direction: d } = task.task.spec {
        r.support_value = Some(d[0] * p[0] + d[1] * p[1] + d[2] * p[2]);
    }
    r
}

pub fn rejected(outcome: Outcome) -> TaskResult {
    TaskResult {
        outcome,
        ignition_point: None,
        trajectory: None,
        support_value: None,
        support_normal: None,
        stats: SolveStats::default(),
        message: Some("test rejection".into()),
    }
}

impl TestApp {
    /// Runs one in-process worker (the real solver, one thread) until no
    /// task has come for 2 s: every queued job is then finished.
    pub async fn run_worker_until_idle(&self, worker_id: &str) {
        self.run_worker_until_idle_as(worker_id, TOKEN).await
    }

    /// [`TestApp::run_worker_until_idle`] with `token` as its credential.
    pub async fn run_worker_until_idle_as(&self, worker_id: &str, token: &str) {
        self.run_worker_until_idle_with(worker_id, |w| w.token = token.into())
            .await
    }

    /// [`TestApp::run_worker_until_idle`] with its settings changed by
    /// `configure`.
    pub async fn run_worker_until_idle_with(
        &self,
        worker_id: &str,
        configure: impl FnOnce(&mut WorkerConfig),
    ) {
        let mut worker = WorkerConfig {
            claim_wait_ms: 500,
            heartbeat_interval_ms: 500,
            idle_exit_seconds: 2,
            ..self.worker_config(worker_id)
        };
        configure(&mut worker);
        tokio::time::timeout(
            Duration::from_secs(300),
            ignition_worker::run(
                worker,
                std::sync::Arc::new(ignition_worker::SolverExecutor::with_threads(1).unwrap()),
                std::future::pending::<()>(),
            ),
        )
        .await
        .expect("the worker finishes the queued jobs and goes idle")
        .unwrap();
    }

    /// Submits a job of `tasks` tasks on `scenario` (facet sampler, seed 1).
    pub async fn submit_scenario(&self, scenario: ScenarioInput, tasks: u64) -> String {
        let created: JobCreated = self
            .api
            .post_as(
                "/v1/jobs",
                &CreateJob {
                    scenario,
                    settings: JobSettingsRequest {
                        iterations: Some(tasks),
                        sampler: Some(SamplerKind::Facet),
                        seed: Some(1),
                        ..Default::default()
                    },
                },
                None,
            )
            .await
            .ok();
        created.id
    }
}

/// Runs `ignition ARGS` against `url` off the async threads; (success,
/// stdout, stderr).
pub async fn cli(url: &str, args: &[&str]) -> (bool, String, String) {
    let url = url.to_string();
    let args: Vec<String> = args.iter().map(|a| a.to_string()).collect();
    tokio::task::spawn_blocking(move || {
        let out = Command::new(BIN)
            .args(&args)
            .env("IGNITION_SERVER_URL", &url)
            .env("IGNITION_CLIENT_CONFIG", "/nonexistent/client.toml")
            .env_remove("IGNITION_CA_FILE")
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    })
    .await
    .unwrap()
}
