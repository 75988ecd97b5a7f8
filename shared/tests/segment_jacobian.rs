#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! The shooting map's dual-number Jacobians against central finite
//! differences, over the flight envelope, and the map's accuracy against the
//! tight adaptive integrator.

use ignition_shared::booster::{aero, Booster};
use ignition_shared::integrate::dopri::{integrate, Tolerance};
use ignition_shared::integrate::segment::{linearize, linearize_stagewise, propagate, Segment};
use ignition_shared::model::{Model, Phase};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ND: usize = 22;

/// A state with chosen altitude, speed, flight-path direction, angle of
/// attack (deg) and rates.
fn state(
    b: &Booster,
    h: f64,
    speed: f64,
    dir: [f64; 3],
    alpha_deg: f64,
    rng: &mut ChaCha8Rng,
) -> [f64; 11] {
    let n = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
    let vhat = dir.map(|v| v / n);
    // Attitude with the tail along the velocity: tail = -R e_z, R e_z = (sb, -sa cb, ca cb).
    let nose = vhat.map(|v| -v);
    let theta2 = nose[0].asin();
    let theta1 = (-nose[1]).atan2(nose[2]);
    // Tilt by alpha about a random axis through theta offsets.
    let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let a = alpha_deg.to_radians();
    let mut x = [
        rng.random_range(b.vehicle.m_dry_kg..b.vehicle.m_wet_kg),
        rng.random_range(-2000.0..2000.0),
        rng.random_range(-2000.0..2000.0),
        h,
        vhat[0] * speed,
        vhat[1] * speed,
        vhat[2] * speed,
        theta1 + a * phi.cos(),
        theta2 + a * phi.sin(),
        rng.random_range(-0.1..0.1),
        rng.random_range(-0.1..0.1),
    ];
    // Altitude is spherical: correct z so that h is the altitude.
    let r = b.planet.radius_m;
    let horiz2 = x[1] * x[1] + x[2] * x[2];
    x[3] = ((r + h).powi(2) - horiz2).sqrt() - r;
    x
}

fn speed_of_sound(b: &Booster, h: f64) -> f64 {
    b.atmosphere.air(&b.data, h).speed_of_sound
}

