#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! The SCP on the 3-DoF lander against its exact lossless-convexification
//! optimum, and the conic subproblem's sparse assembly against a dense build.

use ignition_shared::integrate::segment::{propagate, Segment};
use ignition_shared::lander::{lcvx, Lander};
use ignition_shared::model::{segment_phase, Model, Phase};
use ignition_shared::optim::assembly::{ConeRows, ConvexProblem};
use ignition_shared::optim::subproblem::first_subproblem;
use ignition_shared::optim::{guess, solve, Goal, ScpSettings, ScpStatus};
use ignition_shared::wire::Objective;

#[test]
fn lander_min_fuel_matches_the_lcvx_optimum() {
    let lander = Lander::example();
    let settings = ScpSettings::default();
    let init = guess::zero_control(
        &lander,
        settings.nodes,
        [40.0, 40.0],
        settings.steps_per_segment,
    );
    let out = solve(
        &lander,
        &Goal::Objective(Objective::MinFuel),
        init,
        &settings,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(out.status, ScpStatus::Converged);
    let sol = &out.solution;
    assert!(sol.history.len() <= 60, "{} iterations", sol.history.len());
    assert!(sol.max_defect < 1e-6, "defect {}", sol.max_defect);
    let exact = lcvx::min_fuel(lander.params(), 160).unwrap();
    let fuel = sol.fuel(&lander);
    let rel = (fuel - exact.fuel_kg).abs() / exact.fuel_kg;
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
