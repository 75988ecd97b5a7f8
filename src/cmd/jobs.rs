//! The client commands: `ignition submit`, `jobs`, `status` and `cancel`
//! (with `fetch`), so that users of a server need no curl. The server's URL
//! comes from `--server`, else `IGNITION_SERVER_URL`, else the `server` key
//! of the client settings file (`IGNITION_CLIENT_CONFIG`, default
//! `~/.config/ignition/client.toml`), else `http://127.0.0.1:8080`; the API
//! key from `--key-file` (or `IGNITION_API_KEY_FILE`), else
//! `IGNITION_API_KEY`, else that file's `key_file`; the private CA of an
//! https:// server from `--ca-file` (or `IGNITION_CA_FILE`), else that
//! file's `ca_file`, else the system's roots.

use super::load_scenario;
use super::progress::Progress;
use anyhow::{bail, Context, Result};
use ignition::client::ServiceClient;
use ignition_shared::config_layer::{read_secret_file, Secret};
use ignition_shared::protocol::{
    BundledScenario, CreateJob, Job, JobSettingsRequest, JobStatus, SamplerKind, ScenarioDocument,
    ScenarioInput, StoredScenario,
};
use ignition_shared::scenario::{Scenario, BUNDLED};
use std::path::PathBuf;
use std::time::Duration;

/// Where the server is, and the key to show it.
#[derive(clap::Args, Clone)]
pub struct ServerArg {
    /// The server's URL [default: IGNITION_SERVER_URL, the client settings
    /// file, or http://127.0.0.1:8080].
    #[arg(long, env = "IGNITION_SERVER_URL")]
    pub server: Option<String>,
    /// File holding the API key [default: IGNITION_API_KEY, else the
    /// `key_file` of the client settings file]. Never on the command line.
    #[arg(long, env = "IGNITION_API_KEY_FILE")]
    pub key_file: Option<PathBuf>,
    /// PEM file of the private CA that signed an https:// server's
    /// certificate: that CA alone is trusted [default: the `ca_file` of the
    /// client settings file, else the system's roots].
    #[arg(long, env = "IGNITION_CA_FILE")]
    pub ca_file: Option<PathBuf>,
}

/// The client settings file.
#[derive(serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ClientSettings {
    server: Option<String>,
    key_file: Option<PathBuf>,
    ca_file: Option<PathBuf>,
}

const DEFAULT_SERVER: &str = "http://127.0.0.1:8080";

impl ServerArg {
    /// The client of the server these arguments name.
    pub fn client(&self) -> Result<ServiceClient> {
        let settings = self.settings()?;
        let url = self
            .server
            .clone()
            .or(settings.server)
            .unwrap_or_else(|| DEFAULT_SERVER.to_string());
        let key = match (
            self.key_file.clone().or(settings.key_file),
            std::env::var("IGNITION_API_KEY"),
        ) {
            (Some(file), _) => read_secret_file("key_file", &file)?,
            (None, Ok(key)) if !key.trim().is_empty() => Some(Secret::from(key.trim())),
            _ => None,
        };
        let ca_file = self.ca_file.clone().or(settings.ca_file);
        Ok(ServiceClient::new(&url, ca_file.as_deref())
            .with_context(|| format!("client of {url}"))?
            .with_key(key))
    }

    fn settings(&self) -> Result<ClientSettings> {
        let path = match std::env::var_os("IGNITION_CLIENT_CONFIG") {
            Some(p) => Some(PathBuf::from(p)),
            None => std::env::var_os("HOME")
                .map(|h| PathBuf::from(h).join(".config/ignition/client.toml")),
        };
        Ok(match path.filter(|p| p.exists()) {
            Some(p) => {
                let text = std::fs::read_to_string(&p)
                    .with_context(|| format!("reading {}", p.display()))?;
                toml::from_str::<ClientSettings>(&text)
                    .with_context(|| format!("client settings {}", p.display()))?
            }
            None => ClientSettings::default(),
        })
    }
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?)
}

#[derive(clap::Args)]
pub struct SubmitArgs {
    /// A bundled scenario's name, or a scenario file (TOML): it is stored on
    /// the server with its tables (`tables.dir`, or the embedded ones) and
    /// the job names it by hash.
    #[arg(long, default_value = "kerbin-rtls")]
    pub scenario: String,
    /// Tasks in the job, the initial solve included [server default: 100].
    #[arg(long)]
    pub iterations: Option<u64>,
    /// How directions are chosen: dual, facet or random [server default:
    /// dual].
    #[arg(long)]
    pub sampler: Option<SamplerKind>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Claims one task may have [server default].
    #[arg(long)]
    pub max_attempts: Option<u32>,
    /// Done early once the sampler's gap (largest facet gap over the hull
    /// diameter) is at or below this.
    #[arg(long, value_parser = super::reach::parse_target_gap)]
    pub target_gap: Option<f64>,
    /// Follow the job until it ends (as `status --watch`).
    #[arg(long)]
    pub watch: bool,
    #[command(flatten)]
    pub server: ServerArg,
}

