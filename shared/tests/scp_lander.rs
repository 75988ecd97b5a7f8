#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! The SCP on the 3-DoF lander against its exact lossless-convexification
//! optimum, and the conic subproblem's sparse assembly against a dense build.

use ignition_shared::integrate::segment::{propagate, Segment};
use ignition_shared::lander::{lcvx, Lander};
use ignition_shared::model::{segment_phase, Model, Phase};
use ignition_shared::optim::assembly::{ConeRows, ConvexProblem};
use ignition_shared::optim::subproblem::first_subproblem;
use ignition_shared::optim::{guess, solve, Goal, ScpOutcome, ScpSettings, ScpStatus};
use ignition_shared::verify::verify_default;
use ignition_shared::wire::Objective;

/// The default SCP's min-fuel solve from the zero-control guess at the
/// scenario's dilation guesses.
fn min_fuel_from_zero_control(lander: &Lander) -> ScpOutcome {
    let settings = ScpSettings::default();
    let phases = &lander.params().phases;
    let init = guess::zero_control(
        lander,
        settings.nodes,
        [phases.tau_a_guess_s, phases.tau_p_guess_s],
        settings.steps_per_segment,
    );
    let goal = Goal::Objective(Objective::MinFuel);
    solve(lander, &goal, init, &settings, &mut |_| {}).unwrap()
}

#[test]
fn lander_min_fuel_matches_the_lcvx_optimum() {
    let lander = Lander::example();
    let out = min_fuel_from_zero_control(&lander);
    assert_eq!(out.status, ScpStatus::Converged);
    let sol = &out.solution;
    assert!(sol.history.len() <= 60, "{} iterations", sol.history.len());
    assert!(sol.max_defect < 1e-6, "defect {}", sol.max_defect);
    let exact = lcvx::min_fuel(lander.params(), 160).unwrap();
    let fuel = sol.fuel(&lander);
    let rel = (fuel - exact.fuel_kg).abs() / exact.fuel_kg;
    eprintln!(
        "SCP {fuel:.3} kg in {} iterations; LCvx {:.3} kg",
        sol.history.len(),
        exact.fuel_kg
    );
    assert!(
        rel < 5e-3,
        "SCP fuel {fuel} kg, LCvx {} kg ({:.3}%)",
        exact.fuel_kg,
        100.0 * rel
    );
    // Same landing: terminal state on the target, mass above dry.
    let last = sol.iterate.x.last().unwrap();
    for &(i, v) in &lander.terminal_conditions() {
        assert!((last[i] - v).abs() < 1e-6, "terminal {i}: {}", last[i]);
    }
    assert!(last[0] >= lander.params().m_dry_kg - 1e-6);

    // Re-integrated, the flight holds every reported path value within 1%,
    // and like the LCvx optimum it flies the powered phase on its thrust
    // bounds: it reaches the ceiling, and comes within 3% of the floor (the
    // inter-sample floor keeps the nodes a little above it where the thrust
    // turns between nodes; measured 2.1%).
    let (check, _) = verify_default(&lander, &sol.iterate, 1e-10).unwrap();
    let worst = |name: &str| {
        check
            .worst
            .iter()
            .find(|w| w.name == name)
            .unwrap_or_else(|| panic!("no path value {name}: {:?}", check.worst))
            .relative_violation
    };
    for name in [
        "mass",
        "divert_accel",
        "thrust_min",
        "thrust_max",
        "glideslope",
    ] {
        assert!(worst(name) <= 0.01, "{name}: {:?}", check.worst);
    }
    let rho = |s: &lcvx::LcvxSample| s.thrust_n.iter().map(|t| t * t).sum::<f64>().sqrt();
    let powered = &exact.trajectory.samples[exact.trajectory.intervals_per_phase..];
    let p = lander.params();
    assert!(powered.iter().any(|s| rho(s) > 0.99 * p.thrust_max_n));
    assert!(powered.iter().any(|s| rho(s) < 1.01 * p.thrust_min_n));
    assert!(worst("thrust_max") > -1e-3, "{:?}", check.worst);
    assert!(worst("thrust_min") > -0.03, "{:?}", check.worst);
}

