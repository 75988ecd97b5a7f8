//! Cost per result of the reachability bookkeeping (hull insertion, support
//! record, gap, next expansion) against the number of points, without
//! solving trajectories: each sampler is fed by a synthetic booster-sized
//! set (`reach::synthetic`), and the stored points of a real run can be
//! replayed in their recorded order.
//!
//! `cargo bench --bench sampler_cost`; sizes from the environment:
//! IGNITION_BENCH_POINTS (results per run, default 100000),
//! IGNITION_BENCH_SAMPLERS (default `random,facet,dual`),
//! IGNITION_BENCH_REPEATS (runs per sampler, different seeds, default 1),
//! IGNITION_BENCH_REPLAY (a `points.csv` of `ignition reach --out`, replayed
//! after the synthetic runs; default the stored 1,000-subproblem booster run
//! `benches/data/kerbin-rtls-facet-seed1-1000.points.csv`, `none` for none),
//! IGNITION_BENCH_OUT (directory for
//! `sampler_cost.csv` and `sampler_cost.png`, default `target/bench`).
//!
//! Resident memory is printed every 10,000 results (run one sampler per
//! process, `IGNITION_BENCH_SAMPLERS=facet`, to read it as the memory of
//! one job's hull and sampler).
//!
//! Reported per window of 500 results: the median and the mean cost per
//! result (a stretch of expensive results shows in the mean), with the
//! median over the run so far at 1,000, 10,000 and 100,000 results.

mod common;

use ignition::plots;
use ignition_shared::reach::hull::Hull;
use ignition_shared::reach::sampler::{Expansion, Sampler, SamplerKind};
use ignition_shared::reach::synthetic::{SyntheticAnswer, SyntheticSet};
use std::path::PathBuf;
use std::time::Instant;

const WINDOW: usize = 500;

