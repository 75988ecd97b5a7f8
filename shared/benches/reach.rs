//! Reachability on the reference booster scenario: subproblem times, outcome
//! rates and hull volume against subproblem count for each sampler, from the
//! same initial solve and seed.
//!
//! `IGNITION_BENCH_SUBPROBLEMS=200 IGNITION_BENCH_THREADS=2 cargo bench -p ignition-shared --bench reach`
//! (`IGNITION_BENCH_SAMPLERS=dual`, `facet` or `random` runs one sampler). Runs are
//! deterministic for a seed and a lookahead (4 tasks per thread here), so the
//! first 200 subproblems of a 1,000-subproblem run are the 200-subproblem run.

mod common;

use common::summarize;
use ignition_shared::mission::Mission;
use ignition_shared::reach::engine::{run_reach, ReachConfig};
use ignition_shared::reach::sampler::SamplerKind;
use ignition_shared::scenario::Scenario;
use ignition_shared::wire::Objective;

fn main() {
    let env = |k: &str, d: usize| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let n = env("IGNITION_BENCH_SUBPROBLEMS", 200);
    let threads = env("IGNITION_BENCH_THREADS", 2);
    let scenario_name =
        std::env::var("IGNITION_BENCH_SCENARIO").unwrap_or_else(|_| "kerbin-rtls".into());
    let scenario = Scenario::bundled(&scenario_name).expect("bundled scenario");
    let mission = Mission::new(&scenario).expect("valid scenario");
    let mut finals = Vec::new();
    let samplers: Vec<SamplerKind> = match std::env::var("IGNITION_BENCH_SAMPLERS") {
        Ok(list) => list
            .split(',')
            .map(|s| {
                s.trim()
                    .parse()
                    .expect("sampler name: random, facet or dual")
            })
            .collect(),
        Err(_) => SamplerKind::ALL.to_vec(),
    };
    for sampler in samplers {
        let config = ReachConfig {
            iterations: n,
            sampler,
            seed: 1,
            threads,
            objective: Objective::MinFuel,
            lookahead: None,
            target_gap: None,
        };
        let run = run_reach(&mission, &config, &mut |p, _| {
            if p.done % 25 == 0 && p.done > 0 {
                eprintln!(
                    "  {} {}/{}: volume {:.4e} m^3, accepted {}, rejected {}",
                    sampler.name(),
                    p.done,
                    p.target,
                    p.volume_m3,
                    p.accepted,
                    p.rejected
                );
            }
        })
        .expect("reach run");
        let times: Vec<f64> = run.records.iter().skip(1).map(|r| r.wall_s).collect();
        let counts = run.outcome_counts();
        let total = (run.records.len() - 1).max(1) as f64;
        println!(
            "{} sampler, {scenario_name}, {n} subproblems on {threads} threads, {:.1} s wall:",
            sampler.name(),
            run.wall_s
        );
        println!("  subproblem s: {}", summarize(&times));
        for (k, v) in &counts {
            println!("  {k:<18} {v:>5} ({:.1}%)", 100.0 * *v as f64 / total);
        }
        for at in [50, 100, 200, 500, 1000] {
            if let Some(v) = run.volume_history.iter().find(|v| v.iteration == at) {
                println!(
                    "  volume after {at:>4} subproblems: {:.6e} m^3 (gap {:.4})",
                    v.volume_m3, v.gap
                );
            }
        }
        finals.push((sampler, run.hull().volume()));
    }
    let volume_of = |kind: SamplerKind| finals.iter().find(|(k, _)| *k == kind).map(|(_, v)| *v);
    if let (Some(random), Some(facet)) = (
        volume_of(SamplerKind::Random),
        volume_of(SamplerKind::Facet),
    ) {
        println!(
            "facet / random volume after {n} subproblems: {:.3}",
            facet / random
        );
    }
}
