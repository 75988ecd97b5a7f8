//! Cold SCP solves on the reference booster scenario, single core: whole
//! solve time and the per-iteration split (linearize / assemble+refill /
//! Clarabel). One warm-up solve, then `IGNITION_BENCH_REPEATS` (default 3).
//!
//! `cargo bench -p ignition-shared --bench scp`

mod common;

use common::summarize;
use ignition_shared::booster::Booster;
use ignition_shared::optim::{guess, solve, Goal, ScpSettings};
use ignition_shared::wire::Objective;

fn main() {
    let repeats: usize = std::env::var("IGNITION_BENCH_REPEATS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let booster = Booster::kerbin_reference();
    let settings = ScpSettings::default();
    for objective in [Objective::MinFuel, Objective::MinTime] {
        let mut walls = Vec::new();
        let mut lin = Vec::new();
        let mut asm = Vec::new();
        let mut qp = Vec::new();
        let mut iters = Vec::new();
        let mut last = None;
        for rep in 0..=repeats {
            let init = guess::zero_control(
                &booster,
                settings.nodes,
                [40.0, 40.0],
                settings.steps_per_segment,
            );
            let out = pool
                .install(|| {
                    solve(
                        &booster,
                        &Goal::Objective(objective),
                        init,
                        &settings,
                        &mut |_| {},
                    )
                })
                .expect("solve");
            if rep == 0 {
                continue; // warm-up
            }
            let h = &out.solution.history;
            walls.push(out.solution.wall_s);
            iters.push(h.len() as f64);
            lin.extend(
                h.iter()
                    .filter(|r| r.linearize_s > 1e-3)
                    .map(|r| r.linearize_s * 1e3),
            );
            asm.extend(h.iter().map(|r| r.assemble_s * 1e3));
            qp.extend(h.iter().map(|r| r.solve_s * 1e3));
            last = Some(out);
        }
        let out = last.expect("at least one repeat");
        let per_iter: Vec<f64> = walls.iter().zip(&iters).map(|(w, n)| w / n * 1e3).collect();
        println!("{objective:?}: status {:?}, {} iterations, fuel {:.1} kg, flight time {:.2} s, ignition point {:?}, max defect {:.2e}",
            out.status, out.solution.history.len(), out.solution.fuel(&booster), out.solution.flight_time(),
            out.solution.ignition_point(&booster).map(|v| (v * 10.0).round() / 10.0), out.solution.max_defect);
        println!("  cold solve wall s:          {}", summarize(&walls));
        println!("  wall per iteration ms:      {}", summarize(&per_iter));
        println!("  linearize ms (40 segments): {}", summarize(&lin));
        println!("  assemble + refill ms:       {}", summarize(&asm));
        println!("  Clarabel ms:                {}", summarize(&qp));
    }
}
