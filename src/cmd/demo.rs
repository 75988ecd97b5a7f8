//! `ignition demo`: the main job on an embedded default. Starts the job
//! server on a SQLite file in the data directory and local pull workers in
//! this process, submits the scenario over the REST API exactly as a remote
//! client would, shows progress, and writes the reachability outputs.

use super::load_scenario;
use crate::plots::ReachPlotData;
use anyhow::{bail, Context, Result};
use ignition_server::ServerConfig;
use ignition_shared::trajectory::Trajectory;
use ignition_worker::{SolverExecutor, WorkerConfig};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{json, Value};
use std::fmt::Write as _;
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

async fn write_outputs(
    client: &reqwest::Client,
    base: &str,
    id: &str,
    out: &Path,
    job: &Value,
) -> Result<()> {
    let jobs = format!("{base}/v1/jobs/{id}");
    std::fs::create_dir_all(out.join("trajectories"))?;
    super::write_json(&out.join("job.json"), job)?;
    let hull = get_json(client, format!("{jobs}/hull")).await?;
    super::write_json(&out.join("hull.json"), &hull)?;
    let obj = client
        .get(format!("{jobs}/hull?format=obj"))
        .send()
        .await?
        .text()
        .await?;
    std::fs::write(out.join("hull.obj"), obj)?;
    // All points, page by page.
    let mut points = Vec::new();
    loop {
        let page = get_json(
            client,
            format!("{jobs}/points?offset={}&limit=500", points.len()),
        )
        .await?;
        let items = page["items"].as_array().cloned().unwrap_or_default();
        let total = page["total"].as_u64().unwrap_or(0) as usize;
        if items.is_empty() {
            break;
        }
        points.extend(items);
        if points.len() >= total {
            break;
        }
    }
    let mut csv = String::from("pid,x_m,y_m,z_m,on_hull,warm_point\n");
    for p in &points {
        let xyz = &p["point"];
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{}",
            p["pid"],
            xyz[0],
            xyz[1],
            xyz[2],
            p["on_hull"],
            p["warm_point"]
                .as_i64()
                .map(|v| v.to_string())
                .unwrap_or_default()
        );
    }
    std::fs::write(out.join("points.csv"), csv)?;
    let vh = get_json(client, format!("{jobs}/volume-history")).await?;
    let items = vh["items"].as_array().cloned().unwrap_or_default();
    let mut vcsv = String::from("pid,tasks_finished,volume_m3,gap,at\n");
    for v in &items {
        let _ = writeln!(
            vcsv,
            "{},{},{},{},{}",
            v["pid"],
            v["tasks_finished"],
            v["volume"],
            v["gap"],
            v["at"].as_str().unwrap_or("")
        );
    }
    std::fs::write(out.join("volume_history.csv"), vcsv)?;
    // Certificates of the hull vertices.
    let mut vertex_trajectories: Vec<(i64, Trajectory)> = Vec::new();
    for v in hull["vertices"].as_array().cloned().unwrap_or_default() {
        let pid = v["pid"].as_i64().unwrap_or(-1);
        let text = client
            .get(format!("{jobs}/points/{pid}/trajectory"))
            .send()
            .await?
            .text()
            .await?;
        std::fs::write(
            out.join("trajectories")
                .join(format!("point-{pid:05}.json")),
            &text,
        )?;
        if let Ok(t) = serde_json::from_str::<Trajectory>(&text) {
            vertex_trajectories.push((pid, t));
        }
    }
    // Figures.
    let summary = &hull["summary"];
    let as_points = |v: &Value| -> Vec<[f64; 3]> {
        v.as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|p| Some([p[0].as_f64()?, p[1].as_f64()?, p[2].as_f64()?]))
                    .collect()
            })
            .unwrap_or_default()
    };
    let faces: Vec<[usize; 3]> = summary["faces"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|f| {
                    Some([
                        f[0].as_u64()? as usize,
                        f[1].as_u64()? as usize,
                        f[2].as_u64()? as usize,
                    ])
                })
                .collect()
        })
        .unwrap_or_default();
    let all: Vec<[f64; 3]> = points
        .iter()
        .filter_map(|p| {
            Some([
                p["point"][0].as_f64()?,
                p["point"][1].as_f64()?,
                p["point"][2].as_f64()?,
            ])
        })
        .collect();
    let warm: Vec<Option<usize>> = points
        .iter()
        .map(|p| p["warm_point"].as_u64().map(|v| v as usize))
        .collect();
    let routes = vertex_trajectories
        .iter()
        .map(|(pid, _)| {
            let mut chain = Vec::new();
            let mut cur = Some(*pid as usize);
            while let Some(c) = cur.filter(|c| *c < all.len()) {
                chain.push(all[c]);
                cur = warm[c].filter(|w| *w != c);
                if chain.len() > all.len() {
                    break;
                }
            }
            chain.reverse();
            chain
        })
        .collect();
    let data = ReachPlotData {
        hull_vertices: as_points(&summary["vertices"]),
        hull_faces: faces,
        accepted_points: all.clone(),
        extremal_paths: vertex_trajectories
            .iter()
            .take(8)
            .map(|(pid, t)| {
                (
                    format!("point {pid}"),
                    t.states.iter().map(|x| [x[1], x[2], x[3]]).collect(),
                )
            })
            .collect(),
        routes,
        volume_history: {
            let t0 = items.first().and_then(|v| seconds_of(v["at"].as_str()?));
            items
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    let wall = match (t0, v["at"].as_str().and_then(seconds_of)) {
                        (Some(a), Some(b)) => b - a,
                        _ => f64::NAN,
                    };
                    (
                        v["tasks_finished"].as_u64().unwrap_or(i as u64) as usize,
                        wall,
                        v["volume"].as_f64().unwrap_or(0.0),
                    )
                })
                .collect()
        },
        subproblem_times_s: Vec::new(),
    };
    crate::plots::hull_projections(&out.join("hull_projections.png"), &data)?;
    crate::plots::expansion_routes(&out.join("expansion_routes.png"), &data)?;
    crate::plots::volume_history(&out.join("volume_history.png"), &data)?;
    println!(
        "wrote {}: hull of {} points, volume {:.6e} m^3 (an estimate: every vertex certified by its trajectory, no inner or outer guarantee)",
        out.display(),
        all.len(),
        hull["volume"].as_f64().unwrap_or(0.0)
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
