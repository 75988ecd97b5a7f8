//! The multiple-shooting segment map: from a node state, the two control knots
//! acting on the segment and the phase's dilation, the end state (with the
//! CTCS integrals, reset to zero at the segment's start) and its exact
//! Jacobian. Fixed-step RK4 in normalized time; derivatives come from running
//! the same arithmetic on dual numbers, so they are the exact derivatives of
//! the discrete map the SCP sees.

use crate::model::{Model, Phase};
use crate::scalar::Real;
use num_dual::DualSVec64;

/// One segment's description.
#[derive(Debug, Clone, Copy)]
pub struct Segment<'a> {
    pub x: &'a [f64],
    pub u0: &'a [f64],
    pub u1: &'a [f64],
    /// Dilation of the segment's phase, s (dt/dtau).
    pub dilation: f64,
    pub phase: Phase,
    /// Normalized duration of the segment.
    pub dtau: f64,
    pub steps: usize,
}

/// End state and its Jacobian.
#[derive(Debug, Clone)]
pub struct SegmentMap {
    /// Physical state then CTCS integrals at the segment's end (nx + nc).
    pub end: Vec<f64>,
    /// Row-major (nx + nc) x (nx + 2 nu + 1): columns are the start state, the
    /// first control knot, the second knot, then the dilation.
    pub jac: Vec<f64>,
    pub cols: usize,
}

/// Integrates the augmented system over one segment with scalar type S.
#[allow(clippy::too_many_arguments)]
pub fn rk4<M: Model, S: Real>(
    model: &M,
    x: &[S],
    u0: &[S],
    u1: &[S],
    dilation: S,
    phase: Phase,
    dtau: f64,
    steps: usize,
) -> Vec<S> {
    let d = model.dims();
    let n = d.nx + d.nc;
    let zero = S::cst(0.0);
    let mut z: Vec<S> = Vec::with_capacity(n);
    z.extend_from_slice(&x[..d.nx]);
    z.resize(n, zero);
    let h = dtau / steps as f64;
    let mut k = [vec![zero; n], vec![zero; n], vec![zero; n], vec![zero; n]];
    let mut tmp = vec![zero; n];
    let mut u = vec![zero; d.nu];
    let eval = |z: &[S], lam: f64, out: &mut Vec<S>, u: &mut Vec<S>| {
        for j in 0..d.nu {
            u[j] = u0[j] * (1.0 - lam) + u1[j] * lam;
        }
        let (dx, dc) = out.split_at_mut(d.nx);
        model.rates(&z[..d.nx], u, phase, dx, dc);
        for o in out.iter_mut() {
            *o *= dilation;
        }
    };
    for s in 0..steps {
        let l0 = s as f64 / steps as f64;
        let lh = (s as f64 + 0.5) / steps as f64;
        let l1 = (s as f64 + 1.0) / steps as f64;
        eval(&z, l0, &mut k[0], &mut u);
        for i in 0..n {
            tmp[i] = z[i] + k[0][i] * (0.5 * h);
        }
        eval(&tmp, lh, &mut k[1], &mut u);
        for i in 0..n {
            tmp[i] = z[i] + k[1][i] * (0.5 * h);
        }
        eval(&tmp, lh, &mut k[2], &mut u);
        for i in 0..n {
            tmp[i] = z[i] + k[2][i] * h;
        }
        eval(&tmp, l1, &mut k[3], &mut u);
        for i in 0..n {
            z[i] += (k[0][i] + (k[1][i] + k[2][i]) * 2.0 + k[3][i]) * (h / 6.0);
        }
    }
    z
}

/// End state only.
pub fn propagate<M: Model>(model: &M, seg: &Segment) -> Vec<f64> {
    rk4(
        model,
        seg.x,
        seg.u0,
        seg.u1,
        seg.dilation,
        seg.phase,
        seg.dtau,
        seg.steps,
    )
}