#[test]
fn segment_jacobians_match_central_differences() {
    let b = Booster::kerbin_reference();
    let scale: Vec<f64> = b
        .state_scale()
        .into_iter()
        .chain(b.control_scale())
        .chain(b.control_scale())
        .chain([b.dilation_scale()])
        .collect();
    let row_scale: Vec<f64> = b.state_scale().into_iter().chain([1.0; 6]).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(2025);
    let mach_breaks = [0.7, 0.9, 1.05, 1.2, 1.5, 2.0];
    let mut cases = Vec::new();
    for i in 0..60 {
        let h = rng.random_range(800.0..19_000.0);
        let a_s = speed_of_sound(&b, h);
        let speed = match i % 4 {
            // Mach just either side of a table break.
            0 => {
                a_s * (mach_breaks[i / 4 % mach_breaks.len()]
                    + if i % 8 == 0 { 2e-3 } else { -2e-3 })
            }
            _ => rng.random_range(60.0..900.0),
        };
        let alpha = match i % 5 {
            0 => rng.random_range(0.01..0.09), // below 0.1 deg
            1 => rng.random_range(31.0..33.3), // near the table's end
            _ => rng.random_range(0.5..20.0),
        };
        let dir = [
            rng.random_range(-0.3..0.3),
            rng.random_range(-0.6..0.6),
            -rng.random_range(0.3..1.0),
        ];
        let x = state(&b, h, speed, dir, alpha, &mut rng);
        let phase = if i % 2 == 0 {
            Phase::Aero
        } else {
            Phase::Powered
        };
        let mut thrust = || {
            let mag = rng.random_range(0.55..0.95);
            let tilt = rng.random_range(0.0..0.15f64);
            let az = rng.random_range(0.0..std::f64::consts::TAU);
            [
                mag * tilt.sin() * az.cos(),
                mag * tilt.sin() * az.sin(),
                mag * tilt.cos(),
            ]
        };
        let (t0, t1) = (thrust(), thrust());
        let u0 = [
            t0[0],
            t0[1],
            t0[2],
            rng.random_range(-0.6..0.6),
            rng.random_range(-0.6..0.6),
        ];
        let u1 = [
            t1[0],
            t1[1],
            t1[2],
            rng.random_range(-0.6..0.6),
            rng.random_range(-0.6..0.6),
        ];
        let dil = rng.random_range(20.0..50.0);
        cases.push((x, u0, u1, dil, phase));
    }
    let mut worst: f64 = 0.0;
    for (n, (x, u0, u1, dil, phase)) in cases.iter().enumerate() {
        let seg = Segment {
            x,
            u0,
            u1,
            dilation: *dil,
            phase: *phase,
            dtau: 1.0 / 40.0,
            steps: 8,
        };
        let map = linearize::<_, ND>(&b, &seg);
        // The optimizer's stage-wise variational form must be the same map:
        // identical end state, Jacobian equal to rounding.
        let all: Vec<usize> = (0..ND).collect();
        let stagewise = linearize_stagewise::<_, 16>(&b, &seg, &all);
        assert_eq!(stagewise.end, map.end, "case {n}: stage-wise end state");
        for (i, (a, e)) in stagewise.jac.iter().zip(&map.jac).enumerate() {
            assert!(
                (a - e).abs() <= 1e-11 * e.abs().max(1.0),
                "case {n}: stage-wise Jacobian entry {i}: {a:e} vs {e:e}"
            );
        }
        let mut p: Vec<f64> = x
            .iter()
            .chain(u0.iter())
            .chain(u1.iter())
            .copied()
            .collect();
        p.push(*dil);
        let end = |p: &[f64]| {
            let s = Segment {
                x: &p[..11],
                u0: &p[11..16],
                u1: &p[16..21],
                dilation: p[21],
                phase: *phase,
                dtau: 1.0 / 40.0,
                steps: 8,
            };
            propagate(&b, &s)
        };
        assert!(
            map.end.iter().all(|v| v.is_finite()),
            "case {n}: non-finite end state"
        );
        for c in 0..ND {
            // The finite-difference reference is only as good as its step:
            // truncation grows with it, rounding and the chance of straddling
            // a table breakpoint (the map is piecewise smooth, where the exact
            // derivative is one of the one-sided ones) shrink with it. Each
            // entry is compared with the best of three steps.
            let mut col_norm: f64 = 0.0;
            let mut row_err = [f64::INFINITY; 17];
            for rel_step in [1e-5, 1e-6, 1e-7] {
                let h = rel_step * scale[c];
                let mut pp = p.clone();
                pp[c] += h;
                let mut pm = p.clone();
                pm[c] -= h;
                let (ep, em) = (end(&pp), end(&pm));
                let e0 = &map.end;
                for r in 0..17 {
                    let s = scale[c] / row_scale[r];
                    let central = (ep[r] - em[r]) / (2.0 * h) * s;
                    let forward = (ep[r] - e0[r]) / h * s;
                    let backward = (e0[r] - em[r]) / h * s;
                    let an = map.jac[r * ND + c] * s;
                    col_norm = col_norm.max(an.abs()).max(central.abs());
                    let err = (central - an)
                        .abs()
                        .min((forward - an).abs())
                        .min((backward - an).abs());
                    row_err[r] = row_err[r].min(err);
                }
            }
            let col_err = row_err.iter().fold(0.0f64, |a, b| a.max(*b));
            let rel = col_err / col_norm.max(1e-6);
            worst = worst.max(rel);
            assert!(
                rel <= 1e-5,
                "case {n} column {c}: relative error {rel:e} (column norm {col_norm:e})"
            );
        }
    }
    println!(
        "worst column relative error over {} states: {worst:e}",
        cases.len()
    );
}

