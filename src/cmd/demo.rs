//! `ignition demo`: the main job on an embedded default. Starts the job
//! server on a SQLite file in the data directory and local pull workers in
//! this process, submits the scenario over the REST API exactly as a remote
//! client would, shows progress, and writes the reachability outputs. It
//! prints the dashboard's address and, once the job is done, keeps serving
//! it until Ctrl-C (or exits at once with `--exit-when-done`).

use super::load_scenario;
use anyhow::{bail, Context, Result};
use ignition::client::ServiceClient;
use ignition_server::ServerConfig;
use ignition_shared::protocol::{
    CreateJob, Job, JobSettingsRequest, JobStatus, SamplerKind, ScenarioDocument, ScenarioInput,
};
use ignition_worker::{SolverExecutor, WorkerConfig};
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
    pub sampler: SamplerKind,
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
    /// Port of the server and its dashboard on 127.0.0.1 (0: any free one).
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// Exit when the job is done and its outputs are written, instead of
    /// serving the dashboard until Ctrl-C.
    #[arg(long)]
    pub exit_when_done: bool,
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
    let mut server_cfg = ServerConfig::load(
        None,
        &[
            ("bind".into(), format!("127.0.0.1:{}", args.port)),
            ("database".into(), database.display().to_string()),
            ("worker_token".into(), token.clone()),
            // The demo's server listens on loopback only, for this user.
            ("auth".into(), "none".into()),
        ],
    )?;
    server_cfg.build = ignition::build_info();
    let (addr, server) = ignition_server::spawn(server_cfg).await?;
    let base = format!("http://{addr}");
    println!("server on {base}, database {}", database.display());
    let mut worker_cfg = WorkerConfig::load(
        None,
        &[
            ("server".into(), base.clone()),
            ("token".into(), token.clone()),
            ("threads".into(), args.threads.to_string()),
            ("worker_id".into(), "demo-local".into()),
        ],
    )?;
    worker_cfg.build = ignition::build_info();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let worker = tokio::spawn(ignition_worker::run(
        worker_cfg,
        Arc::new(SolverExecutor::new()),
        async move {
            let _ = stop_rx.await;
        },
    ));

    let client = ServiceClient::new(&base, None)?;
    let submission = CreateJob {
        scenario: ScenarioInput::Inline(ScenarioDocument(match scenario.to_json_value() {
            serde_json::Value::Object(map) => map,
            _ => bail!("scenario {} is not a JSON object", scenario.name()),
        })),
        settings: JobSettingsRequest {
            iterations: Some(args.iterations),
            sampler: Some(args.sampler),
            seed: Some(args.seed),
            max_attempts: None,
            target_gap: None,
        },
    };
    let id = client
        .submit(&submission)
        .await
        .context("submitting the job")?
        .id;
    println!(
        "job {id}: {} tasks of {} with the {} sampler",
        args.iterations,
        scenario.name(),
        args.sampler
    );
    println!("dashboard: {base}/#/jobs/{id}");

    let job = super::jobs::watch(&client, &id).await?;
    write_outputs(&client, &id, &args.out, &job).await?;
    let _ = stop_tx.send(());
    let _ = tokio::time::timeout(Duration::from_secs(60), worker).await;
    if !args.exit_when_done {
        println!("serving the dashboard at {base}/#/jobs/{id} until Ctrl-C");
        ignition_worker::shutdown_signal().await;
    }
    server.abort();
    if job.status != JobStatus::Done {
        bail!("job ended {}", job.status);
    }
    Ok(())
}

/// The job's result bundle, unpacked as `ignition reach` writes its own
/// (plus `job.json`), with the figures.
async fn write_outputs(client: &ServiceClient, id: &str, out: &Path, job: &Job) -> Result<()> {
    std::fs::create_dir_all(out)?;
    super::write_json(&out.join("job.json"), job)?;
    let archive = client.bundle(id).await?;
    let report = super::fetch::unpack_with_figures(&archive, out)?;
    println!(
        "wrote {}: hull of {} points, volume {:.6e} m^3 (an estimate: every vertex certified by its trajectory, no inner or outer guarantee); check it with `ignition verify {}`",
        out.display(),
        report.points.len(),
        report.hull.volume_m3,
        out.display()
    );
    Ok(())
}
