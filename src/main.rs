//! `ignition`: the command-line front end of the Ignition reachability system.

mod cmd;

use ignition::plots;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "ignition",
    version = ignition::VERSION,
    about = "Where can a returning booster relight its engine and still land?"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Re-integrate a trajectory file (or the zero-control flight) and summarize it.
    Simulate(cmd::simulate::Args),
    /// Solve the two-phase trajectory problem P1 by SCP.
    Solve(cmd::solve::Args),
    /// Grow the reachable set of ignition points (local threads).
    Reach(cmd::reach::Args),
    /// Run the job server (REST API, SQLite store).
    Serve(cmd::service::ServeArgs),
    /// Run a pull worker against a server.
    Work(cmd::service::WorkArgs),
    /// The main job: embedded server and local workers on the reference scenario.
    Demo(cmd::demo::Args),
    /// API keys of a server's database: create, list, revoke.
    #[command(subcommand)]
    Keys(cmd::keys::Command),
    /// Scenario files: check one and its tables.
    #[command(subcommand)]
    Scenario(cmd::scenario::Command),
    /// Submit a job to a server.
    Submit(cmd::jobs::SubmitArgs),
    /// List a server's jobs.
    Jobs(cmd::jobs::JobsArgs),
    /// A job's status and progress (--watch: follow it to the end).
    Status(cmd::jobs::StatusArgs),
    /// Cancel a job.
    Cancel(cmd::jobs::CancelArgs),
    /// Download a job's result bundle from a server.
    Fetch(cmd::fetch::Args),
    /// Check a result bundle without the server: checksums, certificates, hull.
    Verify(cmd::verify::Args),
}

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Solve(a) => cmd::solve::run(a),
        Command::Reach(a) => cmd::reach::run(a),
        Command::Serve(a) => cmd::service::serve(a),
        Command::Work(a) => cmd::service::work(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Keys(c) => cmd::keys::run(c),
        Command::Scenario(c) => cmd::scenario::run(c),
        Command::Submit(a) => cmd::jobs::submit(a),
        Command::Jobs(a) => cmd::jobs::jobs(a),
        Command::Status(a) => cmd::jobs::status(a),
        Command::Cancel(a) => cmd::jobs::cancel(a),
        Command::Fetch(a) => cmd::fetch::run(a),
        Command::Verify(a) => cmd::verify::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
