//! `ignition reach`: grow the hull of certified ignition points with local
//! threads and write every output a user looks at.

use super::{load_scenario, write_json};
use anyhow::{Context, Result};
use ignition_shared::mission::Mission;
use ignition_shared::reach::engine::{run_reach, ReachConfig, ReachRun};
use ignition_shared::reach::sampler::SamplerKind;
use ignition_shared::wire::Objective;
use indicatif::{ProgressBar, ProgressStyle};
use std::fmt::Write as _;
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
    let bar = ProgressBar::new(args.iterations as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} [{elapsed_precise}, ETA {eta}]")
            .expect("valid template"),
    );
    let run = run_reach(&mission, &config, &mut |p, _| {
        bar.set_position(p.done as u64);
        bar.set_message(format!(
            "accepted {} rejected {} volume {:.4e} m^3 gap {:.3}",
            p.accepted, p.rejected, p.volume_m3, p.gap
        ));
    })?;
    bar.finish();
    write_outputs(&args.out, &run)?;
    write_figures(&args.out, &run)?;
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

/// points.csv, hull.json, hull.obj, volume_history.csv, trajectories/.
pub fn write_outputs(dir: &Path, run: &ReachRun) -> Result<()> {
    std::fs::create_dir_all(dir.join("trajectories"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let mut csv = String::from(
        "iteration,kind,outcome,x_m,y_m,z_m,hull_id,origin_point,dir_x,dir_y,dir_z,scp_iterations,wall_s,message\n",
    );
    for r in &run.records {
        let p = r
            .point
            .map(|p| p.map(|v| format!("{v:.6}")))
            .unwrap_or_else(|| [String::new(), String::new(), String::new()]);
        let d = r
            .direction
            .map(|p| p.map(|v| format!("{v:.9}")))
            .unwrap_or_else(|| [String::new(), String::new(), String::new()]);
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{:.4},\"{}\"",
            r.iteration,
            r.kind,
            r.outcome.as_str(),
            p[0],
            p[1],
            p[2],
            r.hull_id.map(|v| v.to_string()).unwrap_or_default(),
            r.origin_point.map(|v| v.to_string()).unwrap_or_default(),
            d[0],
            d[1],
            d[2],
            r.scp_iterations,
            r.wall_s,
            r.message.clone().unwrap_or_default().replace('"', "'")
        );
    }
    std::fs::write(dir.join("points.csv"), csv)?;
    write_json(&dir.join("hull.json"), &run.hull().summary())?;
    std::fs::write(dir.join("hull.obj"), run.hull().to_obj())?;
    let mut vh = String::from("iteration,wall_s,volume_m3,gap\n");
    for v in &run.volume_history {
        let _ = writeln!(
            vh,
            "{},{:.4},{:.6e},{:.6e}",
            v.iteration, v.wall_s, v.volume_m3, v.gap
        );
    }
    std::fs::write(dir.join("volume_history.csv"), vh)?;
    let vertices = if run.hull().dimension() == 3 {
        run.reach.vertex_pids()
    } else {
        (0..run.certificates.len()).collect()
    };
    for id in vertices {
        if let Some(t) = run.certificates.get(id) {
            write_json(
                &dir.join("trajectories").join(format!("point-{id:05}.json")),
                t,
            )?;
        }
    }
    Ok(())
}

/// The reachability figures.
pub fn write_figures(dir: &Path, run: &ReachRun) -> Result<()> {
    let data = super::figures::reach_data(run);
    crate::plots::hull_projections(&dir.join("hull_projections.png"), &data)?;
    crate::plots::expansion_routes(&dir.join("expansion_routes.png"), &data)?;
    crate::plots::volume_history(&dir.join("volume_history.png"), &data)?;
    crate::plots::subproblem_histogram(&dir.join("subproblem_times.png"), &data)?;
    Ok(())
}
