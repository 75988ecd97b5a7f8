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
