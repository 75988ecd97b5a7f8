#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! The lander's equations: exact derivatives against finite differences,
//! finiteness at zero thrust and speed, and the Model bookkeeping.

use ignition_shared::env::G0;
use ignition_shared::lander::{ix, Lander, LanderParams, CTCS_THRUST_MIN_SCALE};
use ignition_shared::model::{Model, Phase};
use num_dual::DualSVec64;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const NZ: usize = ix::NX + ix::NU;
const NOUT: usize = ix::NX + 1;

fn eval_f64(l: &Lander, z: &[f64; NZ], phase: Phase) -> [f64; NOUT] {
    let mut dx = [0.0; ix::NX];
    let mut c = [0.0; 1];
    l.rates(&z[..ix::NX], &z[ix::NX..], phase, &mut dx, &mut c);
    let mut out = [0.0; NOUT];
    out[..ix::NX].copy_from_slice(&dx);
    out[ix::NX] = c[0];
    out
}

fn jacobian_dual(l: &Lander, z: &[f64; NZ], phase: Phase) -> [[f64; NZ]; NOUT] {
    let zd: Vec<DualSVec64<NZ>> = (0..NZ)
        .map(|i| DualSVec64::from_re(z[i]).derivative(i))
        .collect();
    let zero = DualSVec64::<NZ>::from_re(0.0);
    let mut dx = [zero; ix::NX];
    let mut c = [zero; 1];
    l.rates(&zd[..ix::NX], &zd[ix::NX..], phase, &mut dx, &mut c);
    let mut jac = [[0.0; NZ]; NOUT];
    for (row, y) in dx.iter().chain(c.iter()).enumerate() {
        let g = y.eps.unwrap_generic(nalgebra::Const::<NZ>, nalgebra::U1);
        for (j, gj) in g.iter().enumerate() {
            jac[row][j] = *gj;
        }
    }
    jac
}

/// Random (x, u) with |T| kept away from the CTCS kink at rho_min.
fn random_point(l: &Lander, rng: &mut ChaCha8Rng) -> [f64; NZ] {
    let p = l.params();
    let mut z = [0.0; NZ];
    z[ix::M] = rng.random_range(p.m_dry_kg..p.m_wet_kg);
    for i in 0..3 {
        z[ix::R + i] = rng.random_range(-2000.0..2000.0);
        z[ix::V + i] = rng.random_range(-100.0..100.0);
        z[ix::NX + ix::A + i] = rng.random_range(-8.0..8.0);
    }
    let dir: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
    let n = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
    let mag = if rng.random::<bool>() {
        rng.random_range(0.1..0.8) * p.thrust_min_n
    } else {
        rng.random_range(1.2 * p.thrust_min_n..p.thrust_max_n)
    };
    for i in 0..3 {
        z[ix::NX + ix::T + i] = mag * dir[i] / n;
    }
    z
}

#[test]
fn rates_match_central_finite_differences() {
    let l = Lander::example();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let typical: [f64; NZ] = [
        1e3, 1e3, 1e3, 1e3, 10.0, 10.0, 10.0, 1.0, 1.0, 1.0, 1e4, 1e4, 1e4,
    ];
    let mut worst = 0.0f64;
    for _ in 0..20 {
        let z = random_point(&l, &mut rng);
        for phase in [Phase::Aero, Phase::Powered] {
            let jd = jacobian_dual(&l, &z, phase);
            for j in 0..NZ {
                let h = 1e-6 * typical[j].max(z[j].abs());
                let (mut zp, mut zm) = (z, z);
                zp[j] += h;
                zm[j] -= h;
                let (fp, fm) = (eval_f64(&l, &zp, phase), eval_f64(&l, &zm, phase));
                for row in 0..NOUT {
                    let fd = (fp[row] - fm[row]) / (2.0 * h);
                    // Relative to the row's largest sensitivity, in the
                    // input's typical units, so that exact zeros compare too.
                    let row_scale = (0..NZ)
                        .map(|c| jd[row][c].abs() * typical[c])
                        .fold(0.0, f64::max)
                        .max(1e-300);
                    let err = (jd[row][j] - fd).abs() * typical[j] / row_scale;
                    if jd[row].iter().any(|v| *v != 0.0) || fd != 0.0 {
                        worst = worst.max(err);
                        assert!(
                            err <= 1e-6,
                            "{phase:?} row {row} col {j}: dual {} fd {fd} (rel {err:e})",
                            jd[row][j]
                        );
                    }
                }
            }
        }
    }
    eprintln!("worst relative Jacobian error vs central differences: {worst:e}");
}

#[test]
fn rates_have_the_stated_closed_form() {
    let l = Lander::example();
    let p = l.params();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..20 {
        let z = random_point(&l, &mut rng);
        let m = z[ix::M];
        let t: [f64; 3] = std::array::from_fn(|i| z[ix::NX + ix::T + i]);
        let a: [f64; 3] = std::array::from_fn(|i| z[ix::NX + ix::A + i]);
        let tn = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
        let aero = eval_f64(&l, &z, Phase::Aero);
        let pow = eval_f64(&l, &z, Phase::Powered);
        assert_eq!(aero[ix::M], 0.0);
        assert_eq!(aero[ix::NX], 0.0);
        assert!((pow[ix::M] + tn / (G0 * p.isp_s)).abs() <= 1e-12 * tn);
        let hinge =
            ((p.thrust_min_n - tn).max(0.0) * CTCS_THRUST_MIN_SCALE / p.thrust_max_n).powi(2);
        assert!((pow[ix::NX] - hinge).abs() <= 1e-12 * hinge.max(1.0));
        for i in 0..3 {
            assert_eq!(aero[ix::R + i], z[ix::V + i]);
            assert_eq!(pow[ix::R + i], z[ix::V + i]);
            assert!((aero[ix::V + i] - (p.gravity_m_s2[i] + a[i])).abs() < 1e-12);
            assert!((pow[ix::V + i] - (p.gravity_m_s2[i] + t[i] / m)).abs() < 1e-12);
        }
    }
}