/// End state and Jacobian; `ND` must equal nx + 2 nu + 1.
pub fn linearize<M: Model, const ND: usize>(model: &M, seg: &Segment) -> SegmentMap {
    let d = model.dims();
    assert_eq!(
        ND,
        d.nx + 2 * d.nu + 1,
        "dual width must be nx + 2 nu + 1 for this model"
    );
    let seed = |v: f64, i: usize| DualSVec64::<ND>::from_re(v).derivative(i);
    let x: Vec<_> = (0..d.nx).map(|i| seed(seg.x[i], i)).collect();
    let u0: Vec<_> = (0..d.nu).map(|j| seed(seg.u0[j], d.nx + j)).collect();
    let u1: Vec<_> = (0..d.nu)
        .map(|j| seed(seg.u1[j], d.nx + d.nu + j))
        .collect();
    let sig = seed(seg.dilation, ND - 1);
    let z = rk4(model, &x, &u0, &u1, sig, seg.phase, seg.dtau, seg.steps);
    let rows = d.nx + d.nc;
    let mut jac = vec![0.0; rows * ND];
    let mut end = vec![0.0; rows];
    for (r, zr) in z.iter().enumerate() {
        end[r] = zr.re;
        if let Some(e) = zr.eps.0.as_ref() {
            for c in 0..ND {
                jac[r * ND + c] = e[c];
            }
        }
    }
    SegmentMap { end, jac, cols: ND }
}

