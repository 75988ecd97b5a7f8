//! Horizontal scaling of the job service: a real `ignition serve` process on
//! a temp SQLite file, a fresh `lander-3dof` job per phase, run first by one
//! and then by two `ignition work --threads 1` processes. Prints the tasks
//! finished per minute in each phase's steady-state window (after a warm-up
//! that covers worker start-up and the job's initial solve) and the ratio,
//! over repeats (median, min, max). Beside the rates it prints how much of
//! their time the workers held a lease (near 100%: the server never kept
//! them waiting) and the time per task, so that a ratio below 2 can be told
//! apart: a server bottleneck shows as idle workers, missing cores as
//! slower tasks.
//!
//! `cargo bench --bench workers`; sizes from the environment:
//! IGNITION_BENCH_WINDOW_S (measured seconds per phase, default 60),
//! IGNITION_BENCH_WARMUP_S (default 10), IGNITION_BENCH_REPEATS (default 3),
//! IGNITION_BENCH_ITERATIONS (tasks per job, default 1000000: the job
//! outlasts the phase, which cancels it).
//!
//! `IGNITION_BENCH_PART=simulated` runs the server-cost part instead: a
//! `kerbin-rtls` job of IGNITION_BENCH_RESULTS (default 10000) results,
//! posted through the real work protocol by IGNITION_BENCH_SIM_WORKERS
//! (default 4) simulated workers of IGNITION_BENCH_SIM_THREADS (default 4)
//! slots each. A slot claims a task, sleeps IGNITION_BENCH_TASK_MS (default
//! 200, the booster's median subproblem) and posts a booster-size result: the
//! real initial solve's certificate, with the ignition point a synthetic
//! booster-sized set gives for the task (`reach::synthetic`). It reports the
//! server's CPU per result and share of a core per stretch of results, and
//! its resident memory as the job grows.

mod common;

use ignition::client::ServiceClient;
use ignition_shared::mission::Mission;
use ignition_shared::protocol::{
    ClaimRequest, ClaimResponse, CreateJob, Job, JobSettingsRequest, JobStatus, ResultRequest,
    SamplerKind,
};
use ignition_shared::reach::execute::execute_task;
use ignition_shared::reach::sampler::Expansion;
use ignition_shared::reach::synthetic::{SyntheticAnswer, SyntheticSet};
use ignition_shared::scenario::Scenario;
use ignition_shared::wire::{ExpansionTask, Objective, Outcome, TaskResult, TaskSpec};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const TOKEN: &str = "bench-token";
const IGNITION: &str = env!("CARGO_BIN_EXE_ignition");

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A child process that is killed when dropped.
struct Process(Child);

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `ignition serve` on a free port; returns it and its URL.
fn start_server(dir: &Path) -> (Process, String) {
    let mut child = Command::new(IGNITION)
        .args([
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--token",
            TOKEN,
            "--database",
        ])
        .arg(dir.join("bench.sqlite"))
        .env("IGNITION_SERVER__MAX_ITERATIONS", "100000000")
        // A killed worker counts as connected, and sizes the job's queue,
        // until this timeout: shorter than the warm-up, so one phase's
        // workers are gone before the next phase's window.
        .env("IGNITION_SERVER__WORKER_TIMEOUT_SECONDS", "8")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("ignition serve starts");
    let stdout = child.stdout.take().expect("piped stdout");
    let process = Process(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(url) = line.strip_prefix("listening on ") {
                let _ = tx.send(url.trim().to_string());
            }
        }
    });
    let url = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the server prints its address");
    (process, url)
}

fn start_worker(url: &str, name: &str) -> Process {
    Process(
        Command::new(IGNITION)
            .args(["work", "--server", url, "--token", TOKEN, "--threads", "1"])
            .args(["--worker-id", name])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("ignition work starts"),
    )
}

