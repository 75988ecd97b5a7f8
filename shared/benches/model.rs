//! Model and linearization costs (issue 2): one dynamics evaluation with and
//! without derivatives, one segment with Jacobians, and the linearization of
//! a 41-node trajectory single-threaded and on 2 rayon threads.

use criterion::{criterion_group, criterion_main, Criterion};
use ignition_shared::booster::Booster;
use ignition_shared::integrate::segment::{linearize, Segment};
use ignition_shared::model::{Model, Phase};
use ignition_shared::optim::guess;
use ignition_shared::optim::linearize::linearize_all;
use num_dual::DualSVec64;
use std::hint::black_box;

const STEPS: usize = 10;

fn bench(c: &mut Criterion) {
    let b = Booster::kerbin_reference();
    let x = b.x0;
    let u = [0.02, -0.03, 0.7, 0.2, -0.1];
    let mut dx = [0.0; 11];
    let mut ct = [0.0; 6];
    c.bench_function("rates f64", |bn| {
        bn.iter(|| {
            b.rates(
                black_box(&x),
                black_box(&u),
                Phase::Powered,
                &mut dx,
                &mut ct,
            );
            black_box(dx[4])
        })
    });
    type D = DualSVec64<16>;
    let xd: Vec<D> = (0..11).map(|i| D::from_re(x[i]).derivative(i)).collect();
    let ud: Vec<D> = (0..5)
        .map(|j| D::from_re(u[j]).derivative(11 + j))
        .collect();
    let mut dxd = vec![D::from_re(0.0); 11];
    let mut ctd = vec![D::from_re(0.0); 6];
    c.bench_function("rates with derivatives (dual, 16 directions)", |bn| {
        bn.iter(|| {
            b.rates(
                black_box(&xd),
                black_box(&ud),
                Phase::Powered,
                &mut dxd,
                &mut ctd,
            );
            black_box(dxd[4])
        })
    });
    let seg = Segment {
        x: &x,
        u0: &u,
        u1: &u,
        dilation: 40.0,
        phase: Phase::Powered,
        dtau: 0.025,
        steps: STEPS,
    };
    c.bench_function("segment with Jacobian (10 RK4 steps)", |bn| {
        bn.iter(|| black_box(linearize::<_, 22>(&b, black_box(&seg))))
    });
    let it = guess::zero_control(&b, 41, [40.0, 40.0], STEPS);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        c.bench_function(&format!("linearize 41 nodes, {threads} thread(s)"), |bn| {
            bn.iter(|| pool.install(|| black_box(linearize_all(&b, black_box(&it), STEPS))))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_secs(1)).measurement_time(std::time::Duration::from_secs(4));
    targets = bench
}
criterion_main!(benches);
