//! Queue throughput: many concurrent clients claim one task and post a
//! small (rejected) result for it, over loopback HTTP, against a server on a
//! temp SQLite file. Prints tasks/s (median, min, max over repeats).
//!
//! Then the same with readers: a second, finished job holds
//! `IGNITION_BENCH_POINTS` certified points (default 10,000; ignition
//! points uniform in a ball, so its hull has a few hundred vertices), and
//! `IGNITION_BENCH_READERS` clients (default 20) poll its `/hull` and
//! `/points` in turn, each every `IGNITION_BENCH_POLL_MS` (default 250 ms,
//! four times a dashboard's rate). Repeats without and with readers
//! alternate, so the ratio is measured side by side; the readers' latencies
//! are reported as percentiles.
//!
//! Then the same with `IGNITION_BENCH_STREAMS` (default 100) event streams
//! (`/v1/jobs/{id}/events`, as dashboards open them) following the job being
//! drained, against none, side by side.
//!
//! The server asks for keys, as a shared one does. Jobs are made with an
//! admin key, and every reader has its own key, so each read pays the key
//! lookup and the rate limiter. The throughput repeats alternate the two
//! worker credentials: the configured token (compared in memory) and a
//! worker key (looked up in the database on every request), and report
//! their ratio.
//!
//! `cargo bench -p ignition-server --bench queue`; sizes from the
//! environment: IGNITION_BENCH_TASKS (per repeat, default 4000),
//! IGNITION_BENCH_CLIENTS (default 32), IGNITION_BENCH_REPEATS (default 5).

use ignition_server::ServerConfig;
use ignition_shared::protocol::{
    ClaimRequest, ClaimResponse, CreateJob, Hull, Job, JobCreated, JobSettingsRequest, JobStatus,
    PointPage, ResultRequest, ResultResponse, SamplerKind,
};
use ignition_shared::trajectory::{Trajectory, FORMAT};
use ignition_shared::wire::{Outcome, SolveStats, TaskResult};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const TOKEN: &str = "bench-token";

/// The bearer secrets of the bench: the admin key that makes jobs, the
/// worker credential the draining clients present, and one key per reader.
#[derive(Clone)]
struct Credentials {
    admin: Arc<str>,
    worker: Arc<str>,
    readers: Arc<[String]>,
}

impl Credentials {
    fn with_worker(&self, worker: &str) -> Credentials {
        Credentials {
            worker: worker.into(),
            ..self.clone()
        }
    }
}

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// An accepted result at `p` with a small valid certificate.
fn accepted_at(p: [f64; 3]) -> TaskResult {
    let nodes = 3;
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
        // Support tasks report their value; other tasks ignore it.
        support_value: Some(0.0),
        support_normal: None,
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
        support_normal: None,
        stats: SolveStats {
            scp_iterations: 30,
            wall_s: 0.0,
            ..SolveStats::default()
        },
        message: None,
    }
}

async fn post<B: Serialize, R: DeserializeOwned>(
    client: &reqwest::Client,
    url: String,
    token: &str,
    body: &B,
) -> R {
    let r = client
        .post(url)
        .bearer_auth(token)
        .json(body)
        .send()
        .await
        .expect("request");
    assert!(r.status().is_success(), "{}", r.status());
    r.json().await.expect("json answer")
}

async fn get<R: DeserializeOwned>(client: &reqwest::Client, url: String, token: &str) -> R {
    serde_json::from_slice(&get_body(client, url, token).await).expect("json answer")
}

/// CPU time (user + system) this process has used, s.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes only into the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

fn http_client() -> reqwest::Client {
    reqwest::Client::builder()
        .tcp_nodelay(true)
        .build()
        .unwrap()
}

fn claim_request(worker: &str, wait_ms: u64) -> ClaimRequest {
    ClaimRequest {
        worker_id: worker.to_string(),
        capacity: 1,
        threads: Some(1),
        wait_ms,
        build: Some(ignition_shared::protocol::BuildInfo::library()),
    }
}