fn env_or(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Per-result seconds of one run.
struct Run {
    label: String,
    costs: Vec<f64>,
    /// Volume as printed: relative to the exact set (synthetic) or in m^3.
    volume: String,
    vertices: usize,
    gap: f64,
}

/// One result applied as the engine and the server apply it, then the next
/// expansion planned: the cost the issue bounds.
fn apply_and_plan(
    hull: &mut Hull,
    sampler: &mut Sampler,
    expansion: &Expansion,
    answer: SyntheticAnswer,
) -> (f64, Expansion) {
    let start = Instant::now();
    if let SyntheticAnswer::Accepted {
        point,
        support_value,
        support_normal,
    } = answer
    {
        hull.insert(point).expect("finite point");
        match (expansion, support_value, support_normal) {
            (Expansion::Support { direction, .. }, Some(v), _) => sampler
                .record_support(*direction, v)
                .expect("unit direction"),
            (Expansion::Ray { .. }, _, Some(n)) if sampler.kind().records_ray_planes() => {
                let value = n[0] * point[0] + n[1] * point[1] + n[2] * point[2];
                sampler.record_support(n, value).expect("unit normal")
            }
            _ => {}
        }
    }
    std::hint::black_box(sampler.gap(hull).expect("gap"));
    std::hint::black_box(hull.volume());
    let next = sampler.next(hull).expect("next expansion");
    (start.elapsed().as_secs_f64(), next)
}

fn synthetic_run(kind: SamplerKind, seed: u64, n: usize) -> Run {
    eprintln!(
        "  {kind} seed {seed}: resident memory before {:.1} MiB",
        common::rss_mib("self")
    );
    let mut set = SyntheticSet::booster_like(seed);
    let mut hull = Hull::new();
    hull.insert(set.initial_point()).expect("finite");
    let mut sampler = Sampler::new(kind, seed);
    let mut expansion = sampler.next(&hull).expect("first expansion");
    let mut costs = Vec::with_capacity(n);
    let started = Instant::now();
    for i in 0..n {
        let answer = set.answer(&expansion);
        let (cost, next) = apply_and_plan(&mut hull, &mut sampler, &expansion, answer);
        costs.push(cost);
        expansion = next;
        if (i + 1) % 10_000 == 0 {
            eprintln!(
                "  {kind} seed {seed}: {} results, {:.1} s, {} vertices, resident memory {:.1} MiB",
                i + 1,
                started.elapsed().as_secs_f64(),
                hull.vertex_count(),
                common::rss_mib("self")
            );
        }
    }
    Run {
        label: format!("{kind}, synthetic, seed {seed}"),
        volume: format!("{:.4} of the exact set", hull.volume() / set.volume()),
        vertices: hull.vertex_ids().len(),
        gap: sampler.gap(&hull).expect("gap"),
        costs,
    }
}

/// Replays a `points.csv` (columns as `ignition reach` writes them): each
/// accepted point is inserted in order and support values recorded; the
/// sampler plans a next expansion after each (its choice is not followed).
fn replay_run(path: &str, kind: SamplerKind) -> Run {
    let text = std::fs::read_to_string(path).expect("readable points.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let (ox, oy, oz) = (
        col("x_m").expect("x_m column"),
        col("y_m").expect("y_m column"),
        col("z_m").expect("z_m column"),
    );
    let outcome = col("outcome").expect("outcome column");
    let kind_col = col("kind").expect("kind column");
    let dir = [
        col("dir_x").expect("dir_x column"),
        col("dir_y").expect("dir_y column"),
        col("dir_z").expect("dir_z column"),
    ];
    let mut hull = Hull::new();
    let mut sampler = Sampler::new(kind, 1);
    let mut costs = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f[outcome] != "accepted" {
            continue;
        }
        let p = [ox, oy, oz].map(|k| f[k].parse::<f64>().expect("coordinate"));
        let start = Instant::now();
        hull.insert(p).expect("finite point");
        if f[kind_col] == "support" {
            // A support subproblem's value is direction · r(1/2).
            let d = dir.map(|k| f[k].parse::<f64>().expect("direction"));
            let value = d[0] * p[0] + d[1] * p[1] + d[2] * p[2];
            sampler.record_support(d, value).expect("unit direction");
        }
        std::hint::black_box(sampler.gap(&hull).expect("gap"));
        std::hint::black_box(hull.volume());
        std::hint::black_box(sampler.next(&hull).expect("next"));
        costs.push(start.elapsed().as_secs_f64());
    }
    Run {
        label: format!(
            "{kind}, replay of {}",
            std::path::Path::new(path)
                .file_name()
                .map_or(path.into(), |n| n.to_string_lossy())
        ),
        volume: format!("{:.4e} m^3", hull.volume()),
        vertices: hull.vertex_ids().len(),
        gap: sampler.gap(&hull).expect("gap"),
        costs,
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let n = env_or("IGNITION_BENCH_POINTS", 100_000);
    let repeats = env_or("IGNITION_BENCH_REPEATS", 1) as u64;
    let samplers: Vec<SamplerKind> = std::env::var("IGNITION_BENCH_SAMPLERS")
        .unwrap_or_else(|_| "random,facet,dual".into())
        .split(',')
        .map(|s| {
            s.trim()
                .parse()
                .expect("sampler name: random, facet or dual")
        })
        .collect();
    let out = PathBuf::from(
        std::env::var("IGNITION_BENCH_OUT").unwrap_or_else(|_| "target/bench".into()),
    );
    std::fs::create_dir_all(&out).expect("output directory");
    // Warm-up: a short run of each sampler.
    for &kind in &samplers {
        synthetic_run(kind, 99, 2_000.min(n));
    }
    let mut runs = Vec::new();
    for &kind in &samplers {
        for seed in 1..=repeats {
            runs.push(synthetic_run(kind, seed, n));
        }
    }
    let replay = std::env::var("IGNITION_BENCH_REPLAY").unwrap_or_else(|_| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/benches/data/kerbin-rtls-facet-seed1-1000.points.csv"
        )
        .into()
    });
    if replay != "none" {
        for &kind in &samplers {
            runs.push(replay_run(&replay, kind));
        }
    }
    let mut csv = String::from("run,results,window_median_us,window_mean_us\n");
    for run in &runs {
        println!("\n{}", run.label);
        println!(
            "  final: {} vertices, volume {}, gap {:.3e}",
            run.vertices, run.volume, run.gap
        );
        println!("  | results | median so far | window median | window mean | worst window mean |");
        println!("  |---|---|---|---|---|");
        let mut worst = 0.0f64;
        for (w, chunk) in run.costs.chunks(WINDOW).enumerate() {
            let mean = chunk.iter().sum::<f64>() / chunk.len() as f64;
            let med = median(&mut chunk.to_vec());
            worst = worst.max(mean);
            let end = w * WINDOW + chunk.len();
            csv.push_str(&format!(
                "{},{},{:.2},{:.2}\n",
                run.label,
                end,
                med * 1e6,
                mean * 1e6
            ));
            if [1_000, 10_000, 100_000].contains(&end) || end == run.costs.len() {
                let so_far = median(&mut run.costs[..end].to_vec());
                println!(
                    "  | {end} | {:.1} us | {:.1} us | {:.1} us | {:.1} us |",
                    so_far * 1e6,
                    med * 1e6,
                    mean * 1e6,
                    worst * 1e6
                );
            }
        }
    }
    std::fs::write(out.join("sampler_cost.csv"), csv).expect("csv written");
    let series: Vec<(String, Vec<(f64, f64)>)> = runs
        .iter()
        .map(|run| {
            let points = run
                .costs
                .chunks(WINDOW)
                .enumerate()
                .map(|(w, chunk)| {
                    let mean = chunk.iter().sum::<f64>() / chunk.len() as f64;
                    ((w * WINDOW + chunk.len()) as f64, mean * 1e6)
                })
                .collect();
            (run.label.clone(), points)
        })
        .collect();
    let png = out.join("sampler_cost.png");
    plots::cost_per_result(&png, &series).expect("figure written");
    println!(
        "\nwrote {} and {}",
        out.join("sampler_cost.csv").display(),
        png.display()
    );
}
