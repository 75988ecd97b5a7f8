//! `ignition simulate`: re-integrate a trajectory file, or the zero-control
//! flight, with the adaptive integrator and report it.

use super::report::print_verification;
use super::{load_scenario, write_json};
use anyhow::{Context, Result};
use ignition_shared::mission::{Mission, Vehicle};
use ignition_shared::model::Model;
use ignition_shared::optim::solution::trajectory_to_iterate;
use ignition_shared::optim::transcription::Iterate;
use ignition_shared::trajectory::Trajectory;
use ignition_shared::verify::verify_default;
use ignition_shared::with_model;
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (TOML) or bundled scenario name (kerbin-rtls, lander-3dof).
    #[arg(long)]
    pub scenario: String,
    /// Trajectory file (ignition-trajectory/1) whose controls to re-integrate.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Where to write the dense state history (JSON).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Serialize)]
struct History<'a> {
    format: &'static str,
    scenario: &'a str,
    tau_a: f64,
    tau_p: f64,
    /// Columns of `x` and `u` follow the trajectory file's order.
    samples: Vec<SampleOut>,
    verification: &'a ignition_shared::verify::Verification,
}

#[derive(Serialize)]
struct SampleOut {
    t: f64,
    tau: f64,
    x: Vec<f64>,
    u: Vec<f64>,
}

pub fn run(args: Args) -> Result<()> {
    let scenario = load_scenario(&args.scenario)?;
    let mission = Mission::new(&scenario)?;
    let iterate: Iterate = match &args.trajectory {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let t: Trajectory = serde_json::from_str(&text)
                .with_context(|| format!("parsing {}", path.display()))?;
            t.validate(&mission.trajectory_shape())?;
            let x0 = with_model!(&mission.vehicle, m => m.initial_state());
            if t.x0
                .iter()
                .zip(&x0)
                .any(|(a, b)| (a - b).abs() > 1e-9 * (1.0 + b.abs()))
            {
                eprintln!("note: the trajectory's x0 differs from the scenario's initial state; integrating from the scenario's");
            }
            trajectory_to_iterate(&t)
        }
        None => {
            let (d, nodes) = with_model!(&mission.vehicle, m => (m.dims(), mission.settings.nodes));
            Iterate {
                x: vec![vec![0.0; d.nx]; nodes],
                u: vec![vec![0.0; d.nu]; nodes],
                dilation: [40.0, 40.0],
            }
        }
    };
    let (v, samples) = with_model!(&mission.vehicle, m => verify_default(m, &iterate, mission.acceptance.verify_rtol))?;
    let last = samples.last().context("no samples")?;
    let (fuel, altitude) = match &mission.vehicle {
        Vehicle::Booster(b) => (
            b.x0[0] - last.x[0],
            b.planet.altitude([last.x[1], last.x[2], last.x[3]]),
        ),
        Vehicle::Lander(l) => (l.initial_state()[0] - last.x[0], last.x[3]),
    };
    println!(
        "{}: flight of {:.2} s (tau_a = {:.2} s, tau_p = {:.2} s)",
        scenario.name(),
        last.t,
        iterate.dilation[0],
        iterate.dilation[1]
    );
    print_verification(&v, fuel, altitude);
    if let Some(out) = &args.out {
        let history = History {
            format: "ignition-history/1",
            scenario: scenario.name(),
            tau_a: iterate.dilation[0],
            tau_p: iterate.dilation[1],
            samples: samples
                .iter()
                .map(|s| SampleOut {
                    t: s.t,
                    tau: s.tau,
                    x: s.x.clone(),
                    u: s.u.clone(),
                })
                .collect(),
            verification: &v,
        };
        write_json(out, &history)?;
        println!("wrote {} ({} samples)", out.display(), samples.len());
    }
    Ok(())
}
