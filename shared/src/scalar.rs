//! The scalar type the model is written over: `f64` for plain evaluation, a
//! forward-mode dual number for exact Jacobians.

use num_dual::{DualNum, DualStruct};

/// A real number that may carry derivatives.
pub trait Real:
    DualNum<Primitive = f64> + DualStruct<Real = f64> + Copy + Send + Sync + 'static
{
    /// The value without its derivatives.
    #[inline]
    fn val(&self) -> f64 {
        self.re()
    }
    /// A constant (no derivative).
    #[inline]
    fn cst(v: f64) -> Self {
        Self::from(v)
    }
    /// Whether the type carries derivatives (false only for `f64`): code
    /// that computes a value's derivative by hand can skip that work for
    /// plain evaluation. Known at compile time.
    #[inline]
    fn has_derivatives() -> bool {
        std::any::TypeId::of::<Self>() != std::any::TypeId::of::<f64>()
    }
}

impl<T> Real for T where
    T: DualNum<Primitive = f64> + DualStruct<Real = f64> + Copy + Send + Sync + 'static
{
}

/// 3-vector helpers over `Real`; nalgebra's `Vector3<S>` would need `S: Scalar +
/// ClosedMul...` bounds on every function, plain arrays keep the model readable.
pub type V3<S> = [S; 3];

#[inline]
pub fn v3c<S: Real>(a: [f64; 3]) -> V3<S> {
    [S::cst(a[0]), S::cst(a[1]), S::cst(a[2])]
}
#[inline]
pub fn add<S: Real>(a: V3<S>, b: V3<S>) -> V3<S> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn sub<S: Real>(a: V3<S>, b: V3<S>) -> V3<S> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn scale<S: Real>(k: S, a: V3<S>) -> V3<S> {
    [a[0] * k, a[1] * k, a[2] * k]
}
#[inline]
pub fn dot<S: Real>(a: V3<S>, b: V3<S>) -> S {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross<S: Real>(a: V3<S>, b: V3<S>) -> V3<S> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// Euclidean norm whose derivative stays finite at zero (it is taken as zero
/// there, the subgradient the model needs: every use multiplies it by a factor
/// that vanishes with the vector).
#[inline]
pub fn norm<S: Real>(a: V3<S>) -> S {
    let n2 = dot(a, a);
    if n2.val() > 0.0 {
        n2.sqrt()
    } else {
        S::cst(0.0)
    }
}
/// Norm of a 2-vector with the same convention as [`norm`].
#[inline]
pub fn norm2<S: Real>(a: S, b: S) -> S {
    let n2 = a * a + b * b;
    if n2.val() > 0.0 {
        n2.sqrt()
    } else {
        S::cst(0.0)
    }
}
/// Smooth-free hinge max(0, g), with the derivative of g where g > 0.
#[inline]
pub fn pos<S: Real>(g: S) -> S {
    if g.val() > 0.0 {
        g
    } else {
        S::cst(0.0)
    }
}

pub const RAD2DEG: f64 = 180.0 / std::f64::consts::PI;
pub const DEG2RAD: f64 = std::f64::consts::PI / 180.0;
