//! `ignition serve` and `ignition work`: the job server and a pull worker.

use anyhow::Result;
use ignition_server::ServerConfig;
use ignition_worker::{shutdown_signal, SolverExecutor, WorkerConfig};
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args)]
pub struct ServeArgs {
    /// Configuration file (TOML); every key is also IGNITION_SERVER__<KEY>.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Address to listen on, e.g. 0.0.0.0:8080 (port 0 picks a free one).
    #[arg(long)]
    pub bind: Option<String>,
    /// SQLite database file.
    #[arg(long)]
    pub database: Option<PathBuf>,
    /// Bearer token workers must present (visible to other users in the
    /// process list; prefer --token-file or IGNITION_SERVER__WORKER_TOKEN).
    #[arg(long)]
    pub token: Option<String>,
    /// File holding the worker token (trimmed); replaces --token when given.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// PEM certificate chain: serve HTTPS (with --tls-key).
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// PEM private key of --tls-cert.
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct WorkArgs {
    /// Configuration file (TOML); every key is also IGNITION_WORKER__<KEY>.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Server URL, e.g. http://10.0.0.5:8080.
    #[arg(long)]
    pub server: Option<String>,
    /// The server's worker token (visible to other users in the process
    /// list; prefer --token-file or IGNITION_WORKER__TOKEN).
    #[arg(long)]
    pub token: Option<String>,
    /// File holding the token (trimmed); replaces --token when given.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// PEM file of the private CA that signed an https:// server's
    /// certificate (that CA alone is trusted; default: the system's roots).
    #[arg(long)]
    pub ca_file: Option<PathBuf>,
    /// Tasks solved at once (0: one per core).
    #[arg(long)]
    pub threads: Option<u32>,
    #[arg(long)]
    pub worker_id: Option<String>,
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}

pub fn serve(args: ServeArgs) -> Result<()> {
    let mut overrides = Vec::new();
    if let Some(v) = args.bind {
        overrides.push(("bind".to_string(), v));
    }
    if let Some(v) = args.database {
        overrides.push(("database".to_string(), v.display().to_string()));
    }
    if let Some(v) = args.token {
        overrides.push(("worker_token".to_string(), v));
    }
    if let Some(v) = args.token_file {
        overrides.push(("worker_token_file".to_string(), v.display().to_string()));
    }
    if let Some(v) = args.tls_cert {
        overrides.push(("tls_cert_file".to_string(), v.display().to_string()));
    }
    if let Some(v) = args.tls_key {
        overrides.push(("tls_key_file".to_string(), v.display().to_string()));
    }
    let mut config = ServerConfig::load(args.config.as_deref(), &overrides)?;
    config.build = ignition::build_info();
    runtime()?.block_on(ignition_server::serve(config, shutdown_signal()))
}

pub fn work(args: WorkArgs) -> Result<()> {
    let mut overrides = Vec::new();
    if let Some(v) = args.server {
        overrides.push(("server".to_string(), v));
    }
    if let Some(v) = args.token {
        overrides.push(("token".to_string(), v));
    }
    if let Some(v) = args.token_file {
        overrides.push(("token_file".to_string(), v.display().to_string()));
    }
    if let Some(v) = args.ca_file {
        overrides.push(("ca_file".to_string(), v.display().to_string()));
    }
    if let Some(v) = args.threads {
        overrides.push(("threads".to_string(), v.to_string()));
    }
    if let Some(v) = args.worker_id {
        overrides.push(("worker_id".to_string(), v));
    }
    let mut config = WorkerConfig::load(args.config.as_deref(), &overrides)?;
    config.build = ignition::build_info();
    // The worker process is the machine's share this worker may use.
    let executor = SolverExecutor::with_threads(config.effective_threads() as usize)?;
    runtime()?.block_on(ignition_worker::run(
        config,
        Arc::new(executor),
        shutdown_signal(),
    ))
}
