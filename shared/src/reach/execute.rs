//! Running one reachability task: the SCP solve, then the acceptance test of
//! spec 5.3 (converged, small defect, re-integrated landing on the pad,
//! path constraints held along the re-integrated flight). The
//! local engine and remote workers both call this.

use crate::integrate::simulate::Sample;
use crate::mission::Mission;
use crate::model::Model;
use crate::optim::solution::{iterate_to_trajectory, trajectory_to_iterate};
use crate::optim::{guess, solve, Goal, ScpOutcome, ScpSettings, ScpStatus};
use crate::verify::{verify_default, Verification, VerifyError};
use crate::wire::{ExpansionTask, Outcome, SolveStats, TaskResult, TaskSpec};
use crate::with_model;
use std::time::Instant;

/// The SCP settings a task runs with: the initialization problem uses the
/// tight tolerance, expansions the looser reachability one.
pub fn task_settings(mission: &Mission, spec: &TaskSpec) -> ScpSettings {
    let mut s = mission.settings.clone();
    if !matches!(spec, TaskSpec::Initial { .. }) {
        s.tol = mission.optimizer.tol_reach;
        s.max_iterations = mission.optimizer.reach_max_iterations;
    }
    s
}

/// Solves and checks one task. Never panics on bad input: problems become
/// a `NumericalFailure` outcome with a message.
pub fn execute_task(mission: &Mission, task: &ExpansionTask) -> TaskResult {
    let start = Instant::now();
    with_model!(&mission.vehicle, m => run(m, mission, task, start))
}

fn failure(outcome: Outcome, message: String, start: Instant) -> TaskResult {
    TaskResult {
        outcome,
        ignition_point: None,
        trajectory: None,
        support_value: None,
        support_normal: None,
        stats: SolveStats {
            wall_s: start.elapsed().as_secs_f64(),
            ..Default::default()
        },
        message: Some(message),
    }
}