/// A new job of `iterations` tasks whose initial solve has been answered
/// with a point; its id.
async fn started_job(
    http: &reqwest::Client,
    url: &str,
    keys: &Credentials,
    iterations: u64,
) -> String {
    let settings = JobSettingsRequest {
        iterations: Some(iterations),
        sampler: Some(SamplerKind::Random),
        ..JobSettingsRequest::default()
    };
    let created: JobCreated = post(
        http,
        format!("{url}/v1/jobs"),
        &keys.admin,
        &CreateJob::bundled("lander-3dof", settings),
    )
    .await;
    let initial: ClaimResponse = post(
        http,
        format!("{url}/v1/tasks/claim"),
        &keys.worker,
        &claim_request("seed", 0),
    )
    .await;
    let t = &initial.tasks[0];
    assert_eq!(t.job_id, created.id);
    let _: ResultResponse = post(
        http,
        format!("{url}/v1/tasks/{}/result", t.task_id),
        &keys.worker,
        &ResultRequest {
            attempt_token: t.attempt_token.clone(),
            result: accepted_at([0.0; 3]),
            build: Some(ignition_shared::protocol::BuildInfo::library()),
        },
    )
    .await;
    created.id
}

/// Claims and answers tasks on `clients` connections until `tasks` have
/// been answered; `result` gives the answer to the k-th task.
async fn drain(
    url: &str,
    token: &str,
    tasks: u64,
    clients: u64,
    result: impl Fn(u64) -> TaskResult + Send + Sync + 'static,
) {
    let http = http_client();
    let remaining = Arc::new(AtomicU64::new(tasks));
    let result = Arc::new(result);
    let mut handles = Vec::new();
    for c in 0..clients {
        let (http, url, token, remaining, result) = (
            http.clone(),
            url.to_string(),
            token.to_string(),
            remaining.clone(),
            result.clone(),
        );
        handles.push(tokio::spawn(async move {
            let claim = claim_request(&format!("bench-{c}"), 50);
            while remaining.load(Ordering::Relaxed) > 0 {
                let claimed: ClaimResponse =
                    post(&http, format!("{url}/v1/tasks/claim"), &token, &claim).await;
                for t in claimed.tasks {
                    // A job with more tasks than asked for leaves the rest
                    // leased and unanswered.
                    let Ok(k) = remaining
                        .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |r| r.checked_sub(1))
                    else {
                        break;
                    };
                    let ack: ResultResponse = post(
                        &http,
                        format!("{url}/v1/tasks/{}/result", t.task_id),
                        &token,
                        &ResultRequest {
                            attempt_token: t.attempt_token,
                            result: result(k),
                            build: Some(ignition_shared::protocol::BuildInfo::library()),
                        },
                    )
                    .await;
                    assert!(ack.applied);
                }
            }
        }));
    }
    for h in handles {
        h.await.unwrap();
    }
}

/// One repeat: a fresh job of `tasks` expansion tasks, drained by `clients`.
async fn repeat(url: &str, keys: &Credentials, tasks: u64, clients: u64) -> f64 {
    repeat_watched(url, keys, tasks, clients, 0).await.0
}

/// [`repeat`] with `streams` event streams following the job (their keys
/// the readers', in turn): tasks/s, and the events the streams received.
async fn repeat_watched(
    url: &str,
    keys: &Credentials,
    tasks: u64,
    clients: u64,
    streams: usize,
) -> (f64, u64) {
    let http = http_client();
    let job = started_job(&http, url, keys, tasks + 1).await;
    let followers: Vec<_> = (0..streams)
        .map(|k| {
            let (http, url) = (http.clone(), format!("{url}/v1/jobs/{job}/events"));
            let key = keys.readers[k % keys.readers.len()].clone();
            tokio::spawn(async move { follow(&http, &url, &key).await })
        })
        .collect();
    let start = Instant::now();
    drain(url, &keys.worker, tasks, clients, |_| small_result()).await;
    let elapsed = start.elapsed().as_secs_f64();
    let mut events = 0;
    for f in followers {
        events += f.await.unwrap();
    }
    let status: Job = get(&http, format!("{url}/v1/jobs/{job}"), &keys.admin).await;
    assert_eq!(status.status, JobStatus::Done, "{status:?}");
    assert_eq!(status.progress.done, tasks + 1);
    (tasks as f64 / elapsed, events)
}

