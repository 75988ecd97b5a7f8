//! Queue throughput alone: many concurrent clients claim one task and post a
//! small (rejected) result for it, over loopback HTTP, against a server on a
//! temp SQLite file. Prints tasks/s (median, min, max over repeats).
//!
//! `cargo bench -p ignition-server --bench queue`; sizes from the
//! environment: IGNITION_BENCH_TASKS (per repeat, default 4000),
//! IGNITION_BENCH_CLIENTS (default 32), IGNITION_BENCH_REPEATS (default 5).

use ignition_server::ServerConfig;
use ignition_shared::trajectory::{Trajectory, FORMAT};
use ignition_shared::wire::{Outcome, SolveStats, TaskResult};
use serde_json::{json, Value};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const TOKEN: &str = "bench-token";

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn first_point() -> TaskResult {
    let nodes = 3;
    let p = [0.0, 0.0, 0.0];
    TaskResult {
        outcome: Outcome::Accepted,
        ignition_point: Some(p),
        trajectory: Some(Trajectory {
            format: FORMAT.into(),
            nodes,
            tau_a: 40.0,
            tau_p: 40.0,
            x0: vec![2000.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            t: Trajectory::node_times(nodes, 40.0, 40.0),
            states: vec![vec![2000.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]; nodes],
            thrust: vec![vec![0.0, 0.0, 0.5]; nodes],
            fins: vec![vec![]; nodes],
            ignition_point: p,
            extra: Default::default(),
        }),
        support_value: None,
        stats: SolveStats::default(),
        message: None,
    }
}

fn small_result() -> TaskResult {
    TaskResult {
        outcome: Outcome::NotConverged,
        ignition_point: None,
        trajectory: None,
        support_value: None,
        stats: SolveStats {
            scp_iterations: 30,
            wall_s: 0.0,
            ..SolveStats::default()
        },
        message: None,
    }
}

async fn post(client: &reqwest::Client, url: String, body: &Value) -> Value {
    let r = client
        .post(url)
        .bearer_auth(TOKEN)
        .json(body)
        .send()
        .await
        .expect("request");
    assert!(r.status().is_success(), "{}", r.status());
    r.json().await.expect("json answer")
}

/// CPU time (user + system) this process has used, s.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes only into the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

/// One repeat: a fresh job of `tasks` expansion tasks, drained by `clients`.
async fn repeat(url: &str, tasks: u64, clients: u64) -> f64 {
    let http = reqwest::Client::builder()
        .tcp_nodelay(true)
        .build()
        .unwrap();
    let created = post(
        &http,
        format!("{url}/v1/jobs"),
        &json!({"scenario": {"bundled": "lander-3dof"}, "settings": {"iterations": tasks + 1, "sampler": "random"}}),
    )
    .await;
    let job = created["id"].as_str().unwrap().to_string();
    let claim = json!({"worker_id": "seed", "capacity": 1});
    let initial = post(&http, format!("{url}/v1/tasks/claim"), &claim).await;
    let t = &initial["tasks"][0];
    post(
        &http,
        format!("{url}/v1/tasks/{}/result", t["task_id"]),
        &json!({"attempt_token": t["attempt_token"], "result": first_point()}),
    )
    .await;

    let remaining = Arc::new(AtomicU64::new(tasks));
    let start = Instant::now();
    let mut handles = Vec::new();
    for c in 0..clients {
        let http = http.clone();
        let url = url.to_string();
        let remaining = remaining.clone();
        handles.push(tokio::spawn(async move {
            let claim = json!({"worker_id": format!("bench-{c}"), "capacity": 1, "threads": 1, "wait_ms": 50});
            let result = small_result();
            while remaining.load(Ordering::Relaxed) > 0 {
                let claimed = post(&http, format!("{url}/v1/tasks/claim"), &claim).await;
                for t in claimed["tasks"].as_array().unwrap() {
                    let ack = post(
                        &http,
                        format!("{url}/v1/tasks/{}/result", t["task_id"]),
                        &json!({"attempt_token": t["attempt_token"], "result": result}),
                    )
                    .await;
                    assert_eq!(ack["applied"], true);
                    remaining.fetch_sub(1, Ordering::Relaxed);
                }
            }
        }));
    }
    for h in handles {
        h.await.unwrap();
    }
    let elapsed = start.elapsed().as_secs_f64();
    let status = http
        .get(format!("{url}/v1/jobs/{job}"))
        .send()
        .await
        .unwrap()
        .json::<Value>()
        .await
        .unwrap();
    assert_eq!(status["status"], "done", "{status}");
    assert_eq!(status["progress"]["done"], tasks + 1);
    tasks as f64 / elapsed
}

fn main() {
    let tasks = env_or("IGNITION_BENCH_TASKS", 4000);
    let clients = env_or("IGNITION_BENCH_CLIENTS", 32);
    let repeats = env_or("IGNITION_BENCH_REPEATS", 5);
    let dir = std::env::temp_dir().join(format!("ignition-queue-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = ServerConfig {
        bind: "127.0.0.1:0".into(),
        database: dir.join("bench.sqlite"),
        worker_token: TOKEN.into(),
        max_iterations: 100_000_000,
        ..ServerConfig::default()
    };
    // The server gets its own runtime, as it would in its own process.
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Runtime::new().unwrap();
        rt.block_on(async {
            let (addr, handle) = ignition_server::spawn(config).await.unwrap();
            tx.send(addr).unwrap();
            let _ = handle.await;
        });
    });
    let addr = rx.recv_timeout(Duration::from_secs(30)).unwrap();
    let url = format!("http://{addr}");
    let rt = tokio::runtime::Runtime::new().unwrap();
    let cpu_start = cpu_seconds();
    let mut rates: Vec<f64> = (0..repeats)
        .map(|r| {
            let rate = rt.block_on(repeat(&url, tasks, clients));
            println!("repeat {r}: {rate:.0} tasks/s");
            rate
        })
        .collect();
    // Clients and server share this process: an upper bound of the server's
    // cost, and a throughput measure that does not depend on how many
    // cores other processes leave free.
    let cpu_per_task = (cpu_seconds() - cpu_start) / (tasks * repeats) as f64;
    rates.sort_by(f64::total_cmp);
    let median = if rates.len() % 2 == 1 {
        rates[rates.len() / 2]
    } else {
        0.5 * (rates[rates.len() / 2 - 1] + rates[rates.len() / 2])
    };
    println!(
        "queue throughput (claim + result, {clients} clients, {tasks} tasks x {repeats} repeats, loopback): \
         median {median:.0} tasks/s, min {:.0}, max {:.0}",
        rates[0],
        rates[rates.len() - 1]
    );
    println!(
        "cpu time per task (server and clients together): {:.0} us, i.e. {:.0} tasks per cpu-second",
        cpu_per_task * 1e6,
        1.0 / cpu_per_task
    );
    let _ = std::fs::remove_dir_all(&dir);
}
