#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! The SCP on the spec's reference booster scenario, and how it reports
//! problems it cannot solve.

use ignition_shared::booster::Booster;
use ignition_shared::integrate::dopri::Tolerance;
use ignition_shared::integrate::simulate::{simulate, ControlHistory};
use ignition_shared::model::Model;
use ignition_shared::optim::{guess, solve, Goal, ScpError, ScpOutcome, ScpSettings, ScpStatus};
use ignition_shared::wire::Objective;

fn run(booster: &Booster, settings: &ScpSettings, objective: Objective) -> ScpOutcome {
    let init = guess::zero_control(
        booster,
        settings.nodes,
        [40.0, 40.0],
        settings.steps_per_segment,
    );
    solve(
        booster,
        &Goal::Objective(objective),
        init,
        settings,
        &mut |r| {
            assert!(
                r.cost.is_finite() || !r.accepted,
                "accepted a non-finite cost"
            );
        },
    )
    .unwrap()
}

fn all_finite(out: &ScpOutcome) -> bool {
    out.solution.iterate.is_finite()
        && out
            .solution
            .history
            .iter()
            .all(|r| r.trust_weight.is_finite())
}

/// The objective continuation (on by default) finds a better min-fuel
/// optimum and a shorter min-time flight than the plain solve from the same
/// zero-control guess. Each answer is checked by re-integration: it lands
/// within 20 m of the pad, no path constraint is beyond its limit by more
/// than 1%, and the re-integrated flight burns the fuel the optimizer
/// reports. The history holds every stage, numbered on, the last one the
/// real problem's.
#[test]
fn the_objective_continuation_finds_better_optima() {
    let booster = Booster::kerbin_reference();
    let with = ScpSettings::default();
    assert!(!with.objective_continuation.is_empty(), "on by default");
    let without = ScpSettings {
        objective_continuation: vec![],
        ..with.clone()
    };
    let m = booster.mass_index();
    let checked = |out: &ScpOutcome| {
        assert_eq!(out.status, ScpStatus::Converged);
        let sol = &out.solution;
        let (check, _) =
            ignition_shared::verify::verify_default(&booster, &sol.iterate, 1e-10).unwrap();
        assert!(check.landing_miss_m <= 20.0, "{} m", check.landing_miss_m);
        if let Some(w) = check.worst_path() {
            assert!(
                w.relative_violation <= 0.01,
                "{} {}",
                w.name,
                w.relative_violation
            );
        }
        let burned = booster.initial_state()[m] - check.final_state[m];
        let fuel = sol.fuel(&booster);
        assert!((burned - fuel).abs() < 0.5, "{burned} kg against {fuel} kg");
        (
            fuel,
            0.5 * (sol.iterate.dilation[0] + sol.iterate.dilation[1]),
        )
    };
    for objective in [Objective::MinFuel, Objective::MinTime] {
        let plain = run(&booster, &without, objective);
        let continued = run(&booster, &with, objective);
        let (plain_fuel, plain_time) = checked(&plain);
        let (fuel, time) = checked(&continued);
        match objective {
            Objective::MinFuel => {
                assert!(
                    fuel <= 0.96 * plain_fuel,
                    "min-fuel {fuel} kg, plain {plain_fuel} kg"
                );
                // An independent solver (direct multiple shooting with an
                // interior-point NLP, the same model, path constraints
                // checked at nodes and midpoints) found 3,460 kg; within
                // 0.6% of it.
                assert!(fuel <= 3480.0, "min-fuel {fuel} kg");
            }
            _ => assert!(
                time <= plain_time,
                "min-time {time} s, plain {plain_time} s"
            ),
        }
        let history = &continued.solution.history;
        for (k, r) in history.iter().enumerate() {
            assert_eq!(r.iteration, k + 1);
        }
        let weights: Vec<f64> = history.iter().map(|r| r.objective_weight).collect();
        for w in with.objective_continuation.iter().chain(&[1.0]) {
            assert!(weights.contains(w), "no iteration at weight {w}");
        }
        assert!(weights.windows(2).all(|p| p[1] <= p[0]), "stages in order");
        assert_eq!(weights.last(), Some(&1.0));
    }
}

