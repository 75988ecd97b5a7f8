//! Body and fin aerodynamics (spec 3.1 and 3.2), generic over [`Real`].

use crate::aero_data::{col, AeroData};
use crate::scalar::*;

/// Body-to-I rotation R(theta) = Rx(theta1) Ry(theta2), row-major.
#[inline]
pub fn attitude<S: Real>(theta: [S; 2]) -> [[S; 3]; 3] {
    let (sa, ca) = theta[0].sin_cos();
    let (sb, cb) = theta[1].sin_cos();
    let z = S::cst(0.0);
    [
        [cb, z, sb],
        [sa * sb, ca, -sa * cb],
        [-ca * sb, sa, ca * cb],
    ]
}

#[inline]
pub fn mat_vec<S: Real>(m: &[[S; 3]; 3], v: V3<S>) -> V3<S> {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

#[inline]
pub fn mat_t_vec<S: Real>(m: &[[S; 3]; 3], v: V3<S>) -> V3<S> {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

/// Angle between two vectors in degrees, by atan2 (accurate near 0 and 180).
#[inline]
pub fn angle_deg<S: Real>(a: V3<S>, b: V3<S>) -> S {
    norm(cross(a, b)).atan2(dot(a, b)) * RAD2DEG
}

/// Body aerodynamic force (I frame, N) and moment (body frame, N m).
pub struct BodyAero<S> {
    pub lift: V3<S>,
    pub drag: V3<S>,
    pub moment_b: V3<S>,
    pub alpha_deg: S,
}

/// Body aerodynamics at Mach `mach`, density ratio `rho_r`, for velocity `v`
/// (I), tail direction `tail` (I) and the body-frame velocity `v_b`.
#[inline]
pub fn body_aero<S: Real>(
    data: &AeroData,
    mach: S,
    rho_r: S,
    v: V3<S>,
    tail: V3<S>,
    v_b: V3<S>,
) -> BodyAero<S> {
    let speed = norm(v);
    let alpha_deg = angle_deg(tail, v);
    let [cl, cd, cm] = data
        .body
        .interp([mach, alpha_deg], [col::LIFT, col::DRAG, col::TRQ]);
    let k = rho_r * 1000.0;
    let lift = scale(k * cl, cross(v, cross(tail, v)));
    let drag = scale(-(k * cd * speed), v);
    let ez: V3<S> = v3c([0.0, 0.0, 1.0]);
    let moment_b = scale(k * cm * speed, cross(ez, v_b));
    BodyAero {
        lift,
        drag,
        moment_b,
        alpha_deg,
    }
}

/// Wind-frame lift directions e1, e2 (I) for unit velocity `vhat`: the
/// smallest rotation taking -e_z onto vhat, applied to e_x and e_y.
#[inline]
pub fn wind_axes<S: Real>(vhat: V3<S>) -> (V3<S>, V3<S>) {
    // a = -e_z; w = a x vhat = (vhat_y, -vhat_x, 0); c = a . vhat = -vhat_z.
    let w = [vhat[1], -vhat[0], S::cst(0.0)];
    let c = -vhat[2];
    let k = (c + 1.0).recip();
    // R_W e_x = c e_x + w x e_x + w w_x / (1 + c); w x e_x = (0, w_z, -w_y).
    let e1 = [
        c + w[0] * w[0] * k,
        w[2] + w[1] * w[0] * k,
        -w[1] + w[2] * w[0] * k,
    ];
    // w x e_y = (-w_z, 0, w_x).
    let e2 = [
        -w[2] + w[0] * w[1] * k,
        c + w[1] * w[1] * k,
        w[0] + w[2] * w[1] * k,
    ];
    (e1, e2)
}

/// Fin state: force (I, N) and per-plane angles (deg).
pub struct FinAero<S> {
    pub force: V3<S>,
    pub alpha1_deg: S,
    pub alpha2_deg: S,
}

/// Unit velocity, with a fixed direction (straight down) at rest where any
/// direction serves.
#[inline]
pub fn unit_velocity<S: Real>(v: V3<S>, speed: S) -> V3<S> {
    if speed.val() > 1e-12 {
        scale(speed.recip(), v)
    } else {
        v3c([0.0, 0.0, -1.0])
    }
}

/// Per-plane fin angles (deg) for unit velocity and tail direction.
#[inline]
pub fn fin_angles<S: Real>(vhat: V3<S>, tail: V3<S>, e1: V3<S>, e2: V3<S>) -> (S, S) {
    let cx = cross(vhat, tail);
    let ct = dot(vhat, tail);
    let a1 = dot(cx, e2).atan2(ct) * RAD2DEG;
    let a2 = -(dot(cx, e1).atan2(ct) * RAD2DEG);
    (a1, a2)
}

#[inline]
pub fn fin_aero<S: Real>(
    data: &AeroData,
    mach: S,
    rho_r: S,
    v: V3<S>,
    tail: V3<S>,
    u_fin: [S; 2],
) -> FinAero<S> {
    let speed = norm(v);
    let vhat = unit_velocity(v, speed);
    let (e1, e2) = wind_axes(vhat);
    let (alpha1_deg, alpha2_deg) = fin_angles(vhat, tail, e1, e2);
    let [k_lin, k_const, s] = data
        .fins
        .interp([mach], [col::FIN_LIN, col::FIN_CONST, col::FIN_SCALE]);
    let v2 = speed * speed;
    let l1 = u_fin[0] * v2 * s;
    let l2 = u_fin[1] * v2 * s;
    let d = k_lin
        * ((alpha2_deg * DEG2RAD).cos() * l1 * l1 + (alpha1_deg * DEG2RAD).cos() * l2 * l2)
        + k_const * (l1 * l1 + l2 * l2);
    let k = rho_r * 1000.0;
    let force = scale(k, sub(add(scale(l1, e1), scale(l2, e2)), scale(d, vhat)));
    FinAero {
        force,
        alpha1_deg,
        alpha2_deg,
    }
}

/// No-stall command box at (mach, alpha1, alpha2): [(lower1, upper1), (lower2, upper2)]
/// as signed bounds (lower is negative).
#[inline]
pub fn fin_box<S: Real>(data: &AeroData, mach: S, alpha1: S, alpha2: S) -> [(S, S); 2] {
    let [u1, l1, u2, l2] = data.fin_limits.interp(
        [mach, alpha1, alpha2],
        [col::UPPER1, col::LOWER1, col::UPPER2, col::LOWER2],
    );
    [(-l1, u1), (-l2, u2)]
}
