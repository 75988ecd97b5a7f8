//! `ignition reach`: grow the hull of certified ignition points with local
//! threads and write every output a user looks at.

use super::load_scenario;
use super::progress::Progress;
use anyhow::{Context, Result};
use ignition_shared::bundle::{counts_of_run, Bundle, BundleInput, ManifestSettings};
use ignition_shared::mission::Mission;
use ignition_shared::reach::engine::{run_reach, ReachConfig, ReachRun};
use ignition_shared::reach::report::ReachReport;
use ignition_shared::reach::sampler::SamplerKind;
use ignition_shared::wire::Objective;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (TOML) or bundled scenario name.
    #[arg(long)]
    pub scenario: String,
    /// Number of expansion subproblems after the initial solve.
    #[arg(long)]
    pub iterations: usize,
    #[arg(long, default_value = "facet")]
    pub sampler: SamplerKind,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let scenario = load_scenario(&args.scenario)?;
    let mission = Mission::new(&scenario)?;
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let config = ReachConfig {
        iterations: args.iterations,
        sampler: args.sampler,
        seed: args.seed,
        threads,
        objective: Objective::MinFuel,
    };
    println!(
        "{}: initial min-fuel solve, then {} expansions with the {} sampler on {} threads (seed {})",
        scenario.name(),
        args.iterations,
        args.sampler.name(),
        threads,
        args.seed
    );
    let progress = Progress::new(args.iterations as u64, "expansions");
    let run = run_reach(&mission, &config, &mut |p, _| {
        progress.update(
            p.done as u64,
            p.target as u64,
            &format!(
                "accepted {} rejected {} volume {:.4e} m^3 gap {:.3}",
                p.accepted, p.rejected, p.volume_m3, p.gap
            ),
        );
    })?;
    progress.finish();
    let settings = ManifestSettings {
        iterations: args.iterations as u64,
        sampler: args.sampler.name().to_string(),
        seed: args.seed,
        threads: Some(threads as u64),
        max_attempts: None,
    };
    write_outputs(&args.out, &mission, &run, settings)?;
    let counts = run.outcome_counts();
    println!(
        "done in {:.1} s: hull of {} points, {} vertices, volume {:.6e} m^3; outcomes {:?}",
        run.wall_s,
        run.hull().points().len(),
        run.hull().vertex_ids().len(),
        run.hull().volume(),
        counts
    );
    println!(
        "note: the set is an estimate (no inner or outer guarantee); every vertex is certified by the trajectory in {}",
        args.out.join("trajectories").display()
    );
    Ok(())
}

/// The run as a bundle (the report's files, the scenario with its tables,
/// the manifest) and the reachability figures.
pub fn write_outputs(
    dir: &Path,
    mission: &Mission,
    run: &ReachRun,
    settings: ManifestSettings,
) -> Result<ReachReport> {
    let build = ignition::build_info();
    let report = ReachReport::from_run(run, &build)?;
    let bundle = Bundle::assemble(BundleInput {
        report: &report,
        scenario: &mission.scenario,
        scenario_hash: mission.scenario.content_hash(),
        job: None,
        settings,
        counts: counts_of_run(run),
        producer: build,
    })?;
    bundle
        .write_dir(dir)
        .with_context(|| format!("writing the bundle into {}", dir.display()))?;
    write_figures(dir, &report)?;
    Ok(report)
}

/// The reachability figures.
pub fn write_figures(dir: &Path, report: &ReachReport) -> Result<()> {
    let data = super::figures::reach_data(report);
    crate::plots::hull_projections(&dir.join("hull_projections.png"), &data)?;
    crate::plots::expansion_routes(&dir.join("expansion_routes.png"), &data)?;
    crate::plots::volume_history(&dir.join("volume_history.png"), &data)?;
    if !report.tasks.is_empty() {
        crate::plots::subproblem_histogram(&dir.join("subproblem_times.png"), &data)?;
    }
    Ok(())
}