/// A 5-node lander subproblem: the sparse CSC matrix Clarabel gets equals the
/// dense build of the same rows, and at the reference (zero step) with the
/// virtual controls set to the defects that independent propagation gives,
/// every equality row holds.
#[test]
fn subproblem_assembly_matches_dense_reference_and_reference_defects() {
    let lander = Lander::example();
    let settings = ScpSettings {
        nodes: 5,
        steps_per_segment: 4,
        ..Default::default()
    };
    let nodes = settings.nodes;
    let mut init = guess::zero_control(&lander, nodes, [40.0, 40.0], 4);
    // Perturb the guess so that every segment has a defect and some thrust.
    for (k, x) in init.x.iter_mut().enumerate().skip(1) {
        x[1] += 3.0 * k as f64;
        x[6] -= 0.5 * k as f64;
    }
    for (k, u) in init.u.iter_mut().enumerate() {
        if k >= 2 {
            u[5] = 1.5e4 + 100.0 * k as f64;
            u[3] = -200.0;
        } else {
            u[0] = 0.3;
        }
    }
    let sub = first_subproblem(
        &lander,
        &Goal::Objective(Objective::MinFuel),
        init,
        &settings,
    )
    .unwrap();
    let l = &sub.layout;
    let n = l.n_vars();
    let (dense_a, dense_b) = ConvexProblem::dense_reference(&sub.rows, n);
    let mut convex = ConvexProblem::new(n);
    let solved = convex.solve(&sub.p_diag, &sub.q, &sub.rows).unwrap();
    let a = convex.sparse_a().unwrap();
    assert_eq!(a.m, dense_a.len());
    assert_eq!(a.n, n);
    let mut rebuilt = vec![vec![0.0; n]; a.m];
    for c in 0..n {
        for p in a.colptr[c]..a.colptr[c + 1] {
            rebuilt[a.rowval[p]][c] += a.nzval[p];
        }
    }
    for (r, (row, want)) in rebuilt.iter().zip(&dense_a).enumerate() {
        for (c, (x, y)) in row.iter().zip(want).enumerate() {
            assert!((x - y).abs() <= 1e-14 * y.abs().max(1.0), "A[{r}][{c}]");
        }
    }

    // The reference point: zero step, virtual controls = defects, CTCS ends =
    // propagated integrals.
    let d = lander.dims();
    let mut z = vec![0.0; n];
    let it = &sub.reference;
    for k in 0..nodes - 1 {
        let phase = segment_phase(k, nodes);
        let end = propagate(
            &lander,
            &Segment {
                x: &it.x[k],
                u0: &it.u[k],
                u1: &it.u[k + 1],
                dilation: match phase {
                    Phase::Aero => it.dilation[0],
                    Phase::Powered => it.dilation[1],
                },
                phase,
                dtau: 1.0 / (nodes - 1) as f64,
                steps: 4,
            },
        );
        for i in 0..d.nx {
            let defect = (it.x[k + 1][i] - end[i]) / l.x_scale[i];
            let (p, m) = l.virtual_control(k, i);
            // Slacks are stored in units of their prices.
            z[p] = defect.max(0.0) * l.slack_units.defect;
            z[m] = (-defect).max(0.0) * l.slack_units.defect;
        }
        for j in 0..d.nc {
            z[l.ctcs_end(k, j)] = end[d.nx + j] * l.slack_units.ctcs;
        }
    }
    // The exact terminal rows do not hold at the guess; skip them.
    let terminal_rows = lander.terminal_conditions().len();
    let n_zero = sub.rows.n_zero();
    let mut checked = 0;
    for r in 0..n_zero - terminal_rows {
        let s: f64 = dense_b[r] - dense_a[r].iter().zip(&z).map(|(a, z)| a * z).sum::<f64>();
        assert!(s.abs() < 1e-9, "equality row {r} residual {s}");
        checked += 1;
    }
    assert_eq!(sub.defect_rows.len(), (nodes - 1) * d.nx);
    assert!(checked >= sub.defect_rows.len());
    // The solve itself is finite and its multipliers cover every row.
    assert!(solved.z.iter().all(|v| v.is_finite()));
    assert_eq!(solved.y.len(), a.m);
}

/// A refill with new values (same sparsity) gives the same solution as a
/// fresh problem, and a refill with a different sparsity is refused.
#[test]
fn refilled_problem_matches_fresh_build_and_structure_changes_are_refused() {
    // min 1/2 |z|^2 + q.z  s.t.  z0 + z1 = b,  z2 >= c,  |(z0, z1)| <= 2.
    let build = |b: f64, c: f64| {
        let mut rows = ConeRows::default();
        rows.zero([(0, 1.0), (1, 1.0)], -b);
        rows.nonneg([(2, 1.0)], -c);
        rows.soc(vec![
            (vec![], 2.0),
            (vec![(0, 1.0)], 0.0),
            (vec![(1, 1.0)], 0.0),
        ]);
        rows
    };
    let p = [1.0; 3];
    let q = [0.3, -0.1, 0.0];
    let mut reused = ConvexProblem::new(3);
    reused.solve(&p, &q, &build(1.0, 0.5)).unwrap();
    let again = reused.solve(&p, &q, &build(0.4, -1.0)).unwrap();
    let fresh = ConvexProblem::new(3)
        .solve(&p, &q, &build(0.4, -1.0))
        .unwrap();
    for (a, b) in again.z.iter().zip(&fresh.z) {
        assert!((a - b).abs() < 1e-7);
    }
    // Analytic optimum (the cone is inactive): z_i + q_i = lambda on
    // z0 + z1 = b, so z0 = (b - (q0 - q1)) / 2, z1 = (b + (q0 - q1)) / 2, z2 = 0.
    let (b, dq) = (0.4, q[0] - q[1]);
    assert!((again.z[0] - (b - dq) / 2.0).abs() < 1e-6, "{:?}", again.z);
    assert!((again.z[1] - (b + dq) / 2.0).abs() < 1e-6, "{:?}", again.z);
    assert!(again.z[2].abs() < 1e-6);
    let mut other = build(0.4, -1.0);
    other.nonneg([(0, 1.0)], 0.0);
    assert!(reused.solve(&p, &q, &other).is_err());
}