/// CPU time (user + system) process `pid` has used, s; 0 where /proc
/// cannot tell.
fn cpu_seconds(pid: u32) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return 0.0;
    };
    // Fields after the parenthesised command name, which may hold spaces.
    let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
        return 0.0;
    };
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of stat(5), 12 and 13 after the name.
    let ticks: f64 = [11, 12]
        .iter()
        .filter_map(|&i| fields.get(i)?.parse::<f64>().ok())
        .sum();
    // SAFETY: sysconf only reads a system constant.
    let per_second = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    ticks / per_second.max(1.0)
}

/// Seconds from lease to result summed over every task the server has
/// taken a result for (its `ignition_task_latency_seconds` histogram).
async fn leased_seconds(http: &reqwest::Client, url: &str) -> f64 {
    let text = http
        .get(format!("{url}/metrics"))
        .send()
        .await
        .expect("metrics")
        .text()
        .await
        .expect("metrics text");
    text.lines()
        .find_map(|l| l.strip_prefix("ignition_task_latency_seconds_sum "))
        .and_then(|v| v.trim().parse().ok())
        .expect("task latency sum in /metrics")
}

/// What one phase measured.
struct Phase {
    tasks_per_min: f64,
    /// CPU seconds of the worker processes per finished task.
    worker_cpu_per_task: f64,
    /// CPU of the server process, in cores.
    server_cores: f64,
    /// Share of the window's tasks that were accepted.
    accepted: f64,
    /// Mean seconds from lease to result of the window's tasks.
    task_seconds: f64,
    /// Share of the workers' time spent holding a lease: 1 means no worker
    /// ever waited for the server.
    busy: f64,
}

impl Phase {
    fn describe(&self) -> String {
        format!(
            "{:.1} tasks/min, {:.3} s per task (lease to result), workers busy {:.0}%, \
             {:.3} worker cpu-s per task, {:.0}% accepted, server {:.1}% of a core",
            self.tasks_per_min,
            self.task_seconds,
            100.0 * self.busy,
            self.worker_cpu_per_task,
            100.0 * self.accepted,
            100.0 * self.server_cores
        )
    }
}

async fn job_status(url: &str, job: &str) -> Job {
    ServiceClient::new(url, None)
        .expect("client")
        .job(job)
        .await
        .expect("job status")
}

/// Submits a bundled scenario's job; its id.
async fn submit(url: &str, scenario: &str, settings: JobSettingsRequest) -> String {
    ServiceClient::new(url, None)
        .expect("client")
        .submit(&CreateJob::bundled(scenario, settings))
        .await
        .expect("job submission")
        .id
}

