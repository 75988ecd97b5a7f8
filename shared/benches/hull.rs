//! Incremental hull insertion of points on a sphere (every point is a vertex,
//! the hull's worst case for size), and one Facet-sampler decision on a grown
//! reachable set.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use ignition_shared::reach::hull::{Hull, Point};
use ignition_shared::reach::sampler::{Expansion, Sampler, SamplerKind};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn sphere_points(n: usize, seed: u64) -> Vec<Point> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut points = Vec::with_capacity(n);
    while points.len() < n {
        let v: Point = [0, 1, 2].map(|_| 2.0 * rng.random::<f64>() - 1.0);
        let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if r > 1e-3 && r <= 1.0 {
            points.push(v.map(|c| 5e4 * c / r));
        }
    }
    points
}

fn insert_on_sphere(c: &mut Criterion) {
    let mut group = c.benchmark_group("hull_insert_sphere");
    group.sample_size(10);
    for n in [1_000, 10_000] {
        let points = sphere_points(n, 1);
        group.bench_with_input(BenchmarkId::from_parameter(n), &points, |b, points| {
            b.iter(|| {
                let mut hull = Hull::new();
                for &p in points {
                    hull.insert(p).unwrap();
                }
                black_box(hull.volume())
            })
        });
    }
    group.finish();
}

/// A Facet-sampler run on a unit ball with the exact support solver.
fn grown_ball(queries: usize) -> (Hull, Sampler) {
    let mut hull = Hull::from_points(&[[0.1, 0.2, -0.1]]).unwrap();
    let mut sampler = Sampler::new(SamplerKind::Facet, 1);
    for _ in 0..queries {
        let e = sampler.next(&hull).unwrap();
        let d = e.direction();
        hull.insert(d).unwrap();
        if let Expansion::Support { .. } = e {
            sampler.record_support(d, 1.0).unwrap();
        }
    }
    (hull, sampler)
}

fn facet_sampler_next(c: &mut Criterion) {
    let mut group = c.benchmark_group("facet_sampler_next");
    group.sample_size(10);
    for queries in [300, 1_000, 3_000] {
        let (hull, sampler) = grown_ball(queries);
        group.bench_with_input(BenchmarkId::from_parameter(queries), &hull, |b, hull| {
            let mut sampler = sampler.clone();
            b.iter(|| black_box(sampler.next(hull).unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, insert_on_sphere, facet_sampler_next);
criterion_main!(benches);