/// The lossless-convexification minimum fuel over the powered duration with
/// the glide pinned: a scan of tau_p over its bounds every 2 s, then a
/// golden-section search between the neighbours of the best feasible scan
/// point (the scan shows one valley). Returns the best (tau_p, fuel) seen.
fn lcvx_line_search_over_powered_duration(
    params: &ignition_shared::lander::LanderParams,
    intervals: usize,
) -> (f64, f64) {
    let best = std::cell::Cell::new((f64::NAN, f64::INFINITY));
    let fuel_at = |tau_p: f64| -> f64 {
        let mut p = params.clone();
        p.phases.fixed = true;
        p.phases.tau_p_guess_s = tau_p;
        let fuel = lcvx::min_fuel(&p, intervals).map_or(f64::INFINITY, |s| s.fuel_kg);
        if fuel < best.get().1 {
            best.set((tau_p, fuel));
        }
        fuel
    };
    let (lo, hi) = (params.phases.tau_min_s, params.phases.tau_max_s);
    let step = 2.0;
    let mut t = lo;
    while t <= hi {
        fuel_at(t);
        t += step;
    }
    let best_scan = best.get();
    assert!(best_scan.1.is_finite(), "no feasible powered duration");
    let (mut a, mut b) = ((best_scan.0 - step).max(lo), (best_scan.0 + step).min(hi));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (fuel_at(c), fuel_at(d));
    while b - a > 1e-3 {
        if fc < fd {
            (b, d, fd) = (d, c, fc);
            c = b - g * (b - a);
            fc = fuel_at(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + g * (b - a);
            fd = fuel_at(d);
        }
    }
    best.get()
}

/// Free final time with a thrust floor: a 5 s glide with a weak divert
/// (4 m/s^2, below gravity) is pinned and the powered dilation is free in
/// [10, 120] s (5 to 60 s of flight); the best duration is inside, with the
/// thrust floor active. The SCP's min-fuel landing from the zero-control
/// guess must come within 0.5% of the best LCvx landing over every powered
/// duration (a line search of separately solved convex problems).
#[test]
fn lander_free_final_time_min_fuel_matches_an_lcvx_line_search() {
    let mut params = Lander::example().params().clone();
    params.divert_accel_max_m_s2 = 4.0;
    params.phases.tau_a_guess_s = 10.0;
    params.phases.fixed = false;
    params.phases.fixed_glide = true;
    let lander = Lander::new(params.clone()).unwrap();
    let out = min_fuel_from_zero_control(&lander);
    let sol = &out.solution;
    let fuel = sol.fuel(&lander);
    let tau = sol.iterate.dilation;
    let (tau_p, exact) = lcvx_line_search_over_powered_duration(&params, 160);
    eprintln!(
        "SCP {fuel:.3} kg at tau = {tau:?} in {} iterations ({:?}); LCvx {exact:.3} kg at tau_p = {tau_p:.3} s",
        sol.history.len(),
        out.status
    );
    assert_eq!(out.status, ScpStatus::Converged);
    assert!(sol.max_defect < 1e-6, "defect {}", sol.max_defect);
    assert!(
        (tau[0] - params.phases.tau_a_guess_s).abs() < 1e-9,
        "glide moved: {tau:?}"
    );
    let rel = (fuel - exact) / exact;
    assert!(
        rel.abs() < 5e-3,
        "SCP fuel {fuel} kg, LCvx line search {exact} kg ({:.3}%)",
        100.0 * rel
    );
    // Fuel is flat near the best duration; the durations agree to 1 s of
    // dilation (0.5 s of flight).
    assert!(
        (tau[1] - tau_p).abs() < 1.0,
        "tau_p {} against {tau_p}",
        tau[1]
    );
    let last = sol.iterate.x.last().unwrap();
    for &(i, v) in &lander.terminal_conditions() {
        assert!((last[i] - v).abs() < 1e-6, "terminal {i}: {}", last[i]);
    }
}