/// Min fuel from the zero-control guess converges, no stage of its
/// objective continuation stopped by the iteration cap, with defects below the acceptance threshold (1e-3 scaled); re-integrating the
/// optimized controls from the initial state with the adaptive integrator
/// lands within 20 m of the pad, slowly, and no path constraint sampled at
/// 2,000 points is violated by more than 1% of its limit.
#[test]
fn booster_min_fuel_lands_on_the_pad_when_reintegrated() {
    let booster = Booster::kerbin_reference();
    let settings = ScpSettings::default();
    let out = run(&booster, &settings, Objective::MinFuel);
    assert_eq!(out.status, ScpStatus::Converged);
    let sol = &out.solution;
    let stages = settings.objective_continuation.len() + 1;
    for w in settings.objective_continuation.iter().chain(&[1.0]) {
        let n = sol
            .history
            .iter()
            .filter(|r| r.objective_weight == *w)
            .count();
        assert!(n < settings.max_iterations, "{n} iterations at weight {w}");
    }
    assert!(sol.history.len() < stages * settings.max_iterations);
    let (check, _) =
        ignition_shared::verify::verify_default(&booster, &sol.iterate, 1e-10).unwrap();
    for w in &check.worst {
        assert!(
            w.relative_violation <= 0.01,
            "{} reaches {} {} against the limit {}",
            w.name,
            w.value,
            w.unit,
            w.limit
        );
    }
    // The nodal convex constraints hold between nodes too (the glideslope
    // cone is not held within `glideslope_min_range_m` of the pad, where its
    // apex reads the last centimetre of a landing as a 97% violation).
    for w in &check.nodal_worst {
        assert!(
            w.relative_violation <= 0.01,
            "nodal {} broken by {} ({} relative) at t = {} s",
            w.name,
            w.value,
            w.relative_violation,
            w.t_s
        );
    }
    assert!(check.nodal_worst.iter().any(|w| w.name == "glideslope"));
    assert!(sol.max_defect <= 1e-3, "max defect {}", sol.max_defect);
    let fuel = sol.fuel(&booster);
    let m = &booster.vehicle;
    assert!(
        fuel > 0.0 && fuel < m.m_wet_kg - m.m_dry_kg,
        "fuel {fuel} kg"
    );
    let controls = ControlHistory {
        u: sol.iterate.u.clone(),
        tau_a: sol.iterate.dilation[0],
        tau_p: sol.iterate.dilation[1],
    };
    let samples = simulate(
        &booster,
        &booster.initial_state(),
        &controls,
        2,
        Tolerance::default(),
    )
    .unwrap();
    let last = &samples.last().unwrap().x;
    let miss = (last[1].powi(2) + last[2].powi(2) + last[3].powi(2)).sqrt();
    let speed = (last[4].powi(2) + last[5].powi(2) + last[6].powi(2)).sqrt();
    assert!(miss < 20.0, "lands {miss} m from the pad");
    assert!(speed < 2.0, "lands at {speed} m/s");
    // The same mass bookkeeping as the optimizer's nodes.
    assert!((last[0] - sol.iterate.x.last().unwrap()[0]).abs() < 1.0);
    // Thrust is zero before ignition, every powered node within the limits.
    let ign = (settings.nodes - 1) / 2;
    for (k, u) in sol.iterate.u.iter().enumerate() {
        let thr = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        if k < ign {
            assert!(thr < 1e-9, "node {k} thrust {thr}");
        } else {
            assert!(
                (0.5 - 1e-6..=1.0 + 1e-6).contains(&thr),
                "node {k} throttle {thr}"
            );
        }
    }
}

/// Re-integration holds the glideslope cone everywhere except within
/// `limits.glideslope_min_range_m` of the pad; every other nodal constraint
/// is held everywhere.
#[test]
fn the_glideslope_is_not_checked_at_the_pad() {
    let booster = Booster::kerbin_reference();
    let r_min = booster.limits.glideslope_min_range_m;
    assert!(r_min > 0.0);
    let mut x = booster.initial_state();
    let mut at = |r: [f64; 3]| {
        x[1..4].copy_from_slice(&r);
        x.clone()
    };
    let inside = at([0.6 * r_min, 0.0, 0.7 * r_min]); // range 0.92 r_min
    let outside = at([0.6 * r_min, 0.0, 0.9 * r_min]); // range 1.08 r_min
    assert!(!booster.nodal_checked_at("glideslope", &inside));
    assert!(booster.nodal_checked_at("glideslope", &outside));
    for name in ["thrust_max", "gimbal", "omega_max", "dry_mass"] {
        assert!(booster.nodal_checked_at(name, &inside), "{name}");
    }
}