#[test]
fn no_nan_in_jacobians_at_rest_and_at_zero_alpha() {
    let b = Booster::kerbin_reference();
    let mut x = b.x0; // alpha = 0 exactly
    for speed_case in 0..3 {
        match speed_case {
            1 => {
                x[4] = 0.0;
                x[5] = 0.0;
                x[6] = -1e-3;
            }
            2 => {
                x[4] = 0.0;
                x[5] = 0.0;
                x[6] = -300.0;
                x[7] = 0.0;
                x[8] = 0.0;
            }
            _ => {}
        }
        for phase in [Phase::Aero, Phase::Powered] {
            let u = [0.0, 0.0, 0.7, 0.1, -0.1];
            let seg = Segment {
                x: &x,
                u0: &u,
                u1: &u,
                dilation: 40.0,
                phase,
                dtau: 0.025,
                steps: 8,
            };
            let m = linearize::<_, ND>(&b, &seg);
            assert!(
                m.end.iter().chain(m.jac.iter()).all(|v| v.is_finite()),
                "case {speed_case} {phase:?}"
            );
        }
    }
    // Exactly zero alpha gives zero lift and moment.
    let rot = aero::attitude([b.x0[7], b.x0[8]]);
    let tail = [-rot[0][2], -rot[1][2], -rot[2][2]];
    let v = [b.x0[4], b.x0[5], b.x0[6]];
    assert!(aero::angle_deg(tail, v).abs() < 1e-6);
}

/// End state of the shooting map against the adaptive DP5 integration of the
/// same control history over the whole zero-control guess and a thrusting
/// profile: relative agreement in scaled units.
/// Steps per segment at which the map meets the 1e-6 accuracy target (the
/// benchmark and the reference scenario use the same count).
pub const ACCURATE_STEPS: usize = 10;

#[test]
fn shooting_map_agrees_with_the_adaptive_integrator() {
    for steps in [8, ACCURATE_STEPS] {
        let (worst, worst_rate) = shooting_error(steps);
        println!("{steps} steps: worst per-segment relative error of m, r, v, theta (scaled) {worst:e}; worst rate error {worst_rate:e} rad/s");
        if steps == ACCURATE_STEPS {
            assert!(
                worst <= 1e-6,
                "shooting map vs adaptive integrator: {worst:e}"
            );
            assert!(
                worst_rate <= 1e-4,
                "angular rate error {worst_rate:e} rad/s"
            );
        }
    }
}

fn shooting_error(steps: usize) -> (f64, f64) {
    let b = Booster::kerbin_reference();
    let scale: Vec<f64> = b.state_scale();
    let nodes = 41;
    let mut worst: f64 = 0.0;
    let mut worst_rate: f64 = 0.0;
    for profile in 0..2 {
        let u: Vec<[f64; 5]> = (0..nodes)
            .map(|k| {
                if profile == 1 && k >= 20 {
                    [0.02, -0.03, 0.6 + 0.01 * (k - 20) as f64, 0.2, -0.1]
                } else {
                    [0.0, 0.0, 0.0, 0.1 * (k as f64 * 0.3).sin(), 0.0]
                }
            })
            .collect();
        let mut x_rk = b.x0.to_vec();
        let mut x_dp = b.x0.to_vec();
        let mut ctcs = vec![0.0; 6];
        for k in 0..nodes - 1 {
            let phase = if k < 20 { Phase::Aero } else { Phase::Powered };
            let seg = Segment {
                x: &x_rk,
                u0: &u[k],
                u1: &u[k + 1],
                dilation: 40.0,
                phase,
                dtau: 0.025,
                steps,
            };
            let end = propagate(&b, &seg);
            x_rk = end[..11].to_vec();
            let (u0, u1) = (u[k], u[k + 1]);
            integrate(
                |lam, y, dy| {
                    let uu: Vec<f64> = (0..5).map(|j| u0[j] * (1.0 - lam) + u1[j] * lam).collect();
                    b.rates(y, &uu, phase, dy, &mut ctcs);
                    dy.iter_mut().for_each(|v| *v *= 40.0 * 0.025);
                },
                0.0,
                1.0,
                &mut x_dp,
                Tolerance {
                    rtol: 1e-12,
                    atol: 1e-12,
                    max_steps: 1_000_000,
                },
            )
            .unwrap();
            // Mass, position, velocity and attitude: relative in scaled units.
            let err: f64 = (0..9)
                .map(|i| ((x_rk[i] - x_dp[i]) / scale[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            let norm: f64 = (0..9)
                .map(|i| (x_dp[i] / scale[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            worst = worst.max(err / norm);
            // Rates: the moment tables' breakpoints cost RK4 its order there;
            // bounded absolutely.
            worst_rate = worst_rate.max(
                (9..11)
                    .map(|i| (x_rk[i] - x_dp[i]).abs())
                    .fold(0.0, f64::max),
            );
            // Restart each segment from the same state so errors do not compound.
            x_rk = x_dp.clone();
        }
    }
    (worst, worst_rate)
}
