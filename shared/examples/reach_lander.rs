use ignition_shared::mission::Mission;
use ignition_shared::reach::engine::{run_reach, ReachConfig};
use ignition_shared::reach::sampler::SamplerKind;
use ignition_shared::scenario::Scenario;
use ignition_shared::wire::Objective;
fn main() {
    let sc = Scenario::bundled("lander-3dof").unwrap();
    let mission = Mission::new(&sc).unwrap();
    let cfg = ReachConfig {
        iterations: 20,
        sampler: SamplerKind::Facet,
        seed: 1,
        threads: 2,
        objective: Objective::MinFuel,
    };
    let run = run_reach(&mission, &cfg, &mut |p, r| {
        println!(
            "{}/{} acc {} rej {} vol {:.3e} gap {:.3} {:?} {:?} it={} {:.2}s {:?}",
            p.done,
            p.target,
            p.accepted,
            p.rejected,
            p.volume_m3,
            p.gap,
            r.outcome,
            r.point,
            r.scp_iterations,
            r.wall_s,
            r.message
        )
    })
    .unwrap();
    println!("{:?}", run.outcome_counts());
}
