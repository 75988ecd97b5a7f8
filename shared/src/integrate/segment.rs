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
