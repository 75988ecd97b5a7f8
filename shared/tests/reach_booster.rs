//! Reachability on the reference booster: a short run grows a hull of
//! positive volume, and every vertex's stored certificate, read back through
//! the trajectory file format and re-integrated from the initial state with
//! the adaptive integrator, lands within 20 m of the pad and ignites at the
//! vertex.

use ignition_shared::integrate::dopri::Tolerance;
use ignition_shared::integrate::simulate::{simulate, ControlHistory};
use ignition_shared::mission::{Mission, Vehicle};
use ignition_shared::model::Model;
use ignition_shared::optim::solution::trajectory_to_iterate;
use ignition_shared::reach::engine::{run_reach, ReachConfig};
use ignition_shared::reach::sampler::SamplerKind;
use ignition_shared::scenario::Scenario;
use ignition_shared::trajectory::Trajectory;
use ignition_shared::wire::{Objective, Outcome};

const SUBPROBLEMS: usize = 30;

#[test]
fn booster_short_run_grows_a_certified_hull() {
    let scenario = Scenario::bundled("kerbin-rtls").expect("bundled reference scenario");
    let mission = Mission::new(&scenario).expect("valid scenario");
    let Vehicle::Booster(booster) = &mission.vehicle else {
        panic!("booster scenario")
    };
    let config = ReachConfig {
        iterations: SUBPROBLEMS,
        sampler: SamplerKind::Facet,
        seed: 1,
        threads: 2,
        objective: Objective::MinFuel,
        lookahead: None,
        target_gap: None,
    };
    let run = run_reach(&mission, &config, &mut |_, _| {}).expect("reach run");
    let counts = run.outcome_counts();
    let volume = run.hull().volume();
    println!("booster hull after {SUBPROBLEMS} subproblems: volume {volume:.4e} m^3, {} vertices; outcomes {counts:?}", run.hull().vertex_ids().len());
    assert_eq!(run.records.len(), SUBPROBLEMS + 1);
    assert_eq!(run.records[0].outcome, Outcome::Accepted, "initial solve");
    assert!(volume > 0.0, "hull volume {volume}");
    assert_eq!(run.hull().points().len(), run.certificates.len());

    let mut worst_miss: f64 = 0.0;
    for id in run.hull().vertex_ids() {
        let vertex = run.hull().points()[id];
        // Through the file format, as a user re-checking a vertex would.
        let text = serde_json::to_string(run.hull_certificate(id).expect("certificate"))
            .expect("serialize");
        let file: Trajectory = serde_json::from_str(&text).expect("parse");
        assert_eq!(
            file.ignition_point, vertex,
            "vertex {id}: certificate's ignition point"
        );
        let it = trajectory_to_iterate(&file);
        let controls = ControlHistory {
            u: it.u.clone(),
            tau_a: it.dilation[0],
            tau_p: it.dilation[1],
        };
        let tol = Tolerance {
            rtol: 1e-10,
            atol: 1e-10,
            max_steps: 1_000_000,
        };
        let samples = simulate(
            booster.as_ref(),
            &booster.initial_state(),
            &controls,
            10,
            tol,
        )
        .expect("re-integration");
        let last = &samples.last().expect("samples").x;
        let miss = (last[1].powi(2) + last[2].powi(2) + last[3].powi(2)).sqrt();
        worst_miss = worst_miss.max(miss);
        assert!(
            miss <= 20.0,
            "vertex {id}: re-integrated landing {miss} m from the pad"
        );
        // The re-integrated state at ignition (tau = 1/2) is the vertex.
        let ignition = samples
            .iter()
            .find(|s| (s.tau - 0.5).abs() < 1e-12)
            .expect("a sample at tau = 1/2");
        let off = (0..3)
            .map(|a| (ignition.x[1 + a] - vertex[a]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            off <= 20.0,
            "vertex {id}: re-integrated ignition {off} m from the vertex"
        );
    }
    println!("worst re-integrated landing miss over the vertices: {worst_miss:.3} m");
}

/// A ray task recorded from a dual-sampler run on the reference scenario
/// (`tests/data/repair/ray-NAME.json`): the ray, the certificate it was
/// warm-started from and, for the repair cases, how it ended without the
/// repair solve.
#[derive(serde::Deserialize)]
struct RayCase {
    origin: [f64; 3],
    direction: [f64; 3],
    #[serde(default)]
    unrepaired: Option<Outcome>,
    warm_start: Trajectory,
}

impl RayCase {
    /// The ray task, warm-started from the case's certificate.
    fn into_task(self) -> ignition_shared::wire::ExpansionTask {
        ignition_shared::wire::ExpansionTask {
            spec: ignition_shared::wire::TaskSpec::Ray {
                origin: self.origin,
                direction: self.direction,
            },
            warm_start: Some(self.warm_start),
            warm_point: Some(0),
        }
    }
}

fn ray_case(name: &str) -> RayCase {
    let path = format!(
        "{}/tests/data/repair/ray-{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(&path).expect("case file")).expect("case parses")
}

/// Two ray tasks of a dual-sampler run on the reference scenario (seed 3)
/// that ended infeasible: one with a position defect into the ignition
/// node, one with q-alpha beyond the acceptance limit in the re-integrated
/// flight. Without the repair solve they are rejected as they were in that
/// run; with it each ends with a certified point: accepted by the same
/// re-integration, its defect within the acceptance threshold and its
/// landing within the pad tolerance.
#[test]
fn a_ray_that_ends_infeasible_is_repaired_and_certified() {
    use ignition_shared::reach::execute::execute_task;
    let scenario = Scenario::bundled("kerbin-rtls").expect("bundled reference scenario");
    let mission = Mission::new(&scenario).expect("valid scenario");
    assert!(
        mission.settings.reach_repair_factor > 1.0,
        "the repair is on by default"
    );
    let mut without = mission.clone();
    without.settings.reach_repair_factor = 1.0;
    for name in ["defect", "path"] {
        let case = ray_case(name);
        let expected = case.unrepaired;
        let task = case.into_task();
        let unrepaired = execute_task(&without, &task);
        assert_eq!(
            Some(unrepaired.outcome),
            expected,
            "{name}: {:?}",
            unrepaired.message
        );
        let repaired = execute_task(&mission, &task);
        assert_eq!(
            repaired.outcome,
            Outcome::Accepted,
            "{name}: {:?}",
            repaired.message
        );
        let stats = &repaired.stats;
        assert!(
            stats.scp_iterations > unrepaired.stats.scp_iterations,
            "{name}: a second solve ran"
        );
        assert!(
            stats.max_defect_scaled <= mission.acceptance.max_defect_scaled,
            "{name}"
        );
        let miss = stats.landing_miss_m.expect("re-integrated");
        assert!(
            miss <= mission.acceptance.landing_tolerance_m,
            "{name}: {miss} m"
        );
        let worst = stats.worst_path_relative.unwrap_or(0.0);
        assert!(
            worst <= mission.acceptance.max_path_violation,
            "{name}: {worst}"
        );
        let certificate = repaired
            .trajectory
            .as_ref()
            .expect("the certificate is sent");
        // The certificate says which of its costs the repair solve made.
        let record = &certificate.extra["repair"];
        let costs = certificate.extra["cost_history"]
            .as_array()
            .expect("cost history")
            .len();
        let from = record["cost_history_from"].as_u64().expect("from") as usize;
        let repair_iterations = record["scp_iterations"].as_u64().expect("count") as usize;
        assert_eq!(from, unrepaired.stats.scp_iterations, "{name}");
        assert_eq!(from + repair_iterations, costs, "{name}");
        assert_eq!(costs, stats.scp_iterations, "{name}");
        assert_eq!(
            record["unrepaired"],
            serde_json::to_value(expected).expect("outcome"),
            "{name}"
        );
        let factor = mission.settings.reach_repair_factor;
        assert_eq!(record["w_point"], mission.settings.w_point / factor);
        assert_eq!(record["w_ctcs"], mission.settings.w_ctcs * factor);
    }
    // A task that needs no repair says so by having no record.
    let certificate = min_fuel_certificate(&mission);
    assert!(!certificate.extra.contains_key("repair"));
}

/// The certificate of the mission's initial (min-fuel) task.
fn min_fuel_certificate(mission: &Mission) -> Trajectory {
    use ignition_shared::reach::execute::execute_task;
    use ignition_shared::wire::{ExpansionTask, TaskSpec};
    let initial = execute_task(
        mission,
        &ExpansionTask {
            spec: TaskSpec::Initial {
                objective: Objective::MinFuel,
            },
            warm_start: None,
            warm_point: None,
        },
    );
    initial.trajectory.expect("initial certificate")
}

/// A ray case solved with the mission's task settings: the settings, the
/// unit direction, every iteration's record and the outcome.
fn solve_ray_case(
    mission: &Mission,
    case: &RayCase,
) -> (
    ignition_shared::optim::ScpSettings,
    [f64; 3],
    Vec<ignition_shared::optim::solution::IterationRecord>,
    ignition_shared::optim::ScpOutcome,
) {
    use ignition_shared::optim::{solve, Goal};
    use ignition_shared::reach::execute::task_settings;
    use ignition_shared::wire::TaskSpec;
    let Vehicle::Booster(booster) = &mission.vehicle else {
        panic!("booster scenario")
    };
    let spec = TaskSpec::Ray {
        origin: case.origin,
        direction: case.direction,
    };
    let settings = task_settings(mission, &spec);
    let norm = case.direction.iter().map(|v| v * v).sum::<f64>().sqrt();
    let direction = case.direction.map(|v| v / norm);
    let goal = Goal::Ray {
        origin: case.origin,
        direction,
    };
    let mut records = Vec::new();
    let out = solve(
        &**booster,
        &goal,
        trajectory_to_iterate(&case.warm_start),
        &settings,
        &mut |r| records.push(r.clone()),
    )
    .expect("solve runs");
    (settings, direction, records, out)
}

/// One iteration as the progress test sees it, recomputed from the
/// records: how far the step moved the point along the ray (the
/// objective's decrease from the reference, whose objective is the last
/// accepted candidate's or the warm start's), the test's threshold (1 m, or
/// 5% of the progress so far: the accepted steps' merit decrease, or the
/// candidate's distance along the ray when larger) and the merit decrease
/// the model predicted, all in metres.
struct ProgressView {
    iteration: usize,
    accepted: bool,
    moved_m: f64,
    threshold_m: f64,
    predicted_m: f64,
    max_defect: f64,
}

fn progress_views(
    case: &RayCase,
    direction: [f64; 3],
    settings: &ignition_shared::optim::ScpSettings,
    records: &[ignition_shared::optim::solution::IterationRecord],
) -> Vec<ProgressView> {
    let scale = settings.reach_scale_m;
    let p = case.warm_start.ignition_point;
    let along: f64 = (0..3).map(|a| direction[a] * (p[a] - case.origin[a])).sum();
    let mut reference_objective = -along / scale;
    let mut merit_so_far = 0.0;
    let mut views = Vec::new();
    for r in records {
        let this_merit = merit_so_far + if r.accepted { r.actual.max(0.0) } else { 0.0 };
        let so_far_m = (this_merit * scale).max(-r.objective * scale);
        views.push(ProgressView {
            iteration: r.iteration,
            accepted: r.accepted,
            moved_m: (reference_objective - r.objective) * scale,
            threshold_m: settings
                .reach_tol_progress_m
                .max(settings.reach_tol_progress_relative * so_far_m),
            predicted_m: r.predicted * scale,
            max_defect: r.max_defect,
        });
        if r.accepted {
            merit_so_far = this_merit;
            reference_objective = r.objective;
        }
    }
    views
}

/// The progress tests stop only a feasible ray. On this ray (from a
/// seed-3 dual-sampler run) accepted steps move the point less than the
/// tests ask for while a defect above `feasibility_tol` is left: a stop
/// there would end `Infeasible` and in a repair solve. The solve goes on,
/// closes the defect and converges, and the point is certified without a
/// repair.
#[test]
fn the_progress_test_stops_only_a_feasible_ray() {
    use ignition_shared::optim::ScpStatus;
    use ignition_shared::reach::execute::execute_task;
    let scenario = Scenario::bundled("kerbin-rtls").expect("bundled reference scenario");
    let mission = Mission::new(&scenario).expect("valid scenario");
    let case = ray_case("progress");
    let (settings, direction, records, out) = solve_ray_case(&mission, &case);
    // Where the progress test alone would have stopped the solve.
    let stopped_infeasible: Vec<(usize, f64)> =
        progress_views(&case, direction, &settings, &records)
            .iter()
            .filter(|v| {
                v.accepted && v.moved_m <= v.threshold_m && v.max_defect > settings.feasibility_tol
            })
            .map(|v| (v.iteration, v.max_defect))
            .collect();
    assert!(
        !stopped_infeasible.is_empty(),
        "no step moved little with a defect left: the case does not test the rule"
    );
    assert_eq!(out.status, ScpStatus::Converged, "{stopped_infeasible:?}");
    assert!(out.solution.max_defect <= settings.feasibility_tol);
    let last = records.last().expect("iterations");
    assert!(
        last.iteration > stopped_infeasible[0].0,
        "went on after iteration {}",
        stopped_infeasible[0].0
    );
    let task = case.into_task();
    let result = execute_task(&mission, &task);
    assert_eq!(result.outcome, Outcome::Accepted, "{:?}", result.message);
    let certificate = result.trajectory.expect("certificate");
    assert!(
        certificate.extra.get("repair").is_none(),
        "certified without a repair solve"
    );
}

/// A ray stops when its point stops moving, not when the merit's predicted
/// decrease is small. Rays from the min-fuel certificate's ignition point
/// along the six axes, and one ray of a seed-3 dual-sampler run: each solve
/// ends where the progress test, recomputed from its records, says (a step
/// that moves the point less than the threshold, or the step test), and at
/// least one of them stops there while the model still predicts a larger
/// merit decrease (from closing small penalized defects and CTCS values)
/// than the threshold: the old test, which read that prediction, would
/// have gone on. Every point is certified by the task's re-integration.
#[test]
fn a_ray_stops_when_its_point_stops_moving() {
    use ignition_shared::optim::ScpStatus;
    use ignition_shared::reach::execute::execute_task;
    let scenario = Scenario::bundled("kerbin-rtls").expect("bundled reference scenario");
    let mission = Mission::new(&scenario).expect("valid scenario");
    let p1 = min_fuel_certificate(&mission);
    let mut cases = vec![("progress".to_string(), ray_case("progress"))];
    for a in 0..3 {
        for sign in [1.0, -1.0] {
            let mut direction = [0.0; 3];
            direction[a] = sign;
            cases.push((
                format!("axis {a} {sign:+}"),
                RayCase {
                    origin: p1.ignition_point,
                    direction,
                    unrepaired: None,
                    warm_start: p1.clone(),
                },
            ));
        }
    }
    let mut stopped_with_merit_predicted = Vec::new();
    for (name, case) in cases {
        let (settings, direction, records, out) = solve_ray_case(&mission, &case);
        let views = progress_views(&case, direction, &settings, &records);
        let last = views.last().expect("iterations");
        let step = records.last().expect("iterations").step;
        println!(
            "{name}: {:?} after {} iterations, last step moved {:.3} m (threshold {:.3} m), merit predicted {:.3} m",
            out.status,
            records.len(),
            last.moved_m,
            last.threshold_m,
            last.predicted_m
        );
        if out.status != ScpStatus::Converged {
            continue;
        }
        assert!(
            out.solution.max_defect <= settings.feasibility_tol,
            "{name}"
        );
        assert!(
            last.moved_m <= last.threshold_m || step <= settings.tol,
            "{name}: the last step moved {} m, threshold {} m",
            last.moved_m,
            last.threshold_m
        );
        if last.moved_m <= last.threshold_m && last.predicted_m > last.threshold_m {
            stopped_with_merit_predicted.push(name.clone());
        }
        let task = case.into_task();
        let result = execute_task(&mission, &task);
        assert_eq!(
            result.outcome,
            Outcome::Accepted,
            "{name}: {:?}",
            result.message
        );
    }
    assert!(
        !stopped_with_merit_predicted.is_empty(),
        "no ray stopped while the merit still predicted more than the threshold: the cases do not test the rule"
    );
}
