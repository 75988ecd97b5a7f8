//! Solves the example lander's min-fuel problem (fixed dilations) with the
//! SCP from the zero-control guess and compares it with the exact lossless
//! convexification optimum.

use ignition_shared::lander::{lcvx, Lander};
use ignition_shared::optim::{guess, solve, Goal, ScpSettings};
use ignition_shared::wire::Objective;

fn main() {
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
        &mut |r| {
            println!(
                "it {:3} J={:12.6e} obj={:.7} dmax={:9.2e} r={:9.3e} rho={:7.3} {} step={:9.2e} pred={:9.2e} sol={:.1}ms ({})",
                r.iteration,
                r.cost,
                r.objective,
                r.max_defect,
                r.trust_weight,
                r.rho,
                if r.accepted { "A" } else { "R" },
                r.step,
                r.predicted,
                r.solve_s * 1e3,
                r.clarabel_iterations
            );
        },
    )
    .expect("valid problem");
    let sol = &out.solution;
    println!(
        "{:?} after {} iterations: fuel={:.3} kg ign={:?} maxdef={:.2e} wall={:.2}s",
        out.status,
        sol.history.len(),
        sol.fuel(&lander),
        sol.ignition_point(&lander),
        sol.max_defect,
        sol.wall_s
    );
    let exact = lcvx::min_fuel(lander.params(), 160).expect("feasible example");
    println!(
        "lcvx fuel {:.3} kg ign {:?}",
        exact.fuel_kg, exact.ignition_position_m
    );
}
