//! The Ignition reachability job service: a REST API over a SQLite store,
//! and the work protocol remote pull workers use to run expansion tasks.
//! `ignition serve` runs [`serve`]; tests and embedded setups use [`spawn`].

pub mod auth;
pub mod config;
pub mod http;
pub mod jobs;
pub mod metrics;
pub mod openapi;
pub mod queue;
pub mod runtime;
pub mod snapshot;
pub mod store;

pub use config::{ConfigError, ServerConfig};
pub use http::ApiContext;

use std::future::Future;
use std::net::SocketAddr;
use tokio::net::TcpListener;
use tokio::task::JoinHandle;

/// Opens the database (applying migrations) and binds the listener.
async fn start(config: ServerConfig) -> anyhow::Result<(TcpListener, ApiContext)> {
    config.validate()?;
    let store = store::Store::open(&config).await?;
    let addr = config.bind_addr()?;
    let listener = TcpListener::bind(addr)
        .await
        .map_err(|e| anyhow::anyhow!("cannot bind {addr}: {e}"))?;
    Ok((listener, ApiContext::new(store, config)))
}

async fn run(
    listener: TcpListener,
    ctx: ApiContext,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    // Leases that expired while the server was down are taken back at once.
    queue::sweep(&ctx).await?;
    let sweeper = tokio::spawn(queue::run_sweeper(ctx.clone()));
    let app = http::router(ctx);
    let served = axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await;
    sweeper.abort();
    served?;
    Ok(())
}

/// Serves until `shutdown` resolves. Prints `listening on http://ADDR` on
/// stdout once the port is bound, so harnesses can read the address.
pub async fn serve(
    config: ServerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let (listener, ctx) = start(config).await?;
    let addr = listener.local_addr()?;
    println!("listening on http://{addr}");
    tracing::info!(
        %addr,
        database = %ctx.config.database.display(),
        build = %ctx.config.build.describe(),
        "serving"
    );
    run(listener, ctx, shutdown).await
}

/// Starts the server in the background (bind port 0 for a free port) and
/// returns the bound address once it accepts connections. Aborting the
/// handle stops it.
pub async fn spawn(
    config: ServerConfig,
) -> anyhow::Result<(SocketAddr, JoinHandle<anyhow::Result<()>>)> {
    let (listener, ctx) = start(config).await?;
    let addr = listener.local_addr()?;
    let handle = tokio::spawn(run(listener, ctx, std::future::pending()));
    Ok((addr, handle))
}
