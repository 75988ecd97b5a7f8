//! The service tests, one binary: the real server (in this process or as
//! an `ignition serve` child) over loopback, through the one harness in
//! [`support`]. One binary instead of one per file: each would link and
//! optimize the same server, client and harness again.

mod support;

mod browser;
mod bundle;
mod client_cli;
mod e2e;
mod events;
mod idle_exit;
mod keys;
mod openapi;
mod protocol;
mod tls;
mod vehicle;
mod workers;
