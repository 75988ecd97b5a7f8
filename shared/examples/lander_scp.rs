use ignition_shared::lander::{lcvx, Lander};
use ignition_shared::optim::{guess, solve, Goal, ScpSettings};
use ignition_shared::wire::Objective;
fn main() {
    let l = Lander::example();
    let s = ScpSettings { steps_per_segment: 4, w_ctcs: std::env::var("WL").map(|v| v.parse().unwrap()).unwrap_or(100.0), ..Default::default() };
    let init = guess::zero_control(&l, 41, [40.0, 40.0], s.steps_per_segment);
    let t = std::time::Instant::now();
    let out = solve(&l, &Goal::Objective(Objective::MinFuel), init, &s, &mut |r| {
        println!("it {:3} J={:12.6e} cand={:12.6e} dmax={:9.2e} r={:9.3e} rho={:7.3} {} step={:9.2e} sol={:.1}ms", r.iteration, r.cost, r.candidate_cost, r.max_defect, r.trust_weight, r.rho, if r.accepted {"A"} else {"R"}, r.step, r.solve_s*1e3);
    }).unwrap();
    println!("{:?} fuel={:.3} ign={:?} maxdef={:e} wall={:?}", out.status, out.solution.fuel(&l), out.solution.ignition_point(&l), out.solution.max_defect, t.elapsed());
    let r = lcvx::min_fuel(l.params(), 160).unwrap();
    println!("lcvx fuel {:.3} ign {:?}", r.fuel_kg, r.ignition_position_m);
}