fn run<M: Model>(model: &M, mission: &Mission, task: &ExpansionTask, start: Instant) -> TaskResult {
    let settings = task_settings(mission, &task.spec);
    let nodes = settings.nodes;
    let (goal, init) = match &task.spec {
        TaskSpec::Initial { objective } => (
            Goal::Objective(*objective),
            guess::zero_control(
                model,
                nodes,
                mission.dilation_guess,
                settings.steps_per_segment,
            ),
        ),
        spec => {
            let Some(warm) = &task.warm_start else {
                return failure(
                    Outcome::NumericalFailure,
                    "expansion task without a warm start".into(),
                    start,
                );
            };
            if let Err(e) = mission.certificate_shape().check(warm) {
                return failure(Outcome::NumericalFailure, format!("warm start: {e}"), start);
            }
            let direction = match spec {
                TaskSpec::Ray { direction, .. } | TaskSpec::Support { direction } => {
                    unit(*direction)
                }
                TaskSpec::Initial { .. } => None,
            };
            let Some(direction) = direction else {
                return failure(
                    Outcome::NumericalFailure,
                    "direction is zero or not finite".into(),
                    start,
                );
            };
            let goal = match spec {
                TaskSpec::Ray { origin, .. } if origin.iter().all(|v| v.is_finite()) => Goal::Ray {
                    origin: *origin,
                    direction,
                },
                TaskSpec::Ray { origin, .. } => {
                    return failure(
                        Outcome::NumericalFailure,
                        format!("origin {origin:?} is not finite"),
                        start,
                    )
                }
                _ => Goal::Support { direction },
            };
            (goal, trajectory_to_iterate(warm))
        }
    };
    let mut history_costs = Vec::new();
    let mut outcome = match solve(model, &goal, init, &settings, &mut |r| {
        history_costs.push(r.cost)
    }) {
        Ok(o) => o,
        Err(e) => return failure(Outcome::NumericalFailure, e.to_string(), start),
    };
    let mut judged = judge(model, mission, &outcome);
    let mut repair_record = None;
    if let Some(repair) = repair_settings(&settings, &goal, judged.outcome) {
        let warm = outcome.solution.iterate.clone();
        let first_iterations = history_costs.len();
        let unrepaired = judged.outcome;
        if let Ok(mut second) = solve(model, &goal, warm, &repair, &mut |r| {
            history_costs.push(r.cost)
        }) {
            let mut history = std::mem::take(&mut outcome.solution.history);
            history.append(&mut second.solution.history);
            second.solution.history = history;
            judged = judge(model, mission, &second);
            if let Some(m) = &mut judged.message {
                m.push_str(&format!(
                    " (after a repair solve at w_point {:e}, w_ctcs {:e})",
                    repair.w_point, repair.w_ctcs
                ));
            }
            repair_record = Some(RepairRecord {
                unrepaired,
                cost_history_from: first_iterations,
                scp_iterations: history_costs.len() - first_iterations,
                w_point: repair.w_point,
                w_ctcs: repair.w_ctcs,
            });
            outcome = second;
        }
    }
    let sol = &outcome.solution;
    let ignition = sol.ignition_point(model);
    let support_value = match goal {
        Goal::Support { direction } => Some(dot3(direction, ignition)),
        _ => None,
    };
    let total = |f: fn(&crate::optim::solution::IterationRecord) -> f64| {
        Some(sol.history.iter().map(f).sum::<f64>())
    };
    let mut stats = SolveStats {
        scp_iterations: sol.history.len(),
        wall_s: 0.0,
        linearize_s: total(|r| r.linearize_s),
        assemble_s: total(|r| r.assemble_s),
        conic_s: total(|r| r.solve_s),
        max_defect_scaled: sol.max_defect,
        landing_miss_m: None,
        final_speed_m_s: None,
        worst_path: None,
        worst_path_relative: None,
        objective: Some(sol.objective),
    };
    let Judged {
        outcome: outcome_kind,
        message,
        verification,
    } = judged;
    let mut trajectory = iterate_to_trajectory(model, &sol.iterate, mission.n_thrust());
    if let Ok((v, _)) = &verification {
        stats.landing_miss_m = Some(v.landing_miss_m);
        stats.final_speed_m_s = Some(v.final_speed_m_s);
        if let Some(w) = v.worst_path() {
            stats.worst_path = Some(w.name.clone());
            stats.worst_path_relative = Some(w.relative_violation);
        }
        trajectory.extra.insert(
            "verification".into(),
            serde_json::to_value(v).unwrap_or_default(),
        );
    }
    trajectory
        .extra
        .insert("scenario".into(), mission.scenario.name().into());
    trajectory.extra.insert(
        "cost_history".into(),
        serde_json::to_value(&history_costs).unwrap_or_default(),
    );
    if let Some(r) = &repair_record {
        trajectory
            .extra
            .insert("repair".into(), serde_json::to_value(r).unwrap_or_default());
    }
    trajectory.extra.insert(
        "objective".into(),
        serde_json::to_value(goal_name(&goal)).unwrap_or_default(),
    );
    stats.wall_s = start.elapsed().as_secs_f64();
    TaskResult {
        outcome: outcome_kind,
        ignition_point: Some(ignition),
        trajectory: if outcome_kind == Outcome::Accepted {
            Some(trajectory)
        } else {
            None
        },
        support_value,
        support_normal: sol.ray_normal,
        stats,
        message,
    }
}

/// A repair solve that ran, as the certificate records it: its costs are
/// `cost_history[cost_history_from..]`, a merit at its own prices, so the
/// history is two curves rather than one.
#[derive(Debug, Clone, serde::Serialize)]
struct RepairRecord {
    /// What the acceptance test made of the first solve.
    unrepaired: Outcome,
    cost_history_from: usize,
    scp_iterations: usize,
    w_point: f64,
    w_ctcs: f64,
}

