//! `ignition demo`: the main job on an embedded default. Starts the job
//! server on a SQLite file in the data directory and local pull workers in
//! this process, submits the scenario over the REST API exactly as a remote
//! client would, shows progress, and writes the reachability outputs.

use super::load_scenario;
use anyhow::{bail, Context, Result};
use ignition_server::ServerConfig;
use ignition_shared::reach::report::{ReachReport, ReportHull, ReportPoint, ReportVolume};
use ignition_shared::trajectory::Trajectory;
use ignition_worker::{SolverExecutor, WorkerConfig};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file or bundled name.
    #[arg(long, default_value = "kerbin-rtls")]
    pub scenario: String,
    /// Tasks in the job, the initial min-fuel solve included.
    #[arg(long, default_value_t = 40)]
    pub iterations: u64,
    #[arg(long, default_value = "facet")]
    pub sampler: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Local worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: u32,
    /// Where the SQLite database lives.
    #[arg(long, default_value = "data")]
    pub data: PathBuf,
    /// Output directory.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    rt.block_on(run_async(args))
}

async fn run_async(args: Args) -> Result<()> {
    let scenario = load_scenario(&args.scenario)?;
    std::fs::create_dir_all(&args.data)
        .with_context(|| format!("creating {}", args.data.display()))?;
    let database = args.data.join("ignition.sqlite");
    let token = format!("demo-{}", std::process::id());
    let server_cfg = ServerConfig::load(
        None,
        &[
            ("bind".into(), "127.0.0.1:0".into()),
            ("database".into(), database.display().to_string()),
            ("worker_token".into(), token.clone()),
        ],
    )?;
    let (addr, server) = ignition_server::spawn(server_cfg).await?;
    let base = format!("http://{addr}");
    println!("server on {base}, database {}", database.display());
    let worker_cfg = WorkerConfig::load(
        None,
        &[
            ("server".into(), base.clone()),
            ("token".into(), token.clone()),
            ("threads".into(), args.threads.to_string()),
            ("worker_id".into(), "demo-local".into()),
        ],
    )?;
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let worker = tokio::spawn(ignition_worker::run(
        worker_cfg,
        Arc::new(SolverExecutor::new()),
        async move {
            let _ = stop_rx.await;
        },
    ));

    let client = reqwest::Client::new();
    let body = json!({
        "scenario": scenario.to_json_value(),
        "settings": { "iterations": args.iterations, "sampler": args.sampler, "seed": args.seed },
    });
    let resp = client
        .post(format!("{base}/v1/jobs"))
        .json(&body)
        .send()
        .await?;
    let status = resp.status();
    let created: Value = resp.json().await?;
    if !status.is_success() {
        bail!("job rejected ({status}): {created}");
    }
    let id = created["id"]
        .as_str()
        .context("job id in the reply")?
        .to_string();
    println!(
        "job {id}: {} tasks of {} with the {} sampler",
        args.iterations,
        scenario.name(),
        args.sampler
    );

    let bar = ProgressBar::new(args.iterations);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} [{elapsed_precise}]")
            .expect("template"),
    );
    let job = loop {
        let job: Value = client
            .get(format!("{base}/v1/jobs/{id}"))
            .send()
            .await?
            .json()
            .await?;
        let p = &job["progress"];
        bar.set_position(p["done"].as_u64().unwrap_or(0));
        bar.set_message(format!(
            "accepted {} rejected {} in flight {} volume {:.4e} m^3 gap {} ETA {}",
            p["accepted"],
            p["rejected_total"],
            p["in_flight"],
            job["volume"].as_f64().unwrap_or(0.0),
            job["gap"]
                .as_f64()
                .map(|g| format!("{g:.3}"))
                .unwrap_or_else(|| "-".into()),
            job["eta_seconds"]
                .as_f64()
                .map(|s| format!("{s:.0} s"))
                .unwrap_or_else(|| "-".into()),
        ));
        match job["status"].as_str() {
            Some("done") | Some("failed") | Some("cancelled") => break job,
            _ => tokio::time::sleep(Duration::from_millis(500)).await,
        }
    };
    bar.finish();
    println!("job {id} {}: {}", job["status"], job["progress"]);
    if let Some(m) = job["message"].as_str() {
        println!("message: {m}");
    }
    write_outputs(&client, &base, &id, &args.out, &job).await?;
    let _ = stop_tx.send(());
    let _ = tokio::time::timeout(Duration::from_secs(60), worker).await;
    server.abort();
    if job["status"] != "done" {
        bail!("job ended {}", job["status"]);
    }
    Ok(())
}

async fn get_json(client: &reqwest::Client, url: String) -> Result<Value> {
    let r = client.get(&url).send().await?;
    if !r.status().is_success() {
        bail!("GET {url}: {}", r.status());
    }
    Ok(r.json().await?)
}

