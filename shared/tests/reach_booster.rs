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
    use ignition_shared::wire::{ExpansionTask, TaskSpec};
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
        let task = ExpansionTask {
            spec: TaskSpec::Ray {
                origin: case.origin,
                direction: case.direction,
            },
            warm_start: Some(case.warm_start),
            warm_point: Some(0),
        };
        let unrepaired = execute_task(&without, &task);
        assert_eq!(
            Some(unrepaired.outcome),
            case.unrepaired,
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
            serde_json::to_value(case.unrepaired).expect("outcome"),
            "{name}"
        );
        let factor = mission.settings.reach_repair_factor;
        assert_eq!(record["w_point"], mission.settings.w_point / factor);
        assert_eq!(record["w_ctcs"], mission.settings.w_ctcs * factor);
    }
    // A task that needs no repair says so by having no record.
    let initial = execute_task(
        &mission,
        &ExpansionTask {
            spec: TaskSpec::Initial {
                objective: Objective::MinFuel,
            },
            warm_start: None,
            warm_point: None,
        },
    );
    let certificate = initial.trajectory.expect("initial certificate");
    assert!(!certificate.extra.contains_key("repair"));
}

/// The progress tests stop only a feasible ray. On this ray (from a
/// seed-3 dual-sampler run) accepted steps predict less progress than
/// the tests ask for while a defect above `feasibility_tol` is left: a stop
/// there would end `Infeasible` and in a repair solve. The solve goes on,
/// closes the defect and converges, and the point is certified without a
/// repair.
#[test]
fn the_progress_test_stops_only_a_feasible_ray() {
    use ignition_shared::optim::{solve, Goal, ScpStatus};
    use ignition_shared::reach::execute::{execute_task, task_settings};
    use ignition_shared::wire::{ExpansionTask, TaskSpec};
    let scenario = Scenario::bundled("kerbin-rtls").expect("bundled reference scenario");
    let mission = Mission::new(&scenario).expect("valid scenario");
    let Vehicle::Booster(booster) = &mission.vehicle else {
        panic!("booster scenario")
    };
    let case = ray_case("progress");
    let spec = TaskSpec::Ray {
        origin: case.origin,
        direction: case.direction,
    };
    let settings = task_settings(&mission, &spec);
    let norm = case.direction.iter().map(|v| v * v).sum::<f64>().sqrt();
    let goal = Goal::Ray {
        origin: case.origin,
        direction: case.direction.map(|v| v / norm),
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
    // Where the progress test alone would have stopped the solve.
    let mut so_far = 0.0;
    let mut stopped_infeasible = Vec::new();
    for r in records.iter().filter(|r| r.accepted) {
        so_far += r.actual.max(0.0);
        let predicted_m = r.predicted * settings.reach_scale_m;
        let threshold = settings
            .reach_tol_progress_m
            .max(settings.reach_tol_progress_relative * so_far * settings.reach_scale_m);
        if predicted_m <= threshold && r.max_defect > settings.feasibility_tol {
            stopped_infeasible.push((r.iteration, r.max_defect));
        }
    }
    assert!(
        !stopped_infeasible.is_empty(),
        "no step had little progress left with a defect: the case does not test the rule"
    );
    assert_eq!(out.status, ScpStatus::Converged, "{stopped_infeasible:?}");
    assert!(out.solution.max_defect <= settings.feasibility_tol);
    let last = records.last().expect("iterations");
    assert!(
        last.iteration > stopped_infeasible[0].0,
        "went on after iteration {}",
        stopped_infeasible[0].0
    );
    let task = ExpansionTask {
        spec,
        warm_start: Some(case.warm_start),
        warm_point: Some(0),
    };
    let result = execute_task(&mission, &task);
    assert_eq!(result.outcome, Outcome::Accepted, "{:?}", result.message);
    let certificate = result.trajectory.expect("certificate");
    assert!(
        certificate.extra.get("repair").is_none(),
        "certified without a repair solve"
    );
}
