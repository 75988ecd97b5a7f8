//! `ignition solve`: the two-phase trajectory problem P1 from the
//! zero-control guess, with per-iteration progress and built-in verification.

use super::report::print_verification;
use super::{load_scenario, write_json};
use anyhow::{bail, Result};
use ignition_shared::mission::Mission;
use ignition_shared::optim::{guess, solve, Goal, ScpStatus};
use ignition_shared::verify::{verify_default, ViolationTolerance};
use ignition_shared::wire::Objective;
use ignition_shared::with_model;
use std::path::PathBuf;

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ObjectiveArg {
    MinFuel,
    MinTime,
}

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (TOML) or bundled scenario name.
    #[arg(long)]
    pub scenario: String,
    #[arg(long, value_enum, default_value = "min-fuel")]
    pub objective: ObjectiveArg,
    /// Trajectory file to write (ignition-trajectory/1 with the convergence history).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// PNG panel of the solution.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let scenario = load_scenario(&args.scenario)?;
    let mission = Mission::new(&scenario)?;
    let objective = match args.objective {
        ObjectiveArg::MinFuel => Objective::MinFuel,
        ObjectiveArg::MinTime => Objective::MinTime,
    };
    let settings = &mission.settings;
    println!(
        "{:>4} {:>6} {:>13} {:>13} {:>10} {:>10} {:>8} {:>4} {:>10} {:>8} {:>8} {:>8} {:>4} {:>5}",
        "iter",
        "obj_w",
        "cost",
        "candidate",
        "defect",
        "trust_w",
        "rho",
        "step",
        "step_inf",
        "lin_ms",
        "asm_ms",
        "qp_ms",
        "ipm",
        "form"
    );
    let (outcome, verification, fuel, traj) = with_model!(&mission.vehicle, m => {
        let init = guess::zero_control(m, settings.nodes, mission.dilation_guess, settings.steps_per_segment);
        let out = solve(m, &Goal::Objective(objective), init, settings, &mut |r| {
            println!(
                "{:>4} {:>6} {:>13.6e} {:>13.6e} {:>10.3e} {:>10.3e} {:>8.3} {:>4} {:>10.3e} {:>8.1} {:>8.1} {:>8.1} {:>4} {:>5}",
                r.iteration, r.objective_weight, r.cost, r.candidate_cost, r.max_defect, r.trust_weight, r.rho,
                if r.accepted { "acc" } else { "rej" }, r.step,
                r.linearize_s * 1e3, r.assemble_s * 1e3, r.solve_s * 1e3,
                r.clarabel_iterations, if r.exact_dynamics { "exact" } else { "pen" }
            );
        })?;
        let ver = verify_default(m, &out.solution.iterate, mission.acceptance.verify_rtol);
        let fuel = out.solution.fuel(m);
        let traj = out.solution.to_trajectory(m, mission.n_thrust());
        (out, ver, fuel, traj)
    });
    let sol = &outcome.solution;
    let lin: f64 = sol.history.iter().map(|r| r.linearize_s).sum();
    let asm: f64 = sol.history.iter().map(|r| r.assemble_s).sum();
    let qp: f64 = sol.history.iter().map(|r| r.solve_s).sum();
    println!(
        "status: {:?} after {} iterations in {:.2} s (linearize {:.2} s, assemble {:.2} s, Clarabel {:.2} s)",
        outcome.status,
        sol.history.len(),
        sol.wall_s,
        lin,
        asm,
        qp
    );
    println!(
        "objective {:?}: {:.4}; fuel {:.2} kg; flight time {:.3} s (tau_a {:.3}, tau_p {:.3}); largest scaled defect {:.3e}",
        objective,
        sol.objective,
        fuel,
        sol.flight_time(),
        sol.iterate.dilation[0],
        sol.iterate.dilation[1],
        sol.max_defect
    );
    let mut traj = traj;
    traj.extra.insert("scenario".into(), scenario.name().into());
    traj.extra
        .insert("objective".into(), format!("{objective:?}").into());
    traj.extra
        .insert("status".into(), format!("{:?}", outcome.status).into());
    traj.extra
        .insert("convergence".into(), serde_json::to_value(&sol.history)?);
    match &verification {
        Ok((v, _)) => {
            let alt = traj.states.last().map(|x| x[3]).unwrap_or(f64::NAN);
            print_verification(v, fuel, alt);
            traj.extra
                .insert("verification".into(), serde_json::to_value(v)?);
            traj.extra.insert(
                "violation_tolerance".into(),
                serde_json::to_value(ViolationTolerance::default())?,
            );
        }
        Err(e) => println!("verification failed: {e}"),
    }
    if let Some(out) = &args.out {
        write_json(out, &traj)?;
        println!("wrote {}", out.display());
    }
    if let Some(plot) = &args.plot {
        match &verification {
            Ok((_, samples)) => {
                let series = super::figures::series(&mission, &format!("{objective:?}"), samples);
                crate::plots::trajectory_panel(
                    plot,
                    &[series],
                    &super::figures::path_limits(&mission),
                )?;
                let conv = plot.with_file_name(format!(
                    "{}-convergence.png",
                    plot.file_stem().and_then(|s| s.to_str()).unwrap_or("solve")
                ));
                let costs: Vec<f64> = sol
                    .history
                    .iter()
                    .filter(|r| r.accepted)
                    .map(|r| r.candidate_cost)
                    .collect();
                let mut runs = vec![(
                    format!("{objective:?} (accepted iterates)"),
                    std::iter::once(sol.history.first().map(|r| r.cost).unwrap_or(f64::NAN))
                        .chain(costs)
                        .collect(),
                )];
                runs.retain(|r: &(String, Vec<f64>)| !r.1.is_empty());
                crate::plots::convergence(&conv, &runs, &super::figures::reference_histories())?;
                println!("wrote {} and {}", plot.display(), conv.display());
            }
            Err(_) => eprintln!("no plot: verification failed"),
        }
    }
    if outcome.status != ScpStatus::Converged {
        bail!("the SCP did not converge ({:?})", outcome.status);
    }
    Ok(())
}