/// End state and Jacobian by the discrete variational equations of the same
/// RK4 scheme: at every stage the rates are differentiated once with respect
/// to (state, live controls) on `NJ`-wide dual numbers and the stage
/// sensitivities are chained by small dense products. The result is the
/// exact Jacobian of the map [`propagate`] computes (the same one
/// [`linearize`] gets by pushing all the segment's columns through every
/// operation), at the price of `nx + live controls` directions per rates
/// call instead of `nx + 2 nu + 1`.
///
/// `live` lists the Jacobian columns (in [`SegmentMap`]'s layout) the caller
/// uses; the others are left zero, and only controls with a live knot
/// column are differentiated. `NJ` must equal [`stage_width`]`(nx, nu, live)`.
pub fn linearize_stagewise<M: Model, const NJ: usize>(
    model: &M,
    seg: &Segment,
    live: &[usize],
) -> SegmentMap {
    let d = model.dims();
    let (nx, nu) = (d.nx, d.nu);
    let n = nx + d.nc;
    let cols = nx + 2 * nu + 1;
    let live_controls = live_controls(nx, nu, live);
    let live_controls = live_controls.as_slice();
    assert_eq!(
        NJ,
        nx + live_controls.len(),
        "stage dual width must be nx + live controls"
    );
    type D<const W: usize> = DualSVec64<W>;
    let h = seg.dtau / seg.steps as f64;
    let sigma = seg.dilation;

    // z and its sensitivity s (row-major n x cols) to (x0, u0, u1, sigma).
    let mut z: Vec<f64> = seg.x[..nx].to_vec();
    z.resize(n, 0.0);
    let mut s = vec![0.0; n * cols];
    for i in 0..nx {
        s[i * cols + i] = 1.0;
    }
    let mut k = [vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    let mut sk = [
        vec![0.0; n * cols],
        vec![0.0; n * cols],
        vec![0.0; n * cols],
        vec![0.0; n * cols],
    ];
    let mut zeta = vec![0.0; n];
    let mut s_zeta = vec![0.0; n * cols];
    let mut xd = vec![D::<NJ>::from_re(0.0); nx];
    let mut ud = vec![D::<NJ>::from_re(0.0); nu];
    let mut dxd = vec![D::<NJ>::from_re(0.0); nx];
    let mut dcd = vec![D::<NJ>::from_re(0.0); d.nc];
    // Stage rates Jacobian: n x NJ (state columns, then live controls).
    let mut fj = vec![0.0; n * NJ];
    let mut f = vec![0.0; n];

    // One stage: rates at (zeta, u(lam)) and the sensitivity of k = sigma f.
    let mut stage =
        |zeta: &[f64], s_zeta: &[f64], lam: f64, k_out: &mut [f64], sk_out: &mut [f64]| {
            for (i, (o, &v)) in xd.iter_mut().zip(zeta).enumerate() {
                *o = D::<NJ>::from_re(v).derivative(i);
            }
            for ((o, a), b) in ud.iter_mut().zip(seg.u0).zip(seg.u1) {
                *o = D::<NJ>::from_re(a * (1.0 - lam) + b * lam);
            }
            for (c, &j) in live_controls.iter().enumerate() {
                ud[j] = ud[j].derivative(nx + c);
            }
            model.rates(&xd, &ud, seg.phase, &mut dxd, &mut dcd);
            for (r, v) in dxd.iter().chain(dcd.iter()).enumerate() {
                f[r] = v.re;
                match v.eps.0.as_ref() {
                    Some(e) => fj[r * NJ..(r + 1) * NJ].copy_from_slice(e.as_slice()),
                    None => fj[r * NJ..(r + 1) * NJ].fill(0.0),
                }
            }
            for r in 0..n {
                k_out[r] = f[r] * sigma;
                let row = &mut sk_out[r * cols..(r + 1) * cols];
                row.fill(0.0);
                let fr = &fj[r * NJ..(r + 1) * NJ];
                for (i, &a) in fr[..nx].iter().enumerate() {
                    if a != 0.0 {
                        let si = &s_zeta[i * cols..(i + 1) * cols];
                        for (o, &v) in row.iter_mut().zip(si) {
                            *o += a * v;
                        }
                    }
                }
                for (c, &j) in live_controls.iter().enumerate() {
                    let b = fr[nx + c];
                    row[nx + j] += b * (1.0 - lam);
                    row[nx + nu + j] += b * lam;
                }
                for o in row.iter_mut() {
                    *o *= sigma;
                }
                row[cols - 1] += f[r];
            }
        };

    for step in 0..seg.steps {
        let l0 = step as f64 / seg.steps as f64;
        let lh = (step as f64 + 0.5) / seg.steps as f64;
        let l1 = (step as f64 + 1.0) / seg.steps as f64;
        let [k0, k1, k2, k3] = &mut k;
        let [s0, s1, s2, s3] = &mut sk;
        stage(&z, &s, l0, k0, s0);
        offset(&mut zeta, &mut s_zeta, (&z, &s), (k0, s0), 0.5 * h);
        stage(&zeta, &s_zeta, lh, k1, s1);
        offset(&mut zeta, &mut s_zeta, (&z, &s), (k1, s1), 0.5 * h);
        stage(&zeta, &s_zeta, lh, k2, s2);
        offset(&mut zeta, &mut s_zeta, (&z, &s), (k2, s2), h);
        stage(&zeta, &s_zeta, l1, k3, s3);
        for i in 0..n {
            z[i] += (k0[i] + (k1[i] + k2[i]) * 2.0 + k3[i]) * (h / 6.0);
        }
        for (i, o) in s.iter_mut().enumerate() {
            *o += (s0[i] + (s1[i] + s2[i]) * 2.0 + s3[i]) * (h / 6.0);
        }
    }
    for c in (0..cols).filter(|c| !live.contains(c)) {
        for r in 0..n {
            s[r * cols + c] = 0.0;
        }
    }
    SegmentMap {
        end: z,
        jac: s,
        cols,
    }
}

/// The next stage's point and its sensitivity: `zeta = z + c k` and
/// `s_zeta = s + c s_k`.
fn offset(
    zeta: &mut [f64],
    s_zeta: &mut [f64],
    (z, s): (&[f64], &[f64]),
    (k, s_k): (&[f64], &[f64]),
    c: f64,
) {
    for (o, (a, b)) in zeta.iter_mut().zip(z.iter().zip(k)) {
        *o = a + b * c;
    }
    for (o, (a, b)) in s_zeta.iter_mut().zip(s.iter().zip(s_k)) {
        *o = a + b * c;
    }
}

/// Controls with at least one live knot column among `live`.
fn live_controls(nx: usize, nu: usize, live: &[usize]) -> Vec<usize> {
    (0..nu)
        .filter(|&j| live.contains(&(nx + j)) || live.contains(&(nx + nu + j)))
        .collect()
}

/// Dual width [`linearize_stagewise`] needs for the live columns `live`.
pub fn stage_width(nx: usize, nu: usize, live: &[usize]) -> usize {
    nx + live_controls(nx, nu, live).len()
}