/// What the acceptance test of spec 5.3 makes of a solve.
struct Judged {
    outcome: Outcome,
    message: Option<String>,
    verification: Result<(Verification, Vec<Sample>), VerifyError>,
}

/// The SCP's status, then the re-integration: defect, landing, path
/// constraints.
fn judge<M: Model>(model: &M, mission: &Mission, outcome: &ScpOutcome) -> Judged {
    let sol = &outcome.solution;
    let status_outcome = match &outcome.status {
        ScpStatus::Converged => None,
        ScpStatus::IterationLimit => {
            Some((Outcome::NotConverged, "SCP iteration limit".to_string()))
        }
        ScpStatus::SolverFailure(m) => Some((Outcome::NumericalFailure, m.clone())),
        ScpStatus::NonFinite(m) => Some((Outcome::NumericalFailure, m.clone())),
        // Stopped with dynamics defects left: dynamically infeasible.
        ScpStatus::Infeasible(m) => Some((Outcome::DefectTooLarge, m.clone())),
    };
    let verification = verify_default(model, &sol.iterate, mission.acceptance.verify_rtol);
    let (outcome, message) = match (&status_outcome, &verification) {
        (Some((o, m)), _) => (*o, Some(m.clone())),
        (None, Err(e)) => (Outcome::NumericalFailure, Some(e.to_string())),
        (None, Ok((v, _))) => {
            if sol.max_defect > mission.acceptance.max_defect_scaled {
                (
                    Outcome::DefectTooLarge,
                    Some(format!(
                        "largest scaled defect {:.3e} > {:.1e}",
                        sol.max_defect, mission.acceptance.max_defect_scaled
                    )),
                )
            } else if v.landing_miss_m > mission.acceptance.landing_tolerance_m {
                (
                    Outcome::LandingMiss,
                    Some(format!(
                        "re-integrated landing {:.2} m from the pad > {} m",
                        v.landing_miss_m, mission.acceptance.landing_tolerance_m
                    )),
                )
            } else if let Some(w) = v
                .worst_path()
                .filter(|w| w.relative_violation > mission.acceptance.max_path_violation)
            {
                (
                    Outcome::PathViolation,
                    Some(format!(
                        "re-integrated {}",
                        w.beyond(mission.acceptance.max_path_violation)
                    )),
                )
            } else {
                (Outcome::Accepted, None)
            }
        }
    };
    Judged {
        outcome,
        message,
        verification,
    }
}

/// The settings of a repair solve, where one is due: an expansion that
/// ended with a defect left or a path constraint beyond its acceptance
/// limit found a trajectory that pays the L1 penalties instead of meeting
/// the constraints. An exact penalty is exact only above the multipliers,
/// so the repair starts from where the solve ended with the path
/// constraints priced `reach_repair_factor` times higher and the ray's
/// point slack that much cheaper: the point moves off its ray rather than
/// break the dynamics (BENCHMARKS.md).
fn repair_settings(settings: &ScpSettings, goal: &Goal, outcome: Outcome) -> Option<ScpSettings> {
    let f = settings.reach_repair_factor;
    let due = matches!(outcome, Outcome::DefectTooLarge | Outcome::PathViolation);
    (due && f > 1.0 && !matches!(goal, Goal::Objective(_))).then(|| ScpSettings {
        w_ctcs: settings.w_ctcs * f,
        w_point: settings.w_point / f,
        ..settings.clone()
    })
}

fn goal_name(goal: &Goal) -> String {
    match goal {
        Goal::Objective(o) => format!("{o:?}"),
        Goal::Ray { .. } => "ray".into(),
        Goal::Support { .. } => "support".into(),
    }
}

fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Normalizes a direction (tasks from the wire may carry rounding).
fn unit(d: [f64; 3]) -> Option<[f64; 3]> {
    let n = dot3(d, d).sqrt();
    (n > 0.0 && n.is_finite()).then(|| d.map(|v| v / n))
}
