//! `ignition verify`: checks a result bundle (archive or directory) without
//! the server; see `ignition_shared::bundle::check` for what is checked.

use anyhow::{bail, Result};
use ignition_shared::bundle::check::check_bundle;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct Args {
    /// A bundle: `bundle.tar.gz` from `ignition fetch --bundle`, or a
    /// directory from `ignition reach --out` or `ignition fetch --out`.
    pub path: PathBuf,
    /// Also write the table as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Lines of progress when the output is not a terminal.
const LINE_EVERY: Duration = Duration::from_secs(5);

pub fn run(args: Args) -> Result<()> {
    let terminal = std::io::stderr().is_terminal();
    let bar = ProgressBar::hidden();
    if terminal {
        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template(
                "{bar:30} {pos}/{len} certificates re-integrated [{elapsed_precise}, ETA {eta}]",
            )
            .expect("valid template"),
        );
    }
    let last_line = Mutex::new(Instant::now());
    let progress = |done: usize, total: usize| {
        if terminal {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            return;
        }
        let mut last = last_line.lock().unwrap_or_else(|p| p.into_inner());
        if done == total || last.elapsed() >= LINE_EVERY {
            eprintln!("verify: {done} of {total} certificates re-integrated");
            *last = Instant::now();
        }
    };
    let check = check_bundle(&args.path, &progress)?;
    bar.finish_and_clear();
    print!("{}", check.table());
    if let Some(path) = &args.json {
        super::write_json(path, &check)?;
    }
    let failures = check.failures();
    if !failures.is_empty() {
        bail!(
            "{} of {} checks failed: {}",
            failures.len(),
            check.rows.len(),
            failures
                .iter()
                .map(|r| format!("{} {}", r.check, r.subject))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    println!(
        "verified {}: every check passed ({} rows)",
        args.path.display(),
        check.rows.len()
    );
    Ok(())
}
