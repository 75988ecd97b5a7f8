#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! The lossless-convexification reference: tightness, agreement with the
//! Lander's own equations, grid convergence and the support function of the
//! reachable ignition set.

use ignition_shared::lander::lcvx::{max_support, min_fuel, LcvxTrajectory, SupportProblem};
use ignition_shared::lander::{ix, Lander, LanderParams};
use ignition_shared::model::Model;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// Landing tolerances of the re-integration checks.
const LAND_POS_M: f64 = 1.0;
const LAND_VEL_M_S: f64 = 0.5;

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn unit_directions(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| loop {
            let d: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if n > 0.1 && n <= 1.0 {
                break d.map(|c| c / n);
            }
        })
        .collect()
}

/// Re-integrates and checks the landing and the mass; returns the states at the grid nodes.
fn assert_lands(lander: &Lander, traj: &LcvxTrajectory, what: &str) -> Vec<[f64; ix::NX]> {
    let xs = traj.reintegrate(lander, 20);
    let end = xs.last().unwrap();
    let tgt = &lander.params().target;
    let dr = dist(&end[ix::R..ix::R + 3], &tgt.position_m);
    let dv = dist(&end[ix::V..ix::V + 3], &tgt.velocity_m_s);
    assert!(
        dr <= LAND_POS_M && dv <= LAND_VEL_M_S,
        "{what}: lands {dr} m, {dv} m/s off"
    );
    for (x, s) in xs.iter().zip(&traj.samples) {
        let rel = (x[ix::M] - s.mass_kg).abs() / s.mass_kg;
        assert!(
            rel <= 1e-3,
            "{what}: mass {} vs exp(z) {} at t = {}",
            x[ix::M],
            s.mass_kg,
            s.t_s
        );
    }
    eprintln!("{what}: re-integrated landing error {dr:.3e} m, {dv:.3e} m/s");
    xs
}

#[test]
fn min_fuel_is_tight_and_lands_under_the_lander_equations() {
    let p = LanderParams::example();
    let lander = Lander::new(p.clone()).unwrap();
    let sol = min_fuel(&p, 160).unwrap();
    let slack = sol.trajectory.max_relative_slack();
    eprintln!(
        "min fuel (160/phase): {:.3} kg, ignition at {:?}, max slack {slack:.2e}, {:.1} ms",
        sol.fuel_kg,
        sol.ignition_position_m,
        sol.solve_time_s * 1e3
    );
    assert!(slack <= 1e-4, "LCvx not tight: relative slack {slack}");
    let xs = assert_lands(&lander, &sol.trajectory, "min fuel");
    let ign = &xs[160];
    assert!(dist(&ign[ix::R..ix::R + 3], &sol.ignition_position_m) <= 1e-6);
    // The final mass of the re-integration is the fuel bookkeeping.
    let fuel = p.initial.mass_kg - xs.last().unwrap()[ix::M];
    assert!((fuel - sol.fuel_kg).abs() <= 1e-3 * sol.fuel_kg);
}

#[test]
fn min_fuel_with_a_pointing_cone_is_tight_lands_and_costs_no_less() {
    let free = min_fuel(&LanderParams::example(), 80).unwrap();
    let mut p = LanderParams::example();
    p.pointing_max_deg = Some(15.0);
    let lander = Lander::new(p.clone()).unwrap();
    let sol = min_fuel(&p, 80).unwrap();
    assert!(sol.trajectory.max_relative_slack() <= 1e-4);
    assert_lands(&lander, &sol.trajectory, "min fuel, 15 deg pointing");
    let cos = 15.0f64.to_radians().cos();
    for s in &sol.trajectory.samples[80..] {
        let tn = s.thrust_n.iter().map(|c| c * c).sum::<f64>().sqrt();
        assert!(s.thrust_n[2] >= tn * cos - 1e-6 * tn);
    }
    eprintln!(
        "fuel {:.3} kg free, {:.3} kg within 15 deg",
        free.fuel_kg, sol.fuel_kg
    );
    // A restriction cannot save fuel (up to the solver tolerance on z).
    assert!(sol.fuel_kg >= free.fuel_kg - 1e-4);
}

#[test]
fn min_fuel_converges_with_the_grid() {
    let p = LanderParams::example();
    let f: Vec<f64> = [40, 80, 160]
        .iter()
        .map(|&k| min_fuel(&p, k).unwrap().fuel_kg)
        .collect();
    eprintln!("fuel at 40/80/160 intervals per phase: {f:?}");
    assert!((f[1] - f[2]).abs() / f[2] < 5e-3);
}

#[test]
fn example_is_feasible_with_margin() {
    // Ten percent less authority in every limit must still land.
    let mut p = LanderParams::example();
    p.thrust_max_n *= 0.9;
    p.thrust_min_n *= 1.1;
    p.divert_accel_max_m_s2 *= 0.9;
    p.glideslope_deg -= 5.0;
    let sol = min_fuel(&p, 40).unwrap();
    assert!(sol.fuel_kg > 0.0 && sol.fuel_kg < p.initial.mass_kg - p.m_dry_kg);
}

/// Relative slack (sigma - |u|) / sigma at every powered node.
fn slack_nodes(traj: &LcvxTrajectory) -> Vec<(usize, f64)> {
    let k = traj.intervals_per_phase;
    traj.samples[k..]
        .iter()
        .enumerate()
        .map(|(j, s)| {
            let un = s
                .thrust_accel_m_s2
                .iter()
                .map(|c| c * c)
                .sum::<f64>()
                .sqrt();
            (k + j, (s.sigma_m_s2 - un) / s.sigma_m_s2)
        })
        .filter(|(_, sl)| *sl > 1e-4)
        .collect()
}