#[test]
fn rates_and_derivatives_are_finite_at_zero_thrust_and_speed() {
    let l = Lander::example();
    let mut z = [0.0; NZ];
    z[ix::M] = 1800.0;
    z[ix::R + 2] = 100.0;
    for phase in [Phase::Aero, Phase::Powered] {
        let f = eval_f64(&l, &z, phase);
        assert!(f.iter().all(|v| v.is_finite()), "{phase:?}: {f:?}");
        let jd = jacobian_dual(&l, &z, phase);
        assert!(jd.iter().flatten().all(|v| v.is_finite()), "{phase:?}");
    }
    // At T = 0 on the powered phase the vehicle falls freely and the
    // minimum-thrust integrand is at its largest, S^2 (rho_min/rho_max)^2.
    let f = eval_f64(&l, &z, Phase::Powered);
    let p = l.params();
    assert_eq!(f[ix::V + 2], p.gravity_m_s2[2]);
    let expect = (CTCS_THRUST_MIN_SCALE * p.thrust_min_n / p.thrust_max_n).powi(2);
    assert!((f[ix::NX] - expect).abs() < 1e-12 * expect);
}

#[test]
fn model_bookkeeping_matches_params() {
    let mut p = LanderParams::example();
    let l = Lander::new(p.clone()).unwrap();
    let d = l.dims();
    assert_eq!((d.nx, d.nu, d.nc), (7, 6, 1));
    assert_eq!(l.state_scale().len(), d.nx);
    assert_eq!(l.control_scale().len(), d.nu);
    assert_eq!(l.ctcs_names(), ["thrust_min"]);
    assert_eq!(
        l.initial_state(),
        [2000.0, 400.0, -300.0, 1500.0, -10.0, 20.0, -60.0]
    );
    assert_eq!(
        l.terminal_conditions(),
        [(1, 0.0), (2, 0.0), (3, 0.0), (4, 0.0), (5, 0.0), (6, 0.0)]
    );
    assert_eq!(l.dilation_bounds(), [(40.0, 40.0), (40.0, 40.0)]);
    p.phases.fixed = false;
    let free = Lander::new(p.clone()).unwrap();
    assert_eq!(free.dilation_bounds(), [(10.0, 120.0), (10.0, 120.0)]);
    p.m_dry_kg = -1.0;
    assert_eq!(Lander::new(p).unwrap_err().errors[0].field, "m_dry_kg");
}

#[test]
fn nodal_constraints_hold_at_a_feasible_point_and_flag_violations() {
    let l = Lander::example();
    let p = l.params().clone();
    let x = [1900.0, 100.0, 50.0, 800.0, 0.0, 0.0, -20.0];
    let good = [1.0, 2.0, 3.0, 1e3, -2e3, 2e4];
    let cons = l.nodal_constraints(20, 41, &x, &good);
    for c in &cons {
        assert!(c.violation(&x, &good) <= 0.0, "{}", c.name());
    }
    // Thrust below the minimum along the reference direction.
    let weak: [f64; 6] = std::array::from_fn(|i| if i >= 3 { good[i] * 0.1 } else { 0.0 });
    let c = cons.iter().find(|c| c.name() == "thrust_min").unwrap();
    let tn = (1e6f64 + 4e6 + 4e8).sqrt();
    assert!((c.violation(&x, &weak) - (p.thrust_min_n - 0.1 * tn)).abs() < 1e-6);
    // Outside the glideslope: 70 degrees from the vertical at 100 m up.
    let low = [1900.0, 300.0, 0.0, 100.0, 0.0, 0.0, 0.0];
    let c = cons.iter().find(|c| c.name() == "glideslope").unwrap();
    let expect = 300.0 - 100.0 * (70.0f64.to_radians()).tan();
    assert!((c.violation(&low, &good) - expect).abs() < 1e-9);
}

#[test]
fn pointing_cone_is_the_stated_angle() {
    let mut p = LanderParams::example();
    p.pointing_max_deg = Some(30.0);
    let l = Lander::new(p).unwrap();
    let x = l.initial_state();
    let cons = l.nodal_constraints(25, 41, &x, &[0.0; 6]);
    let c = cons.iter().find(|c| c.name() == "pointing").unwrap();
    let at = |deg: f64| {
        let r = deg.to_radians();
        [0.0, 0.0, 0.0, 1e4 * r.sin(), 0.0, 1e4 * r.cos()]
    };
    assert!(c.violation(&x, &at(29.0)) < 0.0);
    assert!(c.violation(&x, &at(31.0)) > 0.0);
    assert!(c.violation(&x, &at(30.0)).abs() < 1e-8);
}