/// A pad 200 km downrange cannot be reached: the SCP ends `Infeasible`
/// (defects stay large), with a finite iterate.
#[test]
fn unreachable_pad_is_reported_not_converged_to_a_landing() {
    let mut booster = Booster::kerbin_reference();
    booster.x0[1] += 200_000.0;
    let settings = ScpSettings {
        max_iterations: 25,
        ..Default::default()
    };
    let out = run(&booster, &settings, Objective::MinFuel);
    assert!(all_finite(&out));
    assert!(
        matches!(out.status, ScpStatus::Infeasible(ref m) if m.contains("defect")),
        "{:?} with defect {}",
        out.status,
        out.solution.max_defect
    );
    assert!(out.solution.max_defect > 1e-3);
}

/// Starting below the ground: no panic, no NaN, `Infeasible`.
#[test]
fn initial_state_below_ground_gives_a_status_not_a_panic() {
    let mut booster = Booster::kerbin_reference();
    booster.x0[3] = -2_000.0;
    let settings = ScpSettings {
        max_iterations: 25,
        ..Default::default()
    };
    let out = run(&booster, &settings, Objective::MinFuel);
    assert!(all_finite(&out));
    assert!(
        matches!(out.status, ScpStatus::Infeasible(_)),
        "{:?} defect {}",
        out.status,
        out.solution.max_defect
    );
}

/// Contradictory dilation bounds are refused up front, naming the bounds;
/// a subproblem Clarabel cannot solve (an exact terminal state outside the
/// glideslope cone, so the powered nodes' convex constraints are infeasible)
/// ends in `SolverFailure`.
#[test]
fn bad_bounds_are_refused_and_solver_failure_is_a_status() {
    let mut booster = Booster::kerbin_reference();
    booster.dilation_bounds_s = [(50.0, 40.0), (2.0, 400.0)];
    let settings = ScpSettings::default();
    let init = guess::zero_control(&booster, settings.nodes, [40.0, 40.0], 8);
    let err = solve(
        &booster,
        &Goal::Objective(Objective::MinFuel),
        init,
        &settings,
        &mut |_| {},
    )
    .unwrap_err();
    assert!(
        matches!(err, ScpError::Unsupported(ref m) if m.contains("[50, 40]")),
        "{err}"
    );

    let mut booster = Booster::kerbin_reference();
    // Touchdown 1 km beside the pad at ground level: |r_xy| <= tan(60) r_z
    // cannot hold at the last node.
    booster.target[0] = 1_000.0;
    let out = run(
        &booster,
        &ScpSettings {
            max_iterations: 10,
            ..Default::default()
        },
        Objective::MinFuel,
    );
    assert!(
        matches!(out.status, ScpStatus::SolverFailure(_)),
        "{:?}",
        out.status
    );
    assert!(all_finite(&out));
}

/// A warm start from a looser vehicle (gimbal 30 degrees) breaks the real
/// one's gimbal cone at several powered nodes. The merit does not price
/// that cone, so every candidate meeting it looked worse than the reference
/// and the SCP ended in a runaway trust weight (`SolverFailure`, before the
/// restoration step). Now its first step is accepted as the restoration and
/// it converges to a landing whose every powered node is inside the cone.
#[test]
fn a_warm_start_that_breaks_the_gimbal_cone_is_restored() {
    let real = Booster::kerbin_reference();
    let mut loose = real.clone();
    loose.vehicle.gimbal_max_deg = 30.0;
    let settings = ScpSettings::default();
    let warm = run(&loose, &settings, Objective::MinFuel);
    assert_eq!(warm.status, ScpStatus::Converged);
    let gimbal_deg = |u: &[f64]| {
        let lateral = (u[0] * u[0] + u[1] * u[1]).sqrt();
        lateral.atan2(u[2]).to_degrees()
    };
    let ign = (settings.nodes - 1) / 2;
    let broken = warm.solution.iterate.u[ign..]
        .iter()
        .filter(|u| gimbal_deg(u) > real.vehicle.gimbal_max_deg + 1e-3)
        .count();
    assert!(broken > 0, "the loose solution must break the real cone");
    let out = solve(
        &real,
        &Goal::Objective(Objective::MinFuel),
        warm.solution.iterate.clone(),
        &settings,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(out.status, ScpStatus::Converged, "{broken} nodes broken");
    let sol = &out.solution;
    assert!(sol.max_defect <= 1e-3, "max defect {}", sol.max_defect);
    for (k, u) in sol.iterate.u.iter().enumerate().skip(ign) {
        let g = gimbal_deg(u);
        assert!(
            g <= real.vehicle.gimbal_max_deg + 1e-6,
            "node {k} gimbal {g} deg"
        );
    }
    let fuel = sol.fuel(&real);
    assert!(fuel > 0.0 && fuel < real.vehicle.m_wet_kg - real.vehicle.m_dry_kg);
}
