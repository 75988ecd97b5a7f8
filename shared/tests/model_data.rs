#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! The model's data and physics against independent references: the data
//! README's relations, the body forces at table points, the csc-folded lift,
//! ISO 2533, energy conservation, and finiteness at the singular-looking
//! states (alpha = 0, |v| -> 0, vertical descent) in f64 and dual numbers.

use ignition_shared::aero_data::{col, AeroData};
use ignition_shared::booster::aero::{attitude, body_aero, mat_t_vec};
use ignition_shared::booster::{ix, Booster};
use ignition_shared::env::isa;
use ignition_shared::model::{Model, Phase};
use ignition_shared::scalar::Real;
use nalgebra::{Const, U1};
use num_dual::{Derivative, DualSVec64};
use std::path::PathBuf;

fn data_path(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join("kerbin")
        .join(file)
}

/// One row of body_fit.csv, read independently of the crate's table code.
#[derive(Debug, Clone, Copy)]
struct BodyRow {
    mach: f64,
    aoa_deg: f64,
    lift: f64,
    drag: f64,
    trq: f64,
    lift_raw: f64,
    drag_raw: f64,
    trq_raw: f64,
    refvel: f64,
}

fn body_rows() -> Vec<BodyRow> {
    let mut r = csv::Reader::from_path(data_path("body_fit.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let idx = |name: &str| h.iter().position(|c| c == name).unwrap();
    let cols = [
        "mach", "aoa_net", "lift", "drag", "trq", "lift_raw", "drag_raw", "trq_raw", "refvel",
    ]
    .map(idx);
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            let v = cols.map(|i| rec[i].trim().parse::<f64>().unwrap());
            BodyRow {
                mach: v[0],
                aoa_deg: v[1],
                lift: v[2],
                drag: v[3],
                trq: v[4],
                lift_raw: v[5],
                drag_raw: v[6],
                trq_raw: v[7],
                refvel: v[8],
            }
        })
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

#[test]
fn readme_relations_hold_in_body_fit() {
    let rows = body_rows();
    assert_eq!(rows.len(), 11 * 66);
    let mut worst = 0.0f64;
    let mut zero_rows = 0;
    for r in &rows {
        let v2 = r.refvel * r.refvel;
        if r.aoa_deg > 0.0 {
            let s = r.aoa_deg.to_radians().sin();
            for (fit, raw) in [
                (r.lift, r.lift_raw / (v2 * s)),
                (r.drag, r.drag_raw / v2),
                (r.trq, r.trq_raw / (v2 * s)),
            ] {
                let e = rel(fit, raw);
                worst = worst.max(e);
                assert!(e < 1e-9, "{r:?}: {fit} vs {raw}");
            }
        } else {
            zero_rows += 1;
            assert_eq!(r.aoa_deg, 0.0);
            assert_eq!(r.lift, 0.0, "{r:?}");
            assert_eq!(r.trq, 0.0, "{r:?}");
            assert!(r.lift_raw.is_nan() && r.trq_raw.is_nan(), "{r:?}");
            assert!(
                (r.drag - r.drag_raw / v2).abs() <= 1e-9 * r.drag.abs(),
                "{r:?}"
            );
        }
    }
    assert_eq!(zero_rows, 11);
    println!("largest relative deviation of the folded columns: {worst:.3e}");
}

#[test]
fn aero_ref_first_row_is_the_reference_density() {
    let mut r = csv::Reader::from_path(data_path("aero_ref.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let rec = r.records().next().unwrap().unwrap();
    let get = |name: &str| -> f64 {
        rec[h.iter().position(|c| c == name).unwrap()]
            .trim()
            .parse()
            .unwrap()
    };
    assert_eq!(get("z"), 0.0);
    assert!((get("density_kgm3") - 1.11367).abs() < 5e-6);
    assert!((get("temperature") - 313.5).abs() < 0.05);
    let data = AeroData::kerbin();
    assert_eq!(data.rho_ref(), get("density_kgm3"));
}

/// Velocity of magnitude `speed` at `alpha_deg` from the tail of attitude
/// `theta`, tilted toward the body x axis; returns (v, tail, v_b).
fn flow(theta: [f64; 2], alpha_deg: f64, speed: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let rot = attitude(theta);
    let tail = [-rot[0][2], -rot[1][2], -rot[2][2]];
    let bx = [rot[0][0], rot[1][0], rot[2][0]];
    let (s, c) = alpha_deg.to_radians().sin_cos();
    let v: [f64; 3] = std::array::from_fn(|i| speed * (c * tail[i] + s * bx[i]));
    (v, tail, mat_t_vec(&rot, v))
}

#[test]
fn lift_at_the_spec_check_point() {
    let data = AeroData::kerbin();
    let (v, tail, v_b) = flow([0.31, -0.17], 2.5, 317.01);
    let b = body_aero(&data, 0.9, 1.0, v, tail, v_b);
    assert!((b.alpha_deg - 2.5).abs() < 1e-9);
    let lift_kn = norm(b.lift) / 1000.0;
    assert!(rel(lift_kn, 6.556) < 1e-3, "lift {lift_kn} kN");
    println!("lift at Mach 0.9, 2.5 deg, 317.01 m/s: {lift_kn:.5} kN (table 6.556)");
}

#[test]
fn body_forces_equal_the_raw_measurements_at_every_grid_point() {
    let data = AeroData::kerbin();
    let mut worst = [0.0f64; 3];
    let mut tested = 0;
    for r in body_rows().iter().filter(|r| r.aoa_deg > 0.0) {
        let (v, tail, v_b) = flow([-0.4, 0.2], r.aoa_deg, r.refvel);
        let b = body_aero(&data, r.mach, 1.0, v, tail, v_b);
        let checks = [
            (norm(b.lift), 1000.0 * r.lift_raw),
            (norm(b.drag), 1000.0 * r.drag_raw),
            (norm(b.moment_b), 1000.0 * r.trq_raw.abs()),
        ];
        for (k, (model, raw)) in checks.into_iter().enumerate() {
            let e = rel(model, raw);
            worst[k] = worst[k].max(e);
            assert!(e < 1e-6, "{r:?}: quantity {k}: {model} vs {raw}");
        }
        // Directions: drag against v; lift along the tail's part normal to v.
        let vh = v.map(|x| x / r.refvel);
        let tv: f64 = (0..3).map(|i| tail[i] * vh[i]).sum();
        let t_perp: [f64; 3] = std::array::from_fn(|i| tail[i] - tv * vh[i]);
        let lift_dot: f64 = (0..3).map(|i| b.lift[i] * t_perp[i]).sum();
        assert_eq!(lift_dot > 0.0, r.lift > 0.0, "{r:?}");
        let drag_dot: f64 = (0..3).map(|i| b.drag[i] * vh[i]).sum();
        assert!(drag_dot < 0.0);
        tested += 1;
    }
    assert_eq!(tested, 11 * 65);
    println!(
        "largest relative deviation |L| {:.2e}, |D| {:.2e}, |M| {:.2e}",
        worst[0], worst[1], worst[2]
    );

    // At alpha = 0 lift and moment vanish exactly.
    for r in body_rows().iter().filter(|r| r.aoa_deg == 0.0) {
        let v = [0.0, 0.0, -r.refvel];
        let tail = [0.0, 0.0, -1.0];
        let b = body_aero(&data, r.mach, 1.0, v, tail, v);
        assert_eq!(b.lift, [0.0; 3]);
        assert_eq!(b.moment_b.map(f64::abs), [0.0; 3]);
        assert!(rel(norm(b.drag), 1000.0 * r.drag_raw) < 1e-9);
        // And nearly so for a rotated attitude (rounding of R only).
        let (v, tail, v_b) = flow([0.7, -0.3], 0.0, r.refvel);
        let b = body_aero(&data, r.mach, 1.0, v, tail, v_b);
        assert!(b
            .lift
            .iter()
            .chain(b.moment_b.iter())
            .all(|x| x.is_finite()));
        assert!(norm(b.lift) < 1e-6 && norm(b.moment_b) < 1e-6);
    }
}

/// The paper's csc folding: interpolating C_L,mod and multiplying by
/// |v|^2 sin(alpha) reproduces the lift interpolated from the raw table.
#[test]
fn csc_folded_lift_tracks_the_raw_table() {
    let data = AeroData::kerbin();
    let mut rows: Vec<BodyRow> = body_rows().into_iter().filter(|r| r.mach == 0.9).collect();
    rows.sort_by(|a, b| a.aoa_deg.total_cmp(&b.aoa_deg));
    let raw: Vec<&BodyRow> = rows.iter().filter(|r| r.aoa_deg > 0.0).collect();
    let (a0, a1) = (raw[0].aoa_deg, raw[raw.len() - 1].aoa_deg);
    let speed = raw[0].refvel;
    let n = 500;
    let (mut worst, mut at) = (0.0f64, 0.0);
    for k in 0..=n {
        let a = a0 + (a1 - a0) * k as f64 / n as f64;
        let [cl] = data.body.interp([0.9, a], [col::LIFT]);
        let folded = cl * speed * speed * a.to_radians().sin();
        let j = raw
            .partition_point(|r| r.aoa_deg <= a)
            .clamp(1, raw.len() - 1);
        let (lo, hi) = (raw[j - 1], raw[j]);
        let f = (a - lo.aoa_deg) / (hi.aoa_deg - lo.aoa_deg);
        let linear = lo.lift_raw + f * (hi.lift_raw - lo.lift_raw);
        let e = rel(folded, linear);
        if e > worst {
            worst = e;
            at = a;
        }
    }
    println!(
        "csc-folded vs raw-linear lift at Mach 0.9: max deviation {:.3}% at {at:.2} deg",
        100.0 * worst
    );
    assert!(worst < 0.02, "max deviation {worst} at {at} deg");
}

/// ISO 2533 from its defining constants, written out independently.
fn iso2533(h_geometric: f64) -> (f64, f64, f64) {
    let g0: f64 = 9.80665;
    let r: f64 = 287.05287;
    let r0: f64 = 6_356_766.0;
    let h = r0 * h_geometric / (r0 + h_geometric);
    let (t0, p0, lapse): (f64, f64, f64) = (288.15, 101_325.0, -0.0065);
    let t11 = t0 + lapse * 11_000.0;
    let p11 = p0 * (t11 / t0).powf(-g0 / (lapse * r));
    let p20 = p11 * (-g0 * 9_000.0 / (r * t11)).exp();
    let (t, p) = if h <= 11_000.0 {
        let t = t0 + lapse * h;
        (t, p0 * (t / t0).powf(-g0 / (lapse * r)))
    } else if h <= 20_000.0 {
        (t11, p11 * (-g0 * (h - 11_000.0) / (r * t11)).exp())
    } else {
        let t = t11 + 0.001 * (h - 20_000.0);
        (t, p20 * (t / t11).powf(-g0 / (0.001 * r)))
    };
    (t, p, p / (r * t))
}

/// Agreement to 4 significant digits: within half a unit of the 4th digit.
fn four_digits(a: f64, b: f64) -> bool {
    (a - b).abs() <= 0.5 * 10f64.powf(b.abs().log10().floor() - 3.0)
}

#[test]
fn isa_matches_iso_2533() {
    // Geometric altitude, and ISO 2533's T (K), p (Pa), rho (kg/m^3) there.
    let table = [
        (0.0, 288.15, 101_325.0, 1.2250),
        (5_000.0, 255.68, 54_048.0, 0.73643),
        (11_000.0, 216.77, 22_700.0, 0.36480),
        (15_000.0, 216.65, 12_111.0, 0.19476),
        (20_000.0, 216.65, 5_529.3, 0.088910),
    ];
    let mut worst = 0.0f64;
    for (h, t_iso, p_iso, rho_iso) in table {
        let (t, p, rho) = isa(h);
        let (tf, pf, rhof) = iso2533(h);
        for (name, model, formula, quoted) in [
            ("T", t, tf, t_iso),
            ("p", p, pf, p_iso),
            ("rho", rho, rhof, rho_iso),
        ] {
            assert!(
                four_digits(model, quoted),
                "h {h}: {name} {model} vs ISO {quoted}"
            );
            assert!(
                four_digits(formula, quoted),
                "h {h}: {name} formula {formula} vs ISO {quoted}"
            );
            let e = rel(model, formula);
            worst = worst.max(e);
            assert!(e < 1e-5, "h {h}: {name} {model} vs formula {formula}");
        }
    }
    // Above 20 km (the 1 K/km layer) against the formula only.
    for h in [25_000.0, 30_000.0] {
        let (t, p, rho) = isa(h);
        let (tf, pf, rhof) = iso2533(h);
        for (a, b) in [(t, tf), (p, pf), (rho, rhof)] {
            worst = worst.max(rel(a, b));
            assert!(rel(a, b) < 1e-5, "h {h}: {a} vs {b}");
        }
    }
    println!("env::isa vs ISO 2533 formula: largest relative difference {worst:.2e}");
}

fn free_fall_model() -> Booster {
    let mut b = Booster::kerbin_reference();
    b.vehicle.aerodynamics = false;
    b.planet.rotating = false;
    b
}

#[test]
fn energy_is_conserved_without_aerodynamics_thrust_or_rotation() {
    let model = free_fall_model();
    let u = [0.0; 5];
    let f = |x: &[f64; 11]| -> [f64; 11] {
        let mut dx = [0.0; 11];
        let mut c = [0.0; 6];
        model.rates(x, &u, Phase::Aero, &mut dx, &mut c);
        dx
    };
    let mut x = model.x0;
    let energy = |x: &[f64; 11]| {
        model
            .planet
            .specific_energy([x[1], x[2], x[3]], [x[4], x[5], x[6]])
    };
    // Angular momentum about the centre: the second invariant of a central force.
    let momentum = |x: &[f64; 11]| {
        let rc = model.planet.from_centre([x[1], x[2], x[3]]);
        let v = [x[4], x[5], x[6]];
        [
            rc[1] * v[2] - rc[2] * v[1],
            rc[2] * v[0] - rc[0] * v[2],
            rc[0] * v[1] - rc[1] * v[0],
        ]
    };
    let e0 = energy(&x);
    let h0 = momentum(&x);
    let dt = 1e-3;
    let mut worst = 0.0f64;
    let mut worst_h = 0.0f64;
    for _ in 0..60_000 {
        let k1 = f(&x);
        let k2 = f(&std::array::from_fn(|i| x[i] + 0.5 * dt * k1[i]));
        let k3 = f(&std::array::from_fn(|i| x[i] + 0.5 * dt * k2[i]));
        let k4 = f(&std::array::from_fn(|i| x[i] + dt * k3[i]));
        x = std::array::from_fn(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        worst = worst.max(rel(energy(&x), e0));
        let h = momentum(&x);
        worst_h = worst_h.max(norm(std::array::from_fn(|i| h[i] - h0[i])) / norm(h0));
    }
    println!("free fall 60 s: largest relative angular-momentum drift {worst_h:.2e}");
    assert!(worst_h < 1e-9, "{worst_h}");
    println!("free fall 60 s: largest relative energy drift {worst:.2e}");
    assert!(worst < 1e-9, "{worst}");
    // It really fell, about g t^2 / 2 beyond the initial descent rate (g
    // grows from 9.3 to 10.6 m/s^2 along the path, which passes the surface
    // of a point-mass planet).
    let drop = model.x0[3] - 350.0 * 60.0 - x[3];
    assert!(
        (drop - 0.5 * 9.81 * 3600.0).abs() < 0.1 * drop,
        "drop {drop}"
    );
    assert_eq!(x[ix::M], model.x0[ix::M]);
}

/// States at which the equations have removable singularities.
fn awkward_states() -> Vec<(&'static str, [f64; 11])> {
    let r = Booster::kerbin_reference();
    let x0 = r.x0;
    let with_v = |v: [f64; 3], th: [f64; 2]| {
        let mut x = x0;
        x[4..7].copy_from_slice(&v);
        x[7..9].copy_from_slice(&th);
        x
    };
    vec![
        ("alpha = 0 (reference start)", x0),
        (
            "|v| = 1e-3 m/s",
            with_v([0.0, -0.6e-3, -0.8e-3], [x0[7], 0.0]),
        ),
        (
            "|v| = 1e-3 m/s off the tail",
            with_v([0.6e-3, 0.0, 0.8e-3], [0.2, -0.1]),
        ),
        ("|v| = 0", with_v([0.0; 3], [x0[7], 0.0])),
        ("|v| = 0 upright", with_v([0.0; 3], [0.0, 0.0])),
        ("vertical descent", with_v([0.0, 0.0, -300.0], [0.0, 0.0])),
        (
            "vertical descent, tilted",
            with_v([0.0, 0.0, -300.0], [0.3, 0.0]),
        ),
        ("at the pad at rest", {
            let mut x = with_v([0.0; 3], [0.0, 0.0]);
            x[1..4].copy_from_slice(&[0.0; 3]);
            x
        }),
    ]
}

fn controls() -> [[f64; 5]; 3] {
    [
        [0.0; 5],
        [0.05, -0.03, 0.8, 0.4, -0.6],
        [0.0, 0.0, 0.0, 1.0, 1.0],
    ]
}

#[test]
fn rates_are_finite_at_awkward_states_in_f64() {
    let model = Booster::kerbin_reference();
    for (name, x) in awkward_states() {
        for u in controls() {
            for phase in [Phase::Aero, Phase::Powered] {
                let mut dx = [f64::NAN; 11];
                let mut c = [f64::NAN; 6];
                model.rates(&x, &u, phase, &mut dx, &mut c);
                assert!(
                    dx.iter().all(|v| v.is_finite()),
                    "{name} {u:?} {phase:?}: {dx:?}"
                );
                assert!(
                    c.iter().all(|v| v.is_finite() && *v >= 0.0),
                    "{name}: {c:?}"
                );
                let g = model.path_constraints(&x, &u, phase);
                assert!(g.iter().all(|v| v.is_finite()), "{name}: {g:?}");
            }
        }
    }
}

type D22 = DualSVec64<22>;

fn seeded(values: &[f64], first: usize) -> Vec<D22> {
    values
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            D22::new(
                v,
                Derivative::derivative_generic(Const::<22>, U1, first + i),
            )
        })
        .collect()
}

fn dual_finite(d: &D22) -> bool {
    d.re.is_finite()
        && d.eps
            .unwrap_generic(Const::<22>, U1)
            .iter()
            .all(|e| e.is_finite())
}

#[test]
fn rates_and_derivatives_are_finite_at_awkward_states_in_dual_numbers() {
    let model = Booster::kerbin_reference();
    for (name, x) in awkward_states() {
        for u in controls() {
            for phase in [Phase::Aero, Phase::Powered] {
                let xd = seeded(&x, 0);
                let ud = seeded(&u, 11);
                let mut dx = vec![D22::from(0.0); 11];
                let mut c = vec![D22::from(0.0); 6];
                model.rates(&xd, &ud, phase, &mut dx, &mut c);
                for (i, d) in dx.iter().chain(c.iter()).enumerate() {
                    assert!(dual_finite(d), "{name} {u:?} {phase:?}: output {i} = {d}");
                }
                // Values agree with the f64 evaluation.
                let mut dxf = [0.0; 11];
                let mut cf = [0.0; 6];
                model.rates(&x, &u, phase, &mut dxf, &mut cf);
                for i in 0..11 {
                    let tol = 1e-12 * dxf[i].abs().max(1e-300);
                    assert!((dx[i].val() - dxf[i]).abs() <= tol, "{name}: rate {i}");
                }
            }
        }
    }
}

/// Spec 3.1's sign check: with thrust off and fins neutral, the restoring
/// body moment keeps the reference booster falling tail first at small
/// alpha (the wrong sign tumbles it within about 20 s).
#[test]
fn free_fall_weathervanes_tail_first() {
    let model = Booster::kerbin_reference();
    let u = [0.0; 5];
    let f = |x: &[f64; 11]| -> [f64; 11] {
        let mut dx = [0.0; 11];
        let mut c = [0.0; 6];
        model.rates(x, &u, Phase::Aero, &mut dx, &mut c);
        dx
    };
    // Start 5 deg off the velocity so that the moment has work to do.
    let mut x = model.x0;
    x[ix::THETA] += 5f64.to_radians();
    let alpha0 = model.flight_condition(&x).alpha_deg;
    let dt = 1e-3;
    let mut worst = 0.0f64;
    for _ in 0..20_000 {
        let k1 = f(&x);
        let k2 = f(&std::array::from_fn(|i| x[i] + 0.5 * dt * k1[i]));
        let k3 = f(&std::array::from_fn(|i| x[i] + 0.5 * dt * k2[i]));
        let k4 = f(&std::array::from_fn(|i| x[i] + dt * k3[i]));
        x = std::array::from_fn(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        worst = worst.max(model.flight_condition(&x).alpha_deg);
    }
    let alpha_end = model.flight_condition(&x).alpha_deg;
    println!("weathervane: alpha {alpha0:.2} deg at start, at most {worst:.2}, {alpha_end:.3} after 20 s");
    assert!(x.iter().all(|v| v.is_finite()));
    assert!(worst < 10.0, "alpha reached {worst} deg");
    assert!(alpha_end < alpha0, "alpha {alpha_end} deg after 20 s");
}

/// The nodal fin-box rows at a node are the exact box at their reference
/// state, and their slopes in (r, v, theta) are the box's (central finite
/// differences of the tables' interpolation).
#[test]
fn fin_box_rows_are_the_box_and_its_slope_at_the_reference() {
    use ignition_shared::booster::aero::fin_box;
    use ignition_shared::model::NodalConstraint;
    let b = Booster::kerbin_reference();
    let bounds = |x: &[f64]| {
        let fc = b.flight_condition(x);
        fin_box(&b.data, fc.mach, fc.alpha1_deg, fc.alpha2_deg)
    };
    let mut x = b.initial_state();
    // Off the symmetric start, so both fin planes see an angle of attack.
    x[ix::THETA] += 0.05;
    x[ix::THETA + 1] -= 0.03;
    let u = [0.0, 0.0, 0.0, 0.3, -0.2];
    let rows: Vec<_> = b
        .nodal_constraints(10, 41, &x, &u)
        .into_iter()
        .filter_map(|c| match c {
            NodalConstraint::NonNeg("fin_box", a) => Some(a),
            _ => None,
        })
        .collect();
    assert_eq!(rows.len(), 4);
    let exact = |x: &[f64]| {
        let bx = bounds(x);
        [
            bx[0].1 - u[ix::UF],
            u[ix::UF] - bx[0].0,
            bx[1].1 - u[ix::UF + 1],
            u[ix::UF + 1] - bx[1].0,
        ]
    };
    let at_ref = exact(&x);
    for (row, want) in rows.iter().zip(at_ref) {
        assert!(
            (row.eval(&x, &u) - want).abs() < 1e-12,
            "{} vs {want}",
            row.eval(&x, &u)
        );
    }
    let steps = [
        (ix::R + 2, 1.0),
        (ix::V, 1e-2),
        (ix::V + 2, 1e-2),
        (ix::THETA, 1e-6),
    ];
    let mut largest_slope: f64 = 0.0;
    for (j, h) in steps {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[j] += h;
        xm[j] -= h;
        let (ep, em) = (exact(&xp), exact(&xm));
        for (r, row) in rows.iter().enumerate() {
            let fd = (ep[r] - em[r]) / (2.0 * h);
            let lin = (row.eval(&xp, &u) - row.eval(&xm, &u)) / (2.0 * h);
            largest_slope = largest_slope.max(fd.abs() * h.max(1e-2));
            assert!(
                (fd - lin).abs() <= 1e-6 * fd.abs().max(1e-3),
                "row {r}, state {j}: slope {lin} against finite difference {fd}"
            );
        }
    }
    // The box does move with the state here (the check is not of zeros).
    assert!(largest_slope > 1e-4, "largest slope {largest_slope}");
}

/// Verification checks every sample with `nodal_constraints_at`, whose fin
/// box is built without the dual-number gradient. Its constraints are the
/// subproblem's (`nodal_constraints`, whose box is checked above) in number,
/// kind and order, and their values at the sample are the same, on the
/// reference flight's states, the awkward states, with fins on and off the
/// box, in both phases, at node states above and below the box's minimum
/// speed.
#[test]
fn verification_rows_have_the_subproblem_rows_values_at_the_sample() {
    use ignition_shared::booster::aero::fin_box;
    use ignition_shared::model::NodalConstraint;
    let b = Booster::kerbin_reference();
    let mut states: Vec<[f64; 11]> = awkward_states().into_iter().map(|(_, x)| x).collect();
    let mut tilted = b.x0;
    tilted[ix::THETA] += 0.05;
    tilted[ix::THETA + 1] -= 0.03;
    states.push(tilted);
    let mut slow = tilted;
    slow[ix::V..ix::V + 3].copy_from_slice(&[3.0, -2.0, -20.0]);
    states.push(slow);
    let mut compared = 0;
    let mut fin_rows_moved = false;
    for x in &states {
        for u in controls().into_iter().chain([[0.0, 0.0, 0.9, 3.0, -3.0]]) {
            for node in [3, 20, 30] {
                let sub = b.nodal_constraints(node, 41, x, &u);
                let check = b.nodal_constraints_at(node, 41, x, &u);
                assert_eq!(sub.len(), check.len(), "node {node}");
                let fc = b.flight_condition(x);
                let bx = if fc.speed >= b.limits.fin_box_min_speed_m_s {
                    fin_box(&b.data, fc.mach, fc.alpha1_deg, fc.alpha2_deg)
                } else {
                    let t = b.limits.fin_travel_max;
                    [(-t, t); 2]
                };
                let mut fin_row = 0;
                for (s, c) in sub.iter().zip(&check) {
                    assert_eq!(s.name(), c.name());
                    assert_eq!(
                        matches!(s, NodalConstraint::Soc(..)),
                        matches!(c, NodalConstraint::Soc(..))
                    );
                    let (vs, vc) = (s.violation(x, &u), c.violation(x, &u));
                    let scale = s.magnitude(x, &u).max(1.0);
                    assert!(
                        (vs - vc).abs() <= 1e-12 * scale,
                        "{} at node {node}: violation {vc} against {vs}",
                        s.name()
                    );
                    if s.name() == "fin_box" {
                        // Its scale is the box's own terms, the bound and
                        // the command: the linearized row's state terms
                        // cancel at the sample.
                        let fin = fin_row / 2;
                        let bound = if fin_row % 2 == 0 {
                            bx[fin].1
                        } else {
                            bx[fin].0
                        };
                        let want = bound.abs() + u[ix::UF + fin].abs();
                        let got = c.magnitude(x, &u);
                        assert!((got - want).abs() <= 1e-12 * want, "{got} against {want}");
                        fin_row += 1;
                        fin_rows_moved |= vs > 0.0;
                    } else {
                        assert_eq!(c.magnitude(x, &u), s.magnitude(x, &u), "{}", s.name());
                    }
                    compared += 1;
                }
            }
        }
    }
    assert!(compared > 500, "{compared} rows compared");
    // Some samples break the box, so the values compared are not only the
    // satisfied side.
    assert!(fin_rows_moved, "no fin-box row was violated");
}