/// Reads a job's event stream to its `end`; the events it held.
async fn follow(http: &reqwest::Client, url: &str, key: &str) -> u64 {
    let mut r = http.get(url).bearer_auth(key).send().await.expect("stream");
    assert!(r.status().is_success(), "{}", r.status());
    let (mut events, mut ended, mut tail) = (0, false, String::new());
    while let Some(chunk) = r.chunk().await.expect("stream chunk") {
        tail.push_str(&String::from_utf8_lossy(&chunk));
        events += tail.matches("\n\n").count() as u64;
        ended |= tail.contains("event: end");
        tail = tail.rsplit("\n\n").next().unwrap_or_default().to_string();
    }
    assert!(ended, "the stream closed before its end event");
    events
}

/// A point uniform in the ball of radius 1000 m, drawn by xorshift from a
/// counter, so every run holds the same points.
fn point_in_ball(k: u64) -> [f64; 3] {
    let mut state = k.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    let mut unit = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    loop {
        let p = [2.0 * unit() - 1.0, 2.0 * unit() - 1.0, 2.0 * unit() - 1.0];
        if p.iter().map(|v| v * v).sum::<f64>() <= 1.0 {
            return p.map(|v| 1000.0 * v);
        }
    }
}

/// The job the readers poll: `points` certified points. It is done, so no
/// task of it is left for the throughput repeats' clients to claim.
async fn large_job(url: &str, keys: &Credentials, points: u64, clients: u64) -> String {
    let http = http_client();
    let job = started_job(&http, url, keys, points).await;
    drain(url, &keys.worker, points - 1, clients, |k| {
        accepted_at(point_in_ball(k))
    })
    .await;
    let status: Job = get(&http, format!("{url}/v1/jobs/{job}"), &keys.admin).await;
    assert_eq!(status.progress.accepted, points, "{status:?}");
    assert_eq!(status.status, JobStatus::Done);
    job
}

/// The body of a successful GET, undecoded.
async fn get_body(client: &reqwest::Client, url: String, token: &str) -> Vec<u8> {
    let r = client
        .get(url)
        .bearer_auth(token)
        .send()
        .await
        .expect("request");
    assert!(r.status().is_success(), "{}", r.status());
    r.bytes().await.expect("body").to_vec()
}

/// Checks once what the readers then fetch undecoded: the hull of the
/// job's `points` points, and a full page of points.
async fn check_reads(url: &str, key: &str, job: &str, points: u64) {
    let http = http_client();
    let hull: Hull = get(&http, format!("{url}/v1/jobs/{job}/hull"), key).await;
    assert_eq!(hull.points, points);
    assert!(hull.vertices.len() > 4);
    let page: PointPage = get(&http, format!("{url}/v1/jobs/{job}/points?limit=100"), key).await;
    assert_eq!((page.items.len(), page.total), (100, points));
}

/// Latencies of the readers' requests, s.
#[derive(Default)]
struct ReadLatencies {
    hull: Vec<f64>,
    points: Vec<f64>,
}

/// `readers` clients polling the job's hull and points (in turn, one
/// request per `poll` each) until `stop` is set. They read the bodies but
/// do not decode them: a dashboard decodes in a browser on another
/// machine, and here that work would take the cores the queue is measured
/// on.
fn spawn_readers(
    url: &str,
    job: &str,
    keys: &Credentials,
    poll: Duration,
    stop: Arc<AtomicBool>,
    latencies: Arc<Mutex<ReadLatencies>>,
) -> Vec<tokio::task::JoinHandle<()>> {
    (0..keys.readers.len())
        .map(|r| {
            let http = http_client();
            let key = keys.readers[r].clone();
            let (hull_url, points_url) = (
                format!("{url}/v1/jobs/{job}/hull"),
                format!("{url}/v1/jobs/{job}/points?limit=100&offset={}", 100 * r),
            );
            let (stop, latencies) = (stop.clone(), latencies.clone());
            tokio::spawn(async move {
                let mut tick = tokio::time::interval(poll);
                tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
                let mut k = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    tick.tick().await;
                    let start = Instant::now();
                    let (url, is_hull) = if k.is_multiple_of(2) {
                        (&hull_url, true)
                    } else {
                        (&points_url, false)
                    };
                    let body = get_body(&http, url.clone(), &key).await;
                    let s = start.elapsed().as_secs_f64();
                    assert!(!body.is_empty());
                    let mut l = latencies.lock().unwrap();
                    if is_hull {
                        l.hull.push(s);
                    } else {
                        l.points.push(s);
                    }
                    k += 1;
                }
            })
        })
        .collect()
}

