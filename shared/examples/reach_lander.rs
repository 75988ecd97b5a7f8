//! Volume growth of the lander's hull against subproblem count (convex case).
use ignition_shared::mission::Mission;
use ignition_shared::reach::engine::{run_reach, ReachConfig};
use ignition_shared::reach::sampler::SamplerKind;
use ignition_shared::scenario::Scenario;
use ignition_shared::wire::Objective;
fn main() {
    let Scenario::Lander(mut l) = Scenario::bundled("lander-3dof").unwrap() else {
        panic!()
    };
    if std::env::var("NODES_ONLY").is_ok() {
        l.thrust_min_ctcs_scale = 0.0;
    }
    if let Ok(t) = std::env::var("TOL") {
        l.optimizer.tol_reach = t.parse().unwrap();
        l.optimizer.tol_decrease = t.parse().unwrap();
        l.optimizer.reach_max_iterations = 200;
    }
    let sc = Scenario::Lander(l);
    let mission = Mission::new(&sc).unwrap();
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(400);
    let sampler: SamplerKind = std::env::args()
        .nth(2)
        .unwrap_or("facet".into())
        .parse()
        .unwrap();
    let cfg = ReachConfig {
        iterations: n,
        sampler,
        seed: 7,
        threads: 2,
        objective: Objective::MinFuel,
        lookahead: None,
        target_gap: None,
    };
    let run = run_reach(&mission, &cfg, &mut |p, _| {
        if p.done % 20 == 0 {
            println!(
                "{} {:.6e} gap {:.4} acc {} rej {} t {:.0}s",
                p.done, p.volume_m3, p.gap, p.accepted, p.rejected, p.elapsed_s
            )
        }
    })
    .unwrap();
    println!("{:?}", run.outcome_counts());
}
