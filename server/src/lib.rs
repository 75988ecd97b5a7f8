//! The Ignition reachability job service: a REST API over a SQLite store,
//! and the work protocol remote pull workers use to run expansion tasks.
//! `ignition serve` runs [`serve`]; tests and embedded setups use [`spawn`].

pub mod auth;
pub mod config;
pub mod events;
pub mod http;
pub mod jobs;
pub mod metrics;
pub mod openapi;
pub mod queue;
pub mod runtime;
pub mod snapshot;
pub mod store;
pub mod tls;

pub use config::{ConfigError, ServerConfig};
pub use http::ApiContext;

use axum::serve::ListenerExt;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::TcpListener;
use tokio::task::JoinHandle;

/// The bound listening socket, with the TLS configuration it serves with.
struct Listener {
    tcp: TcpListener,
    tls: Option<Arc<rustls::ServerConfig>>,
}

/// Opens the database (applying migrations), reads the TLS certificate and
/// binds the listener.
async fn start(config: ServerConfig) -> anyhow::Result<(Listener, ApiContext)> {
    config.validate()?;
    let tls = tls::server_tls(&config)?;
    let store = store::Store::open(&config).await?;
    let addr = config.bind_addr()?;
    let tcp = TcpListener::bind(addr)
        .await
        .map_err(|e| anyhow::anyhow!("cannot bind {addr}: {e}"))?;
    Ok((Listener { tcp, tls }, ApiContext::new(store, config)))
}

async fn run(
    listener: Listener,
    ctx: ApiContext,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    // Leases that expired while the server was down are taken back at once.
    queue::sweep(&ctx).await?;
    let sweeper = tokio::spawn(queue::run_sweeper(ctx.clone()));
    let feeds = ctx.clone();
    let shutdown = async move {
        shutdown.await;
        // Open event streams would hold the graceful shutdown up forever.
        feeds.feeds.close();
    };
    let app = http::router(ctx);
    // Small answers go out at once: without TCP_NODELAY a TLS handshake's
    // second segment waited ~40 ms for the client's delayed ACK.
    let served = match listener.tls {
        None => axum::serve(
            listener.tcp.tap_io(|tcp| {
                let _ = tcp.set_nodelay(true);
            }),
            app,
        )
        .with_graceful_shutdown(shutdown)
        .await
        .map_err(anyhow::Error::from),
        Some(tls) => {
            // As axum::serve's graceful shutdown: stop accepting, then wait
            // for the connections in flight.
            let handle = axum_server::Handle::new();
            let stop = handle.clone();
            tokio::spawn(async move {
                shutdown.await;
                stop.graceful_shutdown(None);
            });
            let config = axum_server::tls_rustls::RustlsConfig::from_config(tls);
            async {
                axum_server::from_tcp_rustls(listener.tcp.into_std()?, config)?
                    .map(|tls| tls.acceptor(axum_server::accept::NoDelayAcceptor::new()))
                    .handle(handle)
                    .serve(app.into_make_service())
                    .await
            }
            .await
            .map_err(anyhow::Error::from)
        }
    };
    sweeper.abort();
    served?;
    Ok(())
}

/// Serves until `shutdown` resolves. Prints `listening on http://ADDR` (or
/// `https://`) on stdout once the port is bound, so harnesses can read the
/// address.
pub async fn serve(
    config: ServerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let (listener, ctx) = start(config).await?;
    let addr = listener.tcp.local_addr()?;
    println!("listening on {}://{addr}", ctx.config.scheme());
    tracing::info!(
        %addr,
        tls = ctx.config.tls_enabled(),
        database = %ctx.config.database.display(),
        build = %ctx.config.build.describe(),
        "serving"
    );
    if !ctx.config.tls_enabled() && !addr.ip().is_loopback() {
        tracing::warn!(
            %addr,
            "plain HTTP off loopback: keys and worker tokens cross the network unencrypted; set tls_cert_file and tls_key_file, or serve behind a TLS proxy"
        );
    }
    run(listener, ctx, shutdown).await
}

/// Starts the server in the background (bind port 0 for a free port) and
/// returns the bound address once it accepts connections. Aborting the
/// handle stops it.
pub async fn spawn(
    config: ServerConfig,
) -> anyhow::Result<(SocketAddr, JoinHandle<anyhow::Result<()>>)> {
    let (listener, ctx) = start(config).await?;
    let addr = listener.tcp.local_addr()?;
    let handle = tokio::spawn(run(listener, ctx, std::future::pending()));
    Ok((addr, handle))
}