/// Tasks finished per minute by `workers` processes on a fresh job.
async fn phase(
    http: &reqwest::Client,
    url: &str,
    server_pid: u32,
    workers: usize,
    iterations: u64,
    warmup: Duration,
    window: Duration,
) -> Phase {
    let settings = JobSettingsRequest {
        iterations: Some(iterations),
        ..JobSettingsRequest::default()
    };
    let job = submit(url, "lander-3dof", settings).await;
    let procs: Vec<Process> = (0..workers)
        .map(|i| start_worker(url, &format!("bench-worker-{i}")))
        .collect();
    // Warm-up: worker start-up and the initial solve, which only one
    // worker can run, stay out of the window.
    let ready = Instant::now();
    loop {
        let status = job_status(url, &job).await;
        assert!(status.status.is_active(), "{status:?}");
        if status.progress.accepted > 0 {
            break;
        }
        assert!(
            ready.elapsed() < Duration::from_secs(600),
            "no initial point after 600 s"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    tokio::time::sleep(warmup).await;
    let done = |s: &Job| s.progress.done;
    let accepted = |s: &Job| s.progress.accepted;
    let worker_cpu = || procs.iter().map(|p| cpu_seconds(p.0.id())).sum::<f64>();
    let start = Instant::now();
    let status0 = job_status(url, &job).await;
    let (worker0, server0) = (worker_cpu(), cpu_seconds(server_pid));
    let leased0 = leased_seconds(http, url).await;
    tokio::time::sleep(window).await;
    let status1 = job_status(url, &job).await;
    let leased1 = leased_seconds(http, url).await;
    let (first, last) = (done(&status0), done(&status1));
    let (worker1, server1) = (worker_cpu(), cpu_seconds(server_pid));
    let elapsed = start.elapsed().as_secs_f64();
    drop(procs);
    http.post(format!("{url}/v1/jobs/{job}/cancel"))
        .send()
        .await
        .expect("job cancel");
    let finished = (last - first) as f64;
    Phase {
        tasks_per_min: finished * 60.0 / elapsed,
        worker_cpu_per_task: (worker1 - worker0) / finished.max(1.0),
        server_cores: (server1 - server0) / elapsed,
        accepted: (accepted(&status1) - accepted(&status0)) as f64 / finished.max(1.0),
        task_seconds: (leased1 - leased0) / finished.max(1.0),
        busy: (leased1 - leased0) / (workers as f64 * elapsed),
    }
}

fn summary(values: &[f64]) -> (f64, f64, f64) {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    (median, v[0], v[n - 1])
}

/// The answer a simulated worker posts for `task`.
fn simulated_result(
    task: &ExpansionTask,
    initial: &TaskResult,
    set: &Mutex<SyntheticSet>,
    task_ms: u64,
) -> TaskResult {
    let expansion = match task.spec {
        TaskSpec::Initial { .. } => return initial.clone(),
        TaskSpec::Ray { origin, direction } => Expansion::Ray {
            origin_point: 0,
            origin,
            direction,
        },
        TaskSpec::Support { direction } => Expansion::Support {
            warm_point: 0,
            direction,
            facet: None,
        },
    };
    let answer = set.lock().expect("synthetic set").answer(&expansion);
    let mut result = initial.clone();
    result.stats.wall_s = task_ms as f64 / 1000.0;
    match answer {
        SyntheticAnswer::Accepted {
            point,
            support_value,
            support_normal,
        } => {
            result.ignition_point = Some(point);
            result.support_value = support_value;
            result.support_normal = support_normal;
            if let Some(t) = result.trajectory.as_mut() {
                t.ignition_point = point;
            }
        }
        SyntheticAnswer::Rejected => {
            result.outcome = Outcome::NotConverged;
            result.ignition_point = None;
            result.trajectory = None;
            result.support_value = None;
            result.support_normal = None;
            result.message = Some("simulated rejection".into());
        }
    }
    result
}

/// What the simulated worker slots share.
struct Simulation {
    http: reqwest::Client,
    url: String,
    threads: u64,
    initial: TaskResult,
    set: Mutex<SyntheticSet>,
    task_ms: u64,
    stop: std::sync::atomic::AtomicBool,
}

/// One simulated worker slot: claim, sleep, post, until the job is done.
async fn simulated_slot(sim: Arc<Simulation>, name: String) {
    use std::sync::atomic::Ordering;
    let Simulation {
        http,
        url,
        threads,
        initial,
        set,
        task_ms,
        stop,
    } = &*sim;
    let (threads, task_ms) = (*threads, *task_ms);
    while !stop.load(Ordering::Relaxed) {
        let claim = http
            .post(format!("{url}/v1/tasks/claim"))
            .bearer_auth(TOKEN)
            .json(&ClaimRequest {
                worker_id: name.clone(),
                capacity: 1,
                threads: Some(threads as u32),
                wait_ms: 1000,
                build: Some(ignition_shared::protocol::BuildInfo::library()),
            })
            .send()
            .await;
        let Ok(claim) = claim else { continue };
        let body: ClaimResponse = claim.json().await.expect("claim json");
        for leased in body.tasks {
            tokio::time::sleep(Duration::from_millis(task_ms)).await;
            let result = simulated_result(&leased.task, initial, set, task_ms);
            let ack = http
                .post(format!("{url}/v1/tasks/{}/result", leased.task_id))
                .bearer_auth(TOKEN)
                .json(&ResultRequest {
                    attempt_token: leased.attempt_token,
                    result,
                    build: Some(ignition_shared::protocol::BuildInfo::library()),
                })
                .send()
                .await
                .expect("result posted");
            assert!(
                ack.status().is_success(),
                "result refused: {}",
                ack.status()
            );
        }
    }
}

/// The server's cost per result on a job of booster-size results.
fn simulated(dir: &Path) {
    let results = env_or("IGNITION_BENCH_RESULTS", 10_000);
    let workers = env_or("IGNITION_BENCH_SIM_WORKERS", 4);
    let threads = env_or("IGNITION_BENCH_SIM_THREADS", 4);
    let task_ms = env_or("IGNITION_BENCH_TASK_MS", 200);
    eprintln!("initial solve of kerbin-rtls for the certificate every result carries");
    let mission =
        Mission::new(&Scenario::bundled("kerbin-rtls").expect("bundled")).expect("valid scenario");
    let initial = execute_task(&mission, &ExpansionTask::initial(Objective::MinFuel));
    assert_eq!(initial.outcome, Outcome::Accepted);
    let payload = serde_json::to_string(&initial).expect("json").len();
    let (server, url) = start_server(dir);
    let server_pid = server.0.id();
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let http = reqwest::Client::new();
    rt.block_on(async {
        let rss0 = common::rss_mib(&server_pid.to_string());
        let settings = JobSettingsRequest {
            iterations: Some(results),
            sampler: Some(SamplerKind::Facet),
            seed: Some(1),
            ..JobSettingsRequest::default()
        };
        let job = submit(&url, "kerbin-rtls", settings).await;
        let sim = Arc::new(Simulation {
            http: http.clone(),
            url: url.clone(),
            threads,
            initial,
            set: Mutex::new(SyntheticSet::booster_like(1)),
            task_ms,
            stop: std::sync::atomic::AtomicBool::new(false),
        });
        let mut slots = Vec::new();
        for w in 0..workers {
            for t in 0..threads {
                slots.push(tokio::spawn(simulated_slot(
                    sim.clone(),
                    format!("sim-{w}-{t}"),
                )));
            }
        }
        println!(
            "simulated: {workers} workers x {threads} slots, {task_ms} ms per task, \
             {results} results of {:.0} KiB each, facet sampler",
            payload as f64 / 1024.0
        );
        println!("| results | server CPU per result | server share of a core | server RSS |");
        println!("|---|---|---|---|");
        let start = Instant::now();
        let cpu_start = cpu_seconds(server_pid);
        let (mut last_done, mut last_cpu, mut last_t) = (0u64, cpu_start, 0.0);
        let mut per_result = Vec::new();
        let mut peak_rss = rss0;
        loop {
            tokio::time::sleep(Duration::from_millis(500)).await;
            let status = job_status(&url, &job).await;
            let done = status.progress.done;
            peak_rss = peak_rss.max(common::rss_mib(&server_pid.to_string()));
            let finished = !status.status.is_active();
            if done >= last_done + 1000 || finished {
                let cpu = cpu_seconds(server_pid);
                let t = start.elapsed().as_secs_f64();
                let n = (done - last_done).max(1) as f64;
                per_result.push((cpu - last_cpu) / n);
                println!(
                    "| {last_done} to {done} | {:.2} ms | {:.1}% | {:.0} MiB |",
                    1e3 * (cpu - last_cpu) / n,
                    100.0 * (cpu - last_cpu) / (t - last_t),
                    common::rss_mib(&server_pid.to_string())
                );
                (last_done, last_cpu, last_t) = (done, cpu, t);
            }
            if finished {
                assert_eq!(status.status, JobStatus::Done, "{status:?}");
                assert_eq!(done, results);
                break;
            }
            assert!(
                start.elapsed() < Duration::from_secs(3600),
                "job not done in an hour"
            );
        }
        sim.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for s in slots {
            let _ = s.await;
        }
        let wall = start.elapsed().as_secs_f64();
        let (m, lo, hi) = summary(&per_result);
        println!(
            "{results} results in {wall:.1} s ({:.1}/s); server CPU per result by stretch: \
             median {:.2} ms, min {:.2}, max {:.2}; whole job {:.1}% of a core; \
             RSS {rss0:.0} MiB before the job, peak {peak_rss:.0} MiB",
            results as f64 / wall,
            1e3 * m,
            1e3 * lo,
            1e3 * hi,
            100.0 * (last_cpu - cpu_start) / wall
        );
    });
    drop(server);
}

fn main() {
    if std::env::var("IGNITION_BENCH_PART").as_deref() == Ok("simulated") {
        let dir =
            std::env::temp_dir().join(format!("ignition-server-bench-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        simulated(&dir);
        let _ = std::fs::remove_dir_all(&dir);
        return;
    }
    let window = Duration::from_secs(env_or("IGNITION_BENCH_WINDOW_S", 60));
    let warmup = Duration::from_secs(env_or("IGNITION_BENCH_WARMUP_S", 10));
    let repeats = env_or("IGNITION_BENCH_REPEATS", 3).max(1);
    let iterations = env_or("IGNITION_BENCH_ITERATIONS", 1_000_000);
    let dir = std::env::temp_dir().join(format!("ignition-workers-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (server, url) = start_server(&dir);
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let http = reqwest::Client::new();
    let server_pid = server.0.id();
    let mut one = Vec::new();
    let mut two = Vec::new();
    let mut ratios = Vec::new();
    let mut cpu_one = Vec::new();
    let mut cpu_two = Vec::new();
    let mut busy_one = Vec::new();
    let mut busy_two = Vec::new();
    let mut task_ratio = Vec::new();
    for r in 0..repeats {
        let a = rt.block_on(phase(
            &http, &url, server_pid, 1, iterations, warmup, window,
        ));
        let b = rt.block_on(phase(
            &http, &url, server_pid, 2, iterations, warmup, window,
        ));
        let ratio = b.tasks_per_min / a.tasks_per_min;
        println!(
            "repeat {r}: ratio {ratio:.2}\n  1 worker:  {}\n  2 workers: {}",
            a.describe(),
            b.describe()
        );
        one.push(a.tasks_per_min);
        two.push(b.tasks_per_min);
        cpu_one.push(a.worker_cpu_per_task);
        cpu_two.push(b.worker_cpu_per_task);
        busy_one.push(a.busy);
        busy_two.push(b.busy);
        task_ratio.push(b.task_seconds / a.task_seconds);
        ratios.push(ratio);
    }
    let show = |name: &str, v: &[f64], digits: usize| {
        let (m, lo, hi) = summary(v);
        println!("{name}: median {m:.digits$}, min {lo:.digits$}, max {hi:.digits$}");
    };
    println!(
        "lander-3dof, {}-s window after {}-s warm-up, {repeats} repeats:",
        window.as_secs(),
        warmup.as_secs()
    );
    show("1 worker process, tasks/min", &one, 1);
    show("2 worker processes, tasks/min", &two, 1);
    show("ratio 2/1", &ratios, 2);
    // Workers busy ~100% in both phases means no worker waited for the
    // server: a ratio below 2 then comes from slower solves (the time per
    // task grew), i.e. from cores the two workers did not get.
    show("1 worker, share of time holding a lease", &busy_one, 3);
    show("2 workers, share of time holding a lease", &busy_two, 3);
    show("time per task, 2 workers / 1 worker", &task_ratio, 2);
    show("1 worker, worker cpu-s per task", &cpu_one, 3);
    show("2 workers, worker cpu-s per task", &cpu_two, 3);
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}
