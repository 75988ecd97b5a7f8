//! `ignition reach`: grow the hull of certified ignition points with local
//! threads and write every output a user looks at.

use super::load_scenario;
use super::progress::Progress;
use anyhow::{Context, Result};
use ignition_shared::bundle::{counts_of_run, Bundle, BundleInput, ManifestSettings};
use ignition_shared::mission::Mission;
use ignition_shared::reach::engine::{run_reach, PointRecord, ReachConfig, ReachRun};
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
    /// How directions are chosen: dual (multiplier planes, the default),
    /// facet or random (the paper's).
    #[arg(long, default_value = "dual")]
    pub sampler: SamplerKind,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Tasks planned ahead of the oldest unmerged result (default: 4 per
    /// thread). A run is reproducible for a seed and a lookahead, whatever
    /// the thread count.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub lookahead: Option<u64>,
    /// Stop early once the sampler's gap (largest facet gap over the hull
    /// diameter, the convergence measure) is at or below this.
    #[arg(long, value_parser = parse_target_gap)]
    pub target_gap: Option<f64>,
    /// Run each of these samplers (comma-separated, e.g.
    /// `random,facet,dual`) into its own folder under `--out`, and compare
    /// them: `volume_by_sampler.png` and `compare.md`.
    #[arg(long, value_delimiter = ',', num_args = 1.., conflicts_with = "sampler")]
    pub compare: Option<Vec<SamplerKind>>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

/// A target gap: a finite number above zero.
pub fn parse_target_gap(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!(
            "{text:?} is not a gap above zero (for example 0.01)"
        )),
    }
}

pub fn run(args: Args) -> Result<()> {
    let scenario = load_scenario(&args.scenario)?;
    let mission = Mission::new(&scenario)?;
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if let Some(samplers) = &args.compare {
        return compare(&args, &mission, threads, samplers);
    }
    run_one(&args, &mission, threads, args.sampler, &args.out)?;
    println!(
        "note: the set is an estimate (no inner or outer guarantee); every vertex is certified by the trajectory in {}",
        args.out.join("trajectories").display()
    );
    Ok(())
}