/// Median, min and max.
fn spread(values: &mut [f64]) -> (f64, f64, f64) {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let median = if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    };
    (median, values[0], values[n - 1])
}

/// The q-quantile (nearest rank) of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// Starts a server on its own runtime, as it would run in its own process;
/// its URL.
fn spawn_server(config: ServerConfig) -> String {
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
    format!("http://{addr}")
}

/// The bench's keys, made in the database before the server starts (as
/// `ignition keys create` does): an admin key for the jobs, a worker key,
/// and one admin key per reader (a reader must reach the admin's job).
fn make_keys(config: &ServerConfig, readers: u64) -> Credentials {
    use ignition_shared::protocol::KeyRole;
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let store = ignition_server::store::Store::open(config).await.unwrap();
        let mut writer = store.writer().await;
        let mut make = async |name: String, role| {
            ignition_server::auth::create_key(&mut writer.conn, &name, role)
                .await
                .unwrap()
                .key
        };
        let admin = make("bench-admin".into(), KeyRole::Admin).await;
        let worker = make("bench-worker".into(), KeyRole::Worker).await;
        let mut reader_keys = Vec::new();
        for r in 0..readers {
            reader_keys.push(make(format!("bench-reader-{r}"), KeyRole::Admin).await);
        }
        Credentials {
            admin: admin.into(),
            worker: worker.into(),
            readers: reader_keys.into(),
        }
    })
}

