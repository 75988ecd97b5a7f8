#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! Reachability on the convex case: the 3-DoF lander with fixed phase
//! durations, whose reachable ignition set is computed independently here
//! from support-function SOCPs (lossless convexification, Clarabel).

use ignition_shared::lander::lcvx::SupportProblem;
use ignition_shared::mission::{Mission, Vehicle};
use ignition_shared::reach::engine::{run_reach, ReachConfig};
use ignition_shared::reach::hull::Hull;
use ignition_shared::reach::sampler::SamplerKind;
use ignition_shared::scenario::Scenario;
use ignition_shared::wire::{Objective, Outcome};

/// Directions on the sphere by the Fibonacci lattice (deterministic, even).
fn fibonacci_directions(n: usize) -> Vec<[f64; 3]> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            [r * phi.cos(), r * phi.sin(), z]
        })
        .collect()
}

/// Number of expansion subproblems the SCP hull gets.
const SUBPROBLEMS: usize = 600;
/// Directions of the independent exact support solves.
const EXACT_DIRECTIONS: usize = 3000;

fn centroid(points: &[[f64; 3]]) -> [f64; 3] {
    let k = points.len() as f64;
    points.iter().fold([0.0; 3], |c, p| {
        [c[0] + p[0] / k, c[1] + p[1] / k, c[2] + p[2] / k]
    })
}

/// Volume of `{x : d . x <= h for every (d, h)}` about the interior point
/// `c`, by polar duality: the polytope's vertices are `c + n / b` for the
/// facets `n . y <= b` of the hull of the polar points `d / (h - d . c)`.
fn halfspace_volume(halfspaces: &[([f64; 3], f64)], c: [f64; 3]) -> f64 {
    let mut dual = Hull::new();
    for (d, h) in halfspaces {
        let t = h - (d[0] * c[0] + d[1] * c[1] + d[2] * c[2]);
        assert!(t > 0.0, "interior point outside a support halfspace");
        dual.insert([d[0] / t, d[1] / t, d[2] / t])
            .expect("finite polar point");
    }
    let mut outer = Hull::new();
    for f in dual.facets() {
        assert!(f.offset > 0.0, "directions do not surround the set");
        let n = f.normal;
        outer
            .insert([
                c[0] + n[0] / f.offset,
                c[1] + n[1] / f.offset,
                c[2] + n[2] / f.offset,
            ])
            .expect("finite vertex");
    }
    outer.volume()
}

#[test]
fn lander_hull_converges_to_the_exact_reachable_set() {
    // The exact set below enforces the thrust floor at the grid points, as
    // lossless convexification does; the SCP gets the same problem (no
    // inter-sample CTCS floor), so the two sets are the same set.
    let Scenario::Lander(mut lander_scenario) =
        Scenario::bundled("lander-3dof").expect("bundled lander")
    else {
        panic!("lander scenario")
    };
    lander_scenario.thrust_min_ctcs_scale = 0.0;
    let scenario = Scenario::Lander(lander_scenario);
    let mission = Mission::new(&scenario).expect("valid scenario");
    let Vehicle::Lander(lander) = &mission.vehicle else {
        panic!("lander scenario")
    };
    // Exact set, independently: support values on EXACT_DIRECTIONS
    // directions at the SCP's resolution (20 intervals per phase = 41
    // nodes). The hull of the support points is an inner estimate, the
    // intersection of the support halfspaces an outer one: the exact volume
    // lies between them.
    let mut exact = SupportProblem::new(lander.params(), 20).expect("support problem");
    let dirs = fibonacci_directions(EXACT_DIRECTIONS);
    let mut supports = Vec::new();
    let mut inner = Hull::new();
    for d in &dirs {
        let s = exact.solve(*d).expect("support solve");
        supports.push((*d, s.support_m));
        inner.insert(s.point_m).expect("finite point");
    }
    let inner_volume = inner.volume();
    let outer_volume = halfspace_volume(&supports, centroid(&inner.vertices()));
    assert!(inner_volume > 0.0 && outer_volume >= inner_volume);

    let config = ReachConfig {
        iterations: SUBPROBLEMS,
        sampler: SamplerKind::Facet,
        seed: 7,
        threads: 2,
        objective: Objective::MinFuel,
        lookahead: None,
        target_gap: None,
    };
    let run = run_reach(&mission, &config, &mut |_, _| {}).expect("reach run");
    let volume = run.hull().volume();
    let counts = run.outcome_counts();
    println!(
        "exact set ({EXACT_DIRECTIONS} directions): inner {inner_volume:.6e} m^3, outer {outer_volume:.6e} m^3; \
         SCP hull after {SUBPROBLEMS} subproblems {volume:.6e} m^3 ({:.2}% of the outer, {:.2}% of the inner); outcomes {counts:?}",
        100.0 * volume / outer_volume,
        100.0 * volume / inner_volume
    );
    // Every vertex is inside the exact set: d . v <= h(d) for all directions,
    // to a tolerance of the discretization difference (0.5 m).
    for v in run.hull().vertices() {
        for (d, h) in &supports {
            let dv = d[0] * v[0] + d[1] * v[1] + d[2] * v[2];
            assert!(
                dv <= h + 0.5,
                "vertex {v:?} exceeds support {h} in direction {d:?} by {}",
                dv - h
            );
        }
    }
    // Within 2% of the exact volume: at least 98% of the outer estimate
    // (which bounds the exact volume from above), and no more than the outer
    // estimate plus the vertex tolerance's share.
    assert!(
        volume >= 0.98 * outer_volume && volume <= 1.005 * outer_volume,
        "hull volume {volume:e} vs exact between {inner_volume:e} and {outer_volume:e}"
    );
    assert!(counts[Outcome::Accepted.as_str()] > SUBPROBLEMS / 2);
}

