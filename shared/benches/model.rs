//! Model and linearization costs (issue 2): one dynamics evaluation with and
//! without derivatives, one segment with Jacobians (all columns pushed through
//! RK4, and the stage-wise variational form the optimizer uses), and the
//! linearization of a 41-node trajectory single-threaded and on 2 rayon
//! threads. Each figure: 1 s warm-up, then 30 samples of about 0.15 s; a
//! sample is the mean time per call over its batch. Printed as median, min
//! and max over samples.

mod common;

use ignition_shared::booster::Booster;
use ignition_shared::integrate::segment::{linearize, linearize_stagewise, Segment};
use ignition_shared::model::{Model, Phase};
use ignition_shared::optim::guess;
use ignition_shared::optim::linearize::linearize_all;
use num_dual::DualSVec64;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// Steps per segment at which the shooting map meets 1e-6 (the scenario
/// default).
const STEPS: usize = 10;
const SAMPLES: usize = 30;

/// Seconds per call: median, min, max over samples.
fn measure(name: &str, mut f: impl FnMut()) {
    let warm = Instant::now();
    let mut calls = 0u64;
    while warm.elapsed() < Duration::from_secs(1) {
        f();
        calls += 1;
    }
    let per_call = warm.elapsed().as_secs_f64() / calls as f64;
    let batch = ((0.15 / per_call).ceil() as u64).max(1);
    let samples: Vec<f64> = (0..SAMPLES)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..batch {
                f();
            }
            t.elapsed().as_secs_f64() / batch as f64
        })
        .collect();
    let s = common::summarize(&samples);
    let (unit, k) = if s.median < 1e-6 {
        ("ns", 1e9)
    } else if s.median < 1e-3 {
        ("us", 1e6)
    } else {
        ("ms", 1e3)
    };
    println!(
        "{name:<58} median {:>9.3} {unit} (min {:.3}, max {:.3}; {SAMPLES} samples of {batch})",
        s.median * k,
        s.min * k,
        s.max * k
    );
}

fn main() {
    let b = Booster::kerbin_reference();
    let x = b.x0;
    let u = [0.02, -0.03, 0.7, 0.2, -0.1];
    let mut dx = [0.0; 11];
    let mut ct = [0.0; 6];
    measure("rates f64", || {
        b.rates(
            black_box(&x),
            black_box(&u),
            Phase::Powered,
            &mut dx,
            &mut ct,
        );
        black_box(dx[4]);
    });
    type D = DualSVec64<16>;
    let xd: Vec<D> = (0..11).map(|i| D::from_re(x[i]).derivative(i)).collect();
    let ud: Vec<D> = (0..5)
        .map(|j| D::from_re(u[j]).derivative(11 + j))
        .collect();
    let mut dxd = vec![D::from_re(0.0); 11];
    let mut ctd = vec![D::from_re(0.0); 6];
    measure("rates with derivatives (dual, 16 directions)", || {
        b.rates(
            black_box(&xd),
            black_box(&ud),
            Phase::Powered,
            &mut dxd,
            &mut ctd,
        );
        black_box(dxd[4]);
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
    measure("segment, 22 columns through RK4 (10 steps)", || {
        black_box(linearize::<_, 22>(&b, black_box(&seg)));
    });
    let all: Vec<usize> = (0..22).collect();
    measure(
        "segment, stage-wise variational (10 steps, 16-wide)",
        || {
            black_box(linearize_stagewise::<_, 16>(&b, black_box(&seg), &all));
        },
    );
    let it = guess::zero_control(&b, 41, [40.0, 40.0], STEPS);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("rayon pool");
        measure(
            &format!("linearize 41 nodes (40 segments), {threads} thread(s)"),
            || {
                pool.install(|| black_box(linearize_all(&b, black_box(&it), STEPS)));
            },
        );
    }
}