fn main() {
    let tasks = env_or("IGNITION_BENCH_TASKS", 4000);
    let clients = env_or("IGNITION_BENCH_CLIENTS", 32);
    let repeats = env_or("IGNITION_BENCH_REPEATS", 5);
    let points = env_or("IGNITION_BENCH_POINTS", 10_000);
    let readers = env_or("IGNITION_BENCH_READERS", 20);
    let streams = env_or("IGNITION_BENCH_STREAMS", 100) as usize;
    let poll = Duration::from_millis(env_or("IGNITION_BENCH_POLL_MS", 250));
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
    assert_eq!(config.auth, ignition_server::config::AuthMode::Keys);
    let keys = make_keys(&config, readers);
    let url = spawn_server(config.clone());
    // A second server, on its own database, that looks every key up.
    let uncached_config = ServerConfig {
        database: dir.join("uncached.sqlite"),
        key_cache_ms: 0,
        ..config
    };
    let uncached_keys = make_keys(&uncached_config, 0);
    let uncached = spawn_server(uncached_config);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let by_token = keys.with_worker(TOKEN);

    // Warm-up, then the repeats without readers: the configured worker
    // token, a worker key, and a worker key looked up on every request,
    // in an order that turns each repeat so that none always goes first.
    let runs: [(&str, &Credentials); 3] = [
        (&url, &by_token),
        (&url, &keys),
        (&uncached, &uncached_keys),
    ];
    for (server, credentials) in runs {
        rt.block_on(repeat(server, credentials, tasks / 4, clients));
    }
    let cpu_start = cpu_seconds();
    let mut measured = [Vec::new(), Vec::new(), Vec::new()];
    for r in 0..repeats as usize {
        for k in 0..3 {
            let which = (k + r) % 3;
            let (server, credentials) = runs[which];
            measured[which].push(rt.block_on(repeat(server, credentials, tasks, clients)));
        }
        let [token, cached, every] = [0, 1, 2].map(|m| measured[m][r]);
        println!(
            "repeat {r}: {token:.0} tasks/s with the worker token, {cached:.0} with a worker key ({:.3}), \
             {every:.0} looking the key up on every request ({:.3})",
            cached / token,
            every / token
        );
    }
    let [mut rates, mut keyed, mut looked_up] = measured;
    let cpu_per_task = (cpu_seconds() - cpu_start) / (3 * tasks * repeats) as f64;
    let mut key_ratios: Vec<f64> = rates.iter().zip(&keyed).map(|(a, b)| b / a).collect();
    let mut lookup_ratios: Vec<f64> = rates.iter().zip(&looked_up).map(|(a, b)| b / a).collect();
    let (median, min, max) = spread(&mut rates);
    println!(
        "queue throughput (claim + result, {clients} clients, {tasks} tasks x {repeats} repeats, loopback, worker token): \
         median {median:.0} tasks/s, min {min:.0}, max {max:.0}"
    );
    let (kmedian, kmin, kmax) = spread(&mut keyed);
    let (ratio, lo, hi) = spread(&mut key_ratios);
    println!(
        "queue throughput with a worker key (key_cache_ms {}): median {kmedian:.0} tasks/s, \
         min {kmin:.0}, max {kmax:.0}; against the token, side by side: median ratio {ratio:.3} (min {lo:.3}, max {hi:.3})",
        ServerConfig::default().key_cache_ms
    );
    let (umedian, umin, umax) = spread(&mut looked_up);
    let (ratio, lo, hi) = spread(&mut lookup_ratios);
    println!(
        "queue throughput with a worker key looked up on every request (key_cache_ms 0): median {umedian:.0} tasks/s, \
         min {umin:.0}, max {umax:.0}; against the token: median ratio {ratio:.3} (min {lo:.3}, max {hi:.3})"
    );
    println!(
        "cpu time per task (server and clients together): {:.0} us, i.e. {:.0} tasks per cpu-second",
        cpu_per_task * 1e6,
        1.0 / cpu_per_task
    );

    if readers > 0 && points > 1 {
        let filled = Instant::now();
        let job = rt.block_on(large_job(&url, &keys, points, clients));
        println!(
            "readers' job: {points} points in {:.1} s",
            filled.elapsed().as_secs_f64()
        );
        rt.block_on(check_reads(&url, &keys.readers[0], &job, points));
        let latencies = Arc::new(Mutex::new(ReadLatencies::default()));
        let (mut alone, mut read) = (Vec::new(), Vec::new());
        for r in 0..repeats {
            let rate = rt.block_on(repeat(&url, &keys, tasks, clients));
            alone.push(rate);
            let stop = Arc::new(AtomicBool::new(false));
            let with = rt.block_on(async {
                let polling =
                    spawn_readers(&url, &job, &keys, poll, stop.clone(), latencies.clone());
                let rate = repeat(&url, &keys, tasks, clients).await;
                stop.store(true, Ordering::Relaxed);
                for p in polling {
                    p.await.unwrap();
                }
                rate
            });
            read.push(with);
            println!(
                "repeat {r}: {rate:.0} tasks/s alone, {with:.0} with readers ({:.3})",
                with / rate
            );
        }
        let mut ratios: Vec<f64> = alone.iter().zip(&read).map(|(a, b)| b / a).collect();
        let (ratio, lo, hi) = spread(&mut ratios);
        let (with, wmin, wmax) = spread(&mut read);
        println!(
            "queue throughput with {readers} readers polling /hull and /points of a {points}-point job every {} ms: \
             median {with:.0} tasks/s (min {wmin:.0}, max {wmax:.0}); against no readers, side by side: \
             median ratio {ratio:.3} (min {lo:.3}, max {hi:.3})",
            poll.as_millis()
        );
        let mut guard = latencies.lock().unwrap();
        let ReadLatencies { hull, points } = &mut *guard;
        for (name, values) in [("/hull", hull), ("/points", points)] {
            values.sort_by(f64::total_cmp);
            println!(
                "{name} latency over {} requests: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
                values.len(),
                1e3 * quantile(values, 0.5),
                1e3 * quantile(values, 0.99),
                1e3 * values[values.len() - 1]
            );
        }
    }
    if streams > 0 && readers > 0 {
        let (mut alone, mut watched, mut received) = (Vec::new(), Vec::new(), 0);
        for r in 0..repeats {
            let rate = rt.block_on(repeat(&url, &keys, tasks, clients));
            let (with, events) = rt.block_on(repeat_watched(&url, &keys, tasks, clients, streams));
            received += events;
            println!(
                "repeat {r}: {rate:.0} tasks/s alone, {with:.0} with {streams} event streams ({:.3}; {events} events)",
                with / rate
            );
            alone.push(rate);
            watched.push(with);
        }
        let mut ratios: Vec<f64> = alone.iter().zip(&watched).map(|(a, b)| b / a).collect();
        let (ratio, lo, hi) = spread(&mut ratios);
        let (with, wmin, wmax) = spread(&mut watched);
        println!(
            "queue throughput with {streams} event streams following the job: median {with:.0} tasks/s \
             (min {wmin:.0}, max {wmax:.0}); against none, side by side: median ratio {ratio:.3} (min {lo:.3}, max {hi:.3}); \
             {:.0} events per stream per repeat",
            received as f64 / (streams as f64 * repeats as f64)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