/// The engine plans task `i` after merging result `i - lookahead`, so the
/// thread count and the threads' timing change nothing: one thread and
/// three give the same tasks, points and volume history, bit for bit.
#[test]
fn a_run_is_the_same_on_one_thread_and_three_at_one_lookahead() {
    let mission = Mission::new(&Scenario::bundled("lander-3dof").expect("bundled lander"))
        .expect("valid scenario");
    let run_on = |threads: usize| {
        let config = ReachConfig {
            iterations: 24,
            sampler: SamplerKind::Facet,
            seed: 3,
            threads,
            objective: Objective::MinFuel,
            lookahead: Some(5),
            target_gap: None,
        };
        run_reach(&mission, &config, &mut |_, _| {}).expect("reach run")
    };
    let (one, three) = (run_on(1), run_on(3));
    assert_eq!(one.records.len(), 25);
    let facts = |run: &ignition_shared::reach::engine::ReachRun| {
        run.records
            .iter()
            .map(|r| {
                (
                    r.outcome,
                    r.point,
                    r.direction,
                    r.origin_point,
                    r.scp_iterations,
                )
            })
            .collect::<Vec<_>>()
    };
    let (a, b) = (facts(&one), facts(&three));
    if let Some(k) = (0..a.len()).find(|&k| a[k] != b[k]) {
        panic!("record {k} differs: {:?} against {:?}", a[k], b[k]);
    }
    let volumes = |run: &ignition_shared::reach::engine::ReachRun| {
        run.volume_history
            .iter()
            .map(|v| v.volume_m3.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(volumes(&one), volumes(&three));
    assert!(one.hull().volume() > 0.0);
}

/// A ray subproblem's multipliers give the supporting plane of the set at
/// the point it reached: on the convex lander, the exact support in that
/// normal (an LCvx solve, computed independently) equals `n · r` there, and
/// the plane with the multiplier term's sign flipped does not.
#[test]
fn a_ray_subproblems_multipliers_give_the_sets_supporting_plane() {
    use ignition_shared::reach::execute::execute_task;
    use ignition_shared::wire::{ExpansionTask, TaskSpec};
    let Scenario::Lander(mut lander_scenario) =
        Scenario::bundled("lander-3dof").expect("bundled lander")
    else {
        panic!("lander scenario")
    };
    lander_scenario.thrust_min_ctcs_scale = 0.0;
    let mission = Mission::new(&Scenario::Lander(lander_scenario)).expect("valid scenario");
    let Vehicle::Lander(lander) = &mission.vehicle else {
        panic!("lander scenario")
    };
    let mut exact = SupportProblem::new(lander.params(), 20).expect("support problem");
    let initial = execute_task(&mission, &ExpansionTask::initial(Objective::MinFuel));
    assert_eq!(initial.outcome, Outcome::Accepted);
    let origin = initial.ignition_point.expect("a point");
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let mut checked = 0;
    let mut flipped_worst = 0.0f64;
    for d in fibonacci_directions(12) {
        let result = execute_task(
            &mission,
            &ExpansionTask {
                spec: TaskSpec::Ray {
                    origin,
                    direction: d,
                },
                warm_start: initial.trajectory.clone(),
                warm_point: Some(0),
            },
        );
        if result.outcome != Outcome::Accepted {
            continue;
        }
        let p = result.ignition_point.expect("a point");
        let n = result
            .support_normal
            .expect("a ray result carries its normal");
        assert!(
            (dot(n, n) - 1.0).abs() < 1e-12 && dot(n, d) > 0.0,
            "{n:?} for {d:?}"
        );
        let h = exact.solve(n).expect("support solve").support_m;
        let gap = h - dot(n, p);
        // The SCP stops within `reach_tol_progress_m` of its maximum; the
        // exact problem has the same grid.
        assert!(
            gap.abs() <= 0.5,
            "direction {d:?}: exact support {h} against n . r = {} (gap {gap} m)",
            dot(n, p)
        );
        // The other sign of the multiplier term.
        let off: [f64; 3] = std::array::from_fn(|a| n[a] - dot(n, d) * d[a]);
        let flip: [f64; 3] = std::array::from_fn(|a| dot(n, d) * d[a] - off[a]);
        let len = dot(flip, flip).sqrt();
        let flip = flip.map(|v| v / len);
        let flip_gap = exact.solve(flip).expect("support solve").support_m - dot(flip, p);
        flipped_worst = flipped_worst.max(flip_gap);
        println!("ray {d:.3?}: gap {gap:.3} m, flipped {flip_gap:.1} m");
        checked += 1;
    }
    assert!(checked >= 8, "only {checked} of 12 rays were accepted");
    assert!(
        flipped_worst > 20.0,
        "the flipped normal is as good: {flipped_worst} m"
    );
}
