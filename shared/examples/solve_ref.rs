//! Solves the spec's reference scenario (Kerbin return to launch site) from
//! the zero-control guess and prints the SCP history and the solution.
//!
//! Usage: `solve_ref [fuel|time] [steps_per_segment]`.

use ignition_shared::booster::Booster;
use ignition_shared::integrate::dopri::Tolerance;
use ignition_shared::integrate::simulate::{simulate, ControlHistory};
use ignition_shared::model::Model;
use ignition_shared::optim::{guess, solve, Goal, ScpSettings};
use ignition_shared::wire::Objective;

fn main() {
    let booster = Booster::kerbin_reference();
    let mut settings = ScpSettings::default();
    let mut args = std::env::args().skip(1);
    let objective = match args.next().as_deref() {
        Some("time") => Objective::MinTime,
        _ => Objective::MinFuel,
    };
    if let Some(steps) = args.next().and_then(|a| a.parse().ok()) {
        settings.steps_per_segment = steps;
    }
    if let Some(w) = args.next().and_then(|a| a.parse().ok()) {
        settings.w_ctcs = w;
    }
    if let Some(w) = args.next().and_then(|a| a.parse().ok()) {
        settings.merit_multiplier_factor = w;
    }
    if let Some(w) = args.next().and_then(|a| a.parse().ok()) {
        settings.max_iterations = w;
    }
    if let Some(t) = std::env::var("IGNITION_TOL_DECREASE")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        settings.tol_decrease = t;
    }
    if std::env::var("IGNITION_PENALIZED_ONLY").is_ok() {
        settings.exact_dynamics_first = false;
    }
    if std::env::var("IGNITION_CTCS_L1").is_ok() {
        settings.ctcs_penalty = ignition_shared::scenario::CtcsPenalty::L1;
    }
    let init = guess::zero_control(
        &booster,
        settings.nodes,
        [40.0, 40.0],
        settings.steps_per_segment,
    );
    let out = solve(&booster, &Goal::Objective(objective), init, &settings, &mut |r| {
        println!(
            "it {:3} J={:12.6e} obj={:10.6} dmax={:9.2e} r={:9.3e} rho={:7.3} {} step={:9.2e} pred={:9.2e} lin={:.1}ms asm={:.1}ms sol={:.1}ms ({}{})",
            r.iteration,
            r.cost,
            r.objective,
            r.max_defect,
            r.trust_weight,
            r.rho,
            if r.accepted { "A" } else { "R" },
            r.step,
            r.predicted,
            r.linearize_s * 1e3,
            r.assemble_s * 1e3,
            r.solve_s * 1e3,
            r.clarabel_iterations,
            if r.exact_dynamics { " exact" } else { "" }
        );
    })
    .expect("valid problem");
    let sol = &out.solution;
    let controls = ControlHistory {
        u: sol.iterate.u.clone(),
        tau_a: sol.iterate.dilation[0],
        tau_p: sol.iterate.dilation[1],
    };
    let landing = simulate(
        &booster,
        &booster.initial_state(),
        &controls,
        1,
        Tolerance::default(),
    )
    .map(|s| s.last().expect("samples").x.clone());
    println!(
        "{:?} after {} iterations: fuel={:.1} kg time={:.2} s ign={:?} maxdef={:.2e} term={:.2e} ctcs={:.2e} wall={:.2}s",
        out.status,
        sol.history.len(),
        sol.fuel(&booster),
        sol.flight_time(),
        sol.ignition_point(&booster).map(|v| (v * 10.0).round() / 10.0),
        sol.max_defect,
        sol.terminal_defect,
        sol.max_ctcs,
        sol.wall_s
    );
    if let Ok((v, _)) = ignition_shared::verify::verify_default(&booster, &sol.iterate, 1e-10) {
        println!(
            "verification: miss {:.3} m, speed {:.3} m/s",
            v.landing_miss_m, v.final_speed_m_s
        );
        for w in &v.worst {
            println!(
                "  {:<16} worst {:>12.4} {} (limit {}) rel {:+.4}",
                w.name, w.value, w.unit, w.limit, w.relative_violation
            );
        }
    }
    match landing {
        Ok(x) => println!(
            "re-integrated final state: r = {:?} m, v = {:?} m/s",
            &x[1..4],
            &x[4..7]
        ),
        Err(e) => println!("re-integration failed: {e}"),
    }
}