/// One run with `sampler`, its outputs written into `out`.
fn run_one(
    args: &Args,
    mission: &Mission,
    threads: usize,
    sampler: SamplerKind,
    out: &Path,
) -> Result<ReachRun> {
    let config = ReachConfig {
        iterations: args.iterations,
        sampler,
        seed: args.seed,
        threads,
        objective: Objective::MinFuel,
        lookahead: args.lookahead.map(|l| l as usize),
        target_gap: args.target_gap,
    };
    println!(
        "{}: initial min-fuel solve, then {} expansions with the {} sampler on {} threads (seed {}, lookahead {})",
        mission.scenario.name(),
        args.iterations,
        sampler.name(),
        threads,
        args.seed,
        config.lookahead()
    );
    let progress = Progress::new(args.iterations as u64, "expansions");
    let run = run_reach(mission, &config, &mut |p, _| {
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
        sampler: sampler.name().to_string(),
        seed: args.seed,
        threads: Some(threads as u64),
        lookahead: Some(config.lookahead() as u64),
        max_attempts: None,
        target_gap: args.target_gap,
    };
    write_outputs(out, mission, &run, settings)?;
    let counts = run.outcome_counts();
    let expansions = run.records.len().saturating_sub(1);
    if let (Some(target), true) = (args.target_gap, expansions < args.iterations) {
        let gap = run.volume_history.last().map_or(f64::INFINITY, |v| v.gap);
        println!(
            "stopped after {expansions} of {} expansions: gap {gap:.4} reached the target {target}",
            args.iterations
        );
    }
    println!(
        "done in {:.1} s: hull of {} points, {} vertices, volume {:.6e} m^3; outcomes {:?}",
        run.wall_s,
        run.hull().points().len(),
        run.hull().vertex_ids().len(),
        run.hull().volume(),
        counts
    );
    Ok(run)
}

/// `--compare`: one run per sampler from the same seed, each in its own
/// folder under `--out`, then the volume of every sampler against
/// subproblems and against wall time (`volume_by_sampler.png`) and a table
/// of what each run did (`compare.md`).
fn compare(args: &Args, mission: &Mission, threads: usize, samplers: &[SamplerKind]) -> Result<()> {
    let mut volumes = Vec::new();
    let mut summaries = Vec::new();
    for &sampler in samplers {
        let dir = args.out.join(sampler.name());
        let run = run_one(args, mission, threads, sampler, &dir)?;
        volumes.push((
            sampler.name().to_string(),
            run.volume_history
                .iter()
                .map(|v| (v.iteration, v.wall_s, v.volume_m3))
                .collect::<Vec<_>>(),
        ));
        summaries.push(RunSummary::of(sampler, &run));
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let figure = args.out.join("volume_by_sampler.png");
    crate::plots::volume_comparison(&figure, &volumes)?;
    let table = comparison_table(&summaries, args);
    let md = args.out.join("compare.md");
    std::fs::write(&md, &table).with_context(|| format!("writing {}", md.display()))?;
    println!("{table}");
    println!("figure: {}; table: {}", figure.display(), md.display());
    Ok(())
}

/// What one run of a comparison did.
struct RunSummary {
    sampler: SamplerKind,
    expansions: usize,
    wall_s: f64,
    /// (subproblems, volume) at the checkpoints the run reached.
    volume_at: Vec<(usize, f64)>,
    outcomes: Vec<(&'static str, usize)>,
    iterations_median: f64,
    iterations_p90: f64,
    /// Per SCP iteration, medians over subproblems, ms.
    linearize_ms: f64,
    assemble_ms: f64,
    conic_ms: f64,
    /// Per subproblem, median, s: the whole task and what the SCP's steps
    /// leave of it (mostly the re-integration check).
    task_s: f64,
    other_s: f64,
}

const CHECKPOINTS: [usize; 7] = [100, 300, 1000, 2000, 3000, 5000, 10000];

impl RunSummary {
    fn of(sampler: SamplerKind, run: &ReachRun) -> Self {
        let tasks: Vec<&PointRecord> = run.records.iter().skip(1).collect();
        let quantile = |mut v: Vec<f64>, q: f64| {
            v.sort_by(f64::total_cmp);
            if v.is_empty() {
                return f64::NAN;
            }
            v[((v.len() - 1) as f64 * q).round() as usize]
        };
        let per_iteration = |f: fn(&PointRecord) -> f64| {
            quantile(
                tasks
                    .iter()
                    .filter(|r| r.scp_iterations > 0)
                    .map(|r| 1e3 * f(r) / r.scp_iterations as f64)
                    .collect(),
                0.5,
            )
        };
        let iterations: Vec<f64> = tasks.iter().map(|r| r.scp_iterations as f64).collect();
        RunSummary {
            sampler,
            expansions: tasks.len(),
            wall_s: run.wall_s,
            volume_at: CHECKPOINTS
                .iter()
                .filter_map(|&at| {
                    run.volume_history
                        .iter()
                        .find(|v| v.iteration == at)
                        .map(|v| (at, v.volume_m3))
                })
                .collect(),
            outcomes: run.outcome_counts().into_iter().collect(),
            iterations_median: quantile(iterations.clone(), 0.5),
            iterations_p90: quantile(iterations, 0.9),
            linearize_ms: per_iteration(|r| r.linearize_s),
            assemble_ms: per_iteration(|r| r.assemble_s),
            conic_ms: per_iteration(|r| r.conic_s),
            task_s: quantile(tasks.iter().map(|r| r.wall_s).collect(), 0.5),
            other_s: quantile(
                tasks
                    .iter()
                    .map(|r| r.wall_s - r.linearize_s - r.assemble_s - r.conic_s)
                    .collect(),
                0.5,
            ),
        }
    }
}

/// The comparison as a Markdown table, one column per sampler.
fn comparison_table(runs: &[RunSummary], args: &Args) -> String {
    let mut rows: Vec<(String, Vec<String>)> = Vec::new();
    let mut row = |name: &str, f: &dyn Fn(&RunSummary) -> String| {
        rows.push((name.to_string(), runs.iter().map(f).collect()));
    };
    row("expansions", &|r| r.expansions.to_string());
    row("wall, s", &|r| format!("{:.1}", r.wall_s));
    for at in CHECKPOINTS.into_iter().filter(|&at| at <= args.iterations) {
        row(&format!("volume after {at}, m^3"), &|r| {
            r.volume_at
                .iter()
                .find(|(k, _)| *k == at)
                .map_or("-".into(), |(_, v)| format!("{v:.4e}"))
        });
    }
    let total = |r: &RunSummary| (r.expansions + 1).max(1) as f64;
    if let Some(first) = runs.first() {
        for (k, (outcome, _)) in first.outcomes.iter().enumerate() {
            row(outcome, &|r| {
                let n = r.outcomes.get(k).map_or(0, |o| o.1);
                format!("{n} ({:.1}%)", 100.0 * n as f64 / total(r))
            });
        }
    }
    row("SCP iterations per subproblem, median / p90", &|r| {
        format!("{} / {}", r.iterations_median, r.iterations_p90)
    });
    row(
        "per SCP iteration, ms: linearize / assemble / Clarabel (medians)",
        &|r| {
            format!(
                "{:.1} / {:.2} / {:.1}",
                r.linearize_ms, r.assemble_ms, r.conic_ms
            )
        },
    );
    row(
        "per subproblem, s: task / outside the SCP steps (medians)",
        &|r| format!("{:.3} / {:.3}", r.task_s, r.other_s),
    );
    let mut out = format!(
        "{}, {} expansions per sampler, seed {}, threads: {}{}\n\n| |",
        args.scenario,
        args.iterations,
        args.seed,
        args.threads.map_or("all".to_string(), |t| t.to_string()),
        args.lookahead
            .map_or(String::new(), |l| format!(", lookahead {l}"))
    );
    for r in runs {
        out.push_str(&format!(" {} |", r.sampler.name()));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(runs.len()));
    out.push('\n');
    for (name, cells) in rows {
        out.push_str(&format!("| {name} | {} |\n", cells.join(" | ")));
    }
    out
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