pub fn submit(args: SubmitArgs) -> Result<()> {
    let client = args.server.client()?;
    let rt = runtime()?;
    let scenario = if BUNDLED.contains(&args.scenario.as_str())
        && !std::path::Path::new(&args.scenario).exists()
    {
        ScenarioInput::Bundled(BundledScenario {
            bundled: args.scenario.clone(),
        })
    } else {
        // Checked here first: a broken file is reported with its lines, a
        // broken table with its row and column, before anything is sent.
        let scenario = match load_scenario(&args.scenario)? {
            Scenario::Booster(b) => Scenario::Booster(b.with_inline_tables()?),
            lander => lander,
        };
        let serde_json::Value::Object(doc) = scenario.to_json_value() else {
            bail!("a scenario is a JSON object");
        };
        let stored = rt.block_on(client.store_scenario(&ScenarioDocument(doc)))?;
        eprintln!(
            "scenario {} stored as {}{}",
            stored.name,
            stored.hash,
            if stored.created {
                ""
            } else {
                " (already there)"
            }
        );
        ScenarioInput::Stored(StoredScenario { hash: stored.hash })
    };
    let job = CreateJob {
        scenario,
        settings: JobSettingsRequest {
            iterations: args.iterations,
            sampler: args.sampler,
            seed: args.seed,
            max_attempts: args.max_attempts,
            target_gap: args.target_gap,
        },
    };
    let created = rt.block_on(client.submit(&job))?;
    println!("{}", created.id);
    if args.watch {
        rt.block_on(watch(&client, &created.id))?;
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct JobsArgs {
    /// Only jobs of this status (queued, running, done, failed, cancelled).
    #[arg(long)]
    pub status: Option<JobStatus>,
    /// Newest jobs shown.
    #[arg(long, default_value_t = 50)]
    pub limit: u64,
    #[command(flatten)]
    pub server: ServerArg,
}

pub fn jobs(args: JobsArgs) -> Result<()> {
    let client = args.server.client()?;
    let page = runtime()?.block_on(client.jobs(args.status, args.limit))?;
    println!(
        "{:<36}  {:<9}  {:<12}  {:>11}  {:>8}  {:>8}  {:>12}  eta",
        "id", "status", "scenario", "done", "accepted", "rejected", "volume m^3"
    );
    for j in &page.items {
        println!(
            "{:<36}  {:<9}  {:<12}  {:>11}  {:>8}  {:>8}  {:>12.4e}  {}",
            j.id,
            j.status.as_str(),
            j.scenario.name,
            format!("{}/{}", j.progress.done, j.progress.target),
            j.progress.accepted,
            j.progress.rejected_total,
            j.volume,
            j.eta.as_deref().unwrap_or("-")
        );
    }
    println!(
        "{} of {} jobs{}",
        page.items.len(),
        page.total,
        args.status
            .map(|s| format!(" {}", s.as_str()))
            .unwrap_or_default()
    );
    Ok(())
}

#[derive(clap::Args)]
pub struct StatusArgs {
    /// The job's id.
    pub job: String,
    /// Follow it until it ends: a bar on a terminal, lines elsewhere.
    #[arg(long)]
    pub watch: bool,
    #[command(flatten)]
    pub server: ServerArg,
}

/// One line of a job's state.
fn summary(j: &Job) -> String {
    let p = &j.progress;
    let r = &p.rejected;
    format!(
        "job {} {}: {}/{} tasks, accepted {}, rejected {} (not converged {}, defect {}, landing {}, path {}, numerical {}), dead {}, in flight {}, volume {:.6e} m^3, gap {}, ETA {}{}",
        j.id,
        j.status.as_str(),
        p.done,
        p.target,
        p.accepted,
        p.rejected_total,
        r.not_converged,
        r.defect_too_large,
        r.landing_miss,
        r.path_violation,
        r.numerical_failure,
        p.dead,
        p.in_flight,
        j.volume,
        j.gap.map(|g| format!("{g:.3}")).unwrap_or_else(|| "-".into()),
        j.eta.as_deref().unwrap_or("-"),
        j.message
            .as_deref()
            .map(|m| format!("; {m}"))
            .unwrap_or_default()
    )
}

/// Follows job `id` until it ends (a bar on a terminal, lines elsewhere),
/// then prints its summary; returns it.
pub async fn watch(client: &ServiceClient, id: &str) -> Result<Job> {
    let mut job = client.job(id).await?;
    let progress = Progress::new(job.progress.target, "tasks");
    while job.status.is_active() {
        let p = &job.progress;
        progress.update(
            p.done,
            p.target,
            &format!(
                "accepted {} rejected {} volume {:.4e} m^3 gap {} ETA {}",
                p.accepted,
                p.rejected_total,
                job.volume,
                job.gap
                    .map(|g| format!("{g:.3}"))
                    .unwrap_or_else(|| "-".into()),
                job.eta.as_deref().unwrap_or("-")
            ),
        );
        tokio::time::sleep(Duration::from_millis(500)).await;
        job = client.job(id).await?;
    }
    progress.finish();
    println!("{}", summary(&job));
    Ok(job)
}

pub fn status(args: StatusArgs) -> Result<()> {
    let client = args.server.client()?;
    let rt = runtime()?;
    if args.watch {
        let job = rt.block_on(watch(&client, &args.job))?;
        if job.status != JobStatus::Done {
            bail!("job {} ended {}", job.id, job.status.as_str());
        }
    } else {
        println!("{}", summary(&rt.block_on(client.job(&args.job))?));
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct CancelArgs {
    /// The job's id.
    pub job: String,
    #[command(flatten)]
    pub server: ServerArg,
}

pub fn cancel(args: CancelArgs) -> Result<()> {
    let client = args.server.client()?;
    let answer = runtime()?.block_on(client.cancel(&args.job))?;
    println!("job {} {}", answer.id, answer.status.as_str());
    Ok(())
}
