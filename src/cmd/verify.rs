//! `ignition verify`: checks a result bundle (archive or directory) without
//! the server; see `ignition_shared::bundle::check` for what is checked.

use super::progress::Progress;
use anyhow::{bail, Result};
use ignition_shared::bundle::check::check_bundle;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// A bundle: `bundle.tar.gz` from `ignition fetch --bundle`, or a
    /// directory from `ignition reach --out` or `ignition fetch --out`.
    pub path: PathBuf,
    /// Also write the table as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let bar = Progress::new(0, "certificates re-integrated");
    let progress = |done: usize, total: usize| bar.update(done as u64, total as u64, "");
    let check = check_bundle(&args.path, &progress)?;
    bar.finish();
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