/// The job's report, built from the service's replies, written as
/// `ignition reach` writes its own (plus `job.json`).
async fn write_outputs(
    client: &reqwest::Client,
    base: &str,
    id: &str,
    out: &Path,
    job: &Value,
) -> Result<()> {
    let jobs = format!("{base}/v1/jobs/{id}");
    std::fs::create_dir_all(out)?;
    super::write_json(&out.join("job.json"), job)?;
    let hull = get_json(client, format!("{jobs}/hull")).await?;
    // All points, page by page.
    let mut items = Vec::new();
    loop {
        let page = get_json(
            client,
            format!("{jobs}/points?offset={}&limit=500", items.len()),
        )
        .await?;
        let page_items = page["items"].as_array().cloned().unwrap_or_default();
        let total = page["total"].as_u64().unwrap_or(0) as usize;
        if page_items.is_empty() {
            break;
        }
        items.extend(page_items);
        if items.len() >= total {
            break;
        }
    }
    let as_pid = |v: &Value| v.as_u64().map(|v| v as usize);
    let points: Vec<ReportPoint> = items
        .iter()
        .map(|p| {
            Ok(ReportPoint {
                pid: as_pid(&p["pid"]).context("point pid")?,
                point: [0, 1, 2].map(|k| p["point"][k].as_f64().unwrap_or(f64::NAN)),
                on_hull: p["on_hull"].as_bool().unwrap_or(false),
                warm_pid: as_pid(&p["warm_point"]),
            })
        })
        .collect::<Result<_>>()?;
    let vertices: Vec<usize> = hull["vertices"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| as_pid(&v["pid"])).collect())
        .unwrap_or_default();
    let facets: Vec<[usize; 3]> = hull["facets"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|f| Some([as_pid(&f[0])?, as_pid(&f[1])?, as_pid(&f[2])?]))
                .collect()
        })
        .unwrap_or_default();
    let vh = get_json(client, format!("{jobs}/volume-history")).await?;
    let history = vh["items"].as_array().cloned().unwrap_or_default();
    let t0 = history.first().and_then(|v| seconds_of(v["at"].as_str()?));
    let volume_history = history
        .iter()
        .map(|v| ReportVolume {
            tasks_finished: as_pid(&v["tasks_finished"]).unwrap_or(0),
            points: as_pid(&v["pid"]).map(|p| p + 1).unwrap_or(0),
            volume_m3: v["volume"].as_f64().unwrap_or(0.0),
            gap: v["gap"].as_f64(),
            wall_s: match (t0, v["at"].as_str().and_then(seconds_of)) {
                (Some(a), Some(b)) => b - a,
                _ => f64::NAN,
            },
        })
        .collect();
    // Certificates of the hull vertices.
    let mut certificates = BTreeMap::new();
    for &pid in &vertices {
        let t: Trajectory = client
            .get(format!("{jobs}/points/{pid}/trajectory"))
            .send()
            .await?
            .error_for_status()?
            .json()
            .await
            .with_context(|| format!("certificate of point {pid}"))?;
        certificates.insert(pid, t);
    }
    let report = ReachReport {
        points,
        hull: ReportHull {
            volume_m3: hull["volume"].as_f64().unwrap_or(0.0),
            gap: hull["gap"].as_f64(),
            vertices,
            facets,
        },
        volume_history,
        tasks: Vec::new(),
        certificates,
    }
    .validated()?;
    report.write(out)?;
    super::reach::write_figures(out, &report)?;
    println!(
        "wrote {}: hull of {} points, volume {:.6e} m^3 (an estimate: every vertex certified by its trajectory, no inner or outer guarantee)",
        out.display(),
        report.points.len(),
        report.hull.volume_m3
    );
    Ok(())
}

/// Seconds since the epoch of an RFC 3339 UTC timestamp (`YYYY-MM-DDTHH:MM:SS[.fff]Z`).
fn seconds_of(ts: &str) -> Option<f64> {
    let (date, time) = ts.trim_end_matches('Z').split_once('T')?;
    let mut d = date.split('-').map(|v| v.parse::<i64>());
    let (y, m, day) = (d.next()?.ok()?, d.next()?.ok()?, d.next()?.ok()?);
    let mut t = time.split(':');
    let (h, mi, sec) = (
        t.next()?.parse::<f64>().ok()?,
        t.next()?.parse::<f64>().ok()?,
        t.next()?.parse::<f64>().ok()?,
    );
    // Days from the civil date (Howard Hinnant's algorithm).
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (m + if m > 2 { -3 } else { 9 }) + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    Some(days as f64 * 86_400.0 + h * 3600.0 + mi * 60.0 + sec)
}