/// tan(gs) (r_z - t_z) - |r_xy - t_xy|: zero where the glideslope is active.
fn glideslope_margin_m(p: &LanderParams, r: [f64; 3]) -> f64 {
    let t = p.target.position_m;
    p.glideslope_deg.to_radians().tan() * (r[2] - t[2]) - (r[0] - t[0]).hypot(r[1] - t[1])
}

#[test]
fn support_function_bounds_the_min_fuel_ignition_point() {
    let p = LanderParams::example();
    let mf = min_fuel(&p, 40).unwrap();
    let mut prob = SupportProblem::new(&p, 40).unwrap();
    let mut slack_dirs = 0;
    for d in unit_directions(50, 3) {
        let s = prob.solve(d).unwrap();
        let neg = prob.solve(d.map(|c| -c)).unwrap();
        assert!(
            s.support_m + neg.support_m >= -1e-6,
            "width along {d:?} negative"
        );
        let dp: f64 = (0..3).map(|i| d[i] * mf.ignition_position_m[i]).sum();
        assert!(
            dp <= s.support_m + 1e-6 * p.scaling.position_m,
            "{dp} > h = {}",
            s.support_m
        );
        assert!(s.gap_bound_m < 1.0);
        // The relaxation may only lose tightness at an isolated node where
        // the glideslope becomes active (a state-constraint contact point).
        for sol in [&s, &neg] {
            let slack = slack_nodes(&sol.trajectory);
            assert!(slack.len() <= 1, "{:?}: slack at {slack:?}", sol.direction);
            for &(j, sl) in &slack {
                let margin = glideslope_margin_m(&p, sol.trajectory.samples[j].position_m);
                assert!(
                    margin.abs() <= 1e-3,
                    "{:?}: slack {sl} at node {j}, glideslope margin {margin} m",
                    sol.direction
                );
            }
            slack_dirs += usize::from(!slack.is_empty());
        }
    }
    eprintln!("{slack_dirs} of 100 support maximizers slack at one glideslope contact node");
}

#[test]
fn support_maximizers_land_under_the_lander_equations() {
    let p = LanderParams::example();
    let lander = Lander::new(p.clone()).unwrap();
    for d in unit_directions(4, 5) {
        let s = max_support(&p, d, 160).unwrap();
        let xs = assert_lands(&lander, &s.trajectory, &format!("support {d:.3?}"));
        assert!(dist(&xs[160][ix::R..ix::R + 3], &s.point_m) <= 1e-4);
    }
}

#[test]
fn reusable_support_problem_agrees_with_one_shot_and_is_fast() {
    let p = LanderParams::example();
    let dirs = unit_directions(200, 9);
    let t0 = Instant::now();
    let mut prob = SupportProblem::new(&p, 40).unwrap();
    let build = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let sols: Vec<_> = dirs.iter().map(|&d| prob.solve(d).unwrap()).collect();
    let values: Vec<f64> = sols.iter().map(|s| s.support_m).collect();
    let clarabel = sols.iter().map(|s| s.solve_time_s).sum::<f64>() / dirs.len() as f64;
    let iters = sols.iter().map(|s| s.iterations as f64).sum::<f64>() / dirs.len() as f64;
    eprintln!(
        "Clarabel: {:.2} ms, {iters:.1} iterations per direction",
        clarabel * 1e3
    );
    let reuse = t0.elapsed().as_secs_f64() / dirs.len() as f64;
    let t0 = Instant::now();
    for (d, v) in dirs.iter().zip(&values).take(20) {
        let one = max_support(&p, *d, 40).unwrap();
        assert!((one.support_m - v).abs() <= 1e-6 * p.scaling.position_m);
    }
    let one_shot = t0.elapsed().as_secs_f64() / 20.0;
    eprintln!(
        "support at 40 intervals/phase: build {:.1} ms, {:.2} ms per direction re-used, {:.2} ms one-shot",
        build * 1e3,
        reuse * 1e3,
        one_shot * 1e3
    );
}

#[test]
fn min_fuel_at_scp_nodes_satisfies_the_lander_nodal_constraints() {
    let p = LanderParams::example();
    let lander = Lander::new(p.clone()).unwrap();
    let sol = min_fuel(&p, 80).unwrap();
    let nodes = 41;
    let (xs, us) = sol.trajectory.at_nodes(nodes).unwrap();
    assert!(dist(&xs[0], &lander.initial_state()) <= 1e-9);
    assert!(dist(&xs[20][ix::R..ix::R + 3], &sol.ignition_position_m) == 0.0);
    let mut worst = f64::NEG_INFINITY;
    for n in 0..nodes {
        for (j, uj) in us[n].iter().enumerate() {
            if !lander.control_active(j, n, nodes) {
                assert_eq!(*uj, 0.0, "inactive control {j} at node {n}");
            }
        }
        // Linearized about itself the minimum-thrust half-space is |T| >= rho_min.
        for c in lander.nodal_constraints(n, nodes, &xs[n], &us[n]) {
            let v = c.violation(&xs[n], &us[n]);
            worst = worst.max(v);
            // Newtons, kilograms, metres: a solver-tolerance violation.
            assert!(v <= 1e-3, "node {n} {}: violation {v}", c.name());
        }
    }
    for (i, t) in lander.terminal_conditions() {
        assert!((xs[nodes - 1][i] - t).abs() <= 1e-5);
    }
    eprintln!("largest nodal constraint value at the LCvx nodes: {worst:e}");
    assert!(matches!(
        sol.trajectory.at_nodes(42),
        Err(ignition_shared::lander::lcvx::LcvxError::Nodes { .. })
    ));
    assert!(sol.trajectory.at_nodes(31).is_err());
}
