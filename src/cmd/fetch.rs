//! `ignition fetch`: a job's result bundle from the service, as the archive
//! itself (`--bundle FILE`) or unpacked with the reachability figures
//! (`--out DIR`), ready for `ignition verify`.

use anyhow::{bail, Context, Result};
use ignition_shared::bundle::{read_manifest, read_report, unpack_tar_gz_bytes};
use ignition_shared::reach::report::ReachReport;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// The job's id.
    pub job: String,
    #[command(flatten)]
    pub server: super::jobs::ServerArg,
    /// Write the bundle archive (gzipped tar) to this file.
    #[arg(long)]
    pub bundle: Option<PathBuf>,
    /// Unpack the bundle into this directory and draw its figures.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    if args.bundle.is_none() && args.out.is_none() {
        bail!("say where the result goes: --bundle FILE, --out DIR, or both");
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let client = args.server.client()?;
    let archive = rt.block_on(client.bundle(&args.job))?;
    if let Some(file) = &args.bundle {
        if let Some(dir) = file.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        std::fs::write(file, &archive).with_context(|| format!("writing {}", file.display()))?;
        println!("wrote {} ({} bytes)", file.display(), archive.len());
    }
    if let Some(out) = &args.out {
        let report = unpack_with_figures(&archive, out)?;
        println!(
            "wrote {}: hull of {} points, {} vertices, volume {:.6e} m^3",
            out.display(),
            report.points.len(),
            report.hull.vertices.len(),
            report.hull.volume_m3
        );
    }
    Ok(())
}

/// Unpacks a bundle archive into `out` and draws the reachability figures
/// from its files; returns the report they hold.
pub fn unpack_with_figures(archive: &[u8], out: &Path) -> Result<ReachReport> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    unpack_tar_gz_bytes(archive, out)?;
    let manifest = read_manifest(out)?;
    let report = read_report(out, &manifest)?;
    super::reach::write_figures(out, &report)?;
    Ok(report)
}
