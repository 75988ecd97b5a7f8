//! A 3-DoF point-mass lander with the booster's two-phase structure: a glide
//! phase steered by a bounded divert acceleration (a stand-in for aerodynamic
//! control, no thrust, constant mass), then a powered descent with thrust
//! bounds. It is small and its reachable ignition set has an exact convex
//! reference ([`lcvx`]), so the generic SCP and reachability engine can be
//! checked against known answers.

pub mod lcvx;
mod params;

use crate::env::G0;
use crate::model::{
    ignition_node, Affine, Bound, Dims, Model, NodalConstraint, PathValue, Phase, Var,
};
use crate::scalar::*;
pub use params::{LanderInitial, LanderParams, LanderParamsError, LanderScales, LanderTarget};

/// State and control layout.
pub mod ix {
    /// Mass.
    pub const M: usize = 0;
    /// Position (3).
    pub const R: usize = 1;
    /// Velocity (3).
    pub const V: usize = 4;
    pub const NX: usize = 7;
    /// Divert acceleration (3), active on the aero phase.
    pub const A: usize = 0;
    /// Thrust in newtons (3), active on the powered phase.
    pub const T: usize = 3;
    pub const NU: usize = 6;
}

/// CTCS constraint order (augmented state index).
pub const CTCS_NAMES: [&str; 1] = ["thrust_min"];
/// Scale S of the CTCS integrand (S max(0, rho_min - |T|) / rho_max)^2.
pub const CTCS_THRUST_MIN_SCALE: f64 = 10.0;
/// Below this fraction of the maximum thrust the reference thrust has no
/// usable direction and the minimum-thrust half-space points up instead.
const THRUST_DIRECTION_FLOOR: f64 = 1e-6;
/// Distance from the target inside which a re-integrated flight's glideslope
/// angle is not reported, m (the booster's default `glideslope_min_range_m`).
/// At the cone's apex the angle is undefined: a touchdown a metre beside the
/// target reads as 90 deg, which is a landing miss (held to the acceptance's
/// landing tolerance), not a glideslope violation.
const GLIDESLOPE_REPORT_MIN_RANGE_M: f64 = 20.0;

/// The lander model; construct it with [`Lander::new`] so that the parameters
/// are known to be valid.
#[derive(Debug, Clone, PartialEq)]
pub struct Lander {
    params: LanderParams,
}

impl Lander {
    pub fn new(params: LanderParams) -> Result<Self, LanderParamsError> {
        params.validate()?;
        Ok(Self { params })
    }

    /// The example scenario of [`LanderParams::example`].
    pub fn example() -> Self {
        Self {
            params: LanderParams::example(),
        }
    }

    pub fn params(&self) -> &LanderParams {
        &self.params
    }

    /// Direction of the minimum-thrust half-space at a reference thrust.
    pub fn thrust_min_direction(&self, t_ref: [f64; 3]) -> [f64; 3] {
        let n = (t_ref[0] * t_ref[0] + t_ref[1] * t_ref[1] + t_ref[2] * t_ref[2]).sqrt();
        if n > THRUST_DIRECTION_FLOOR * self.params.thrust_max_n {
            [t_ref[0] / n, t_ref[1] / n, t_ref[2] / n]
        } else {
            [0.0, 0.0, 1.0]
        }
    }
}

impl Model for Lander {
    fn dims(&self) -> Dims {
        Dims {
            nx: ix::NX,
            nu: ix::NU,
            nc: CTCS_NAMES.len(),
        }
    }

    fn rates<S: Real>(&self, x: &[S], u: &[S], phase: Phase, dx: &mut [S], ctcs: &mut [S]) {
        let p = &self.params;
        let m = x[ix::M];
        let g = v3c::<S>(p.gravity_m_s2);
        let zero = S::cst(0.0);
        let (acc, mdot, thrust_min) = match phase {
            Phase::Aero => {
                let a = [u[ix::A], u[ix::A + 1], u[ix::A + 2]];
                (add(g, a), zero, zero)
            }
            Phase::Powered => {
                let t = [u[ix::T], u[ix::T + 1], u[ix::T + 2]];
                let thrust = norm(t);
                let h = pos(S::cst(p.thrust_min_n) - thrust)
                    * (p.thrust_min_ctcs_scale / p.thrust_max_n);
                (
                    add(g, scale(m.recip(), t)),
                    -(thrust / (G0 * p.isp_s)),
                    h * h,
                )
            }
        };
        dx[ix::M] = mdot;
        dx[ix::R..ix::R + 3].copy_from_slice(&x[ix::V..ix::V + 3]);
        dx[ix::V..ix::V + 3].copy_from_slice(&acc);
        ctcs[0] = thrust_min;
    }

    fn state_scale(&self) -> Vec<f64> {
        let s = &self.params.scaling;
        let mut v = vec![s.mass_kg];
        v.extend([s.position_m; 3]);
        v.extend([s.velocity_m_s; 3]);
        v
    }

    fn control_scale(&self) -> Vec<f64> {
        let p = &self.params;
        let mut v = vec![p.divert_accel_max_m_s2; 3];
        v.extend([p.thrust_max_n; 3]);
        v
    }

    fn dilation_scale(&self) -> f64 {
        self.params.scaling.dilation_s
    }

    fn control_active(&self, j: usize, node: usize, nodes: usize) -> bool {
        let ign = ignition_node(nodes);
        if j < ix::T {
            node <= ign
        } else {
            node >= ign
        }
    }

    fn nodal_constraints(
        &self,
        node: usize,
        nodes: usize,
        _x_ref: &[f64],
        u_ref: &[f64],
    ) -> Vec<NodalConstraint> {
        let p = &self.params;
        let ign = ignition_node(nodes);
        let mut out = vec![NodalConstraint::NonNeg(
            "dry_mass",
            Affine::var(Var::X(ix::M), 1.0).offset(-p.m_dry_kg),
        )];
        if node <= ign {
            let a = |i| Affine::var(Var::U(ix::A + i), 1.0);
            out.push(NodalConstraint::Soc(
                "divert_max",
                Affine::constant(p.divert_accel_max_m_s2),
                vec![a(0), a(1), a(2)],
            ));
        }
        if node >= ign {
            let t = |i| Affine::var(Var::U(ix::T + i), 1.0);
            out.push(NodalConstraint::Soc(
                "thrust_max",
                Affine::constant(p.thrust_max_n),
                vec![t(0), t(1), t(2)],
            ));
            // |T| >= rho_min is nonconvex; the half-space T_hat . T >= rho_min
            // lies inside it (|T| >= T_hat . T), so the linearization is a
            // convex restriction. All three components are always named so the
            // sparsity does not depend on the reference.
            let d = self.thrust_min_direction([u_ref[ix::T], u_ref[ix::T + 1], u_ref[ix::T + 2]]);
            out.push(NodalConstraint::NonNeg(
                "thrust_min",
                Affine::var(Var::U(ix::T), d[0])
                    .plus(Var::U(ix::T + 1), d[1])
                    .plus(Var::U(ix::T + 2), d[2])
                    .offset(-p.thrust_min_n),
            ));
            let tgt = p.target.position_m;
            let rel = |i: usize| Affine::var(Var::X(ix::R + i), 1.0).offset(-tgt[i]);
            out.push(NodalConstraint::Soc(
                "glideslope",
                Affine::var(Var::X(ix::R + 2), (p.glideslope_deg * DEG2RAD).tan())
                    .offset(-(p.glideslope_deg * DEG2RAD).tan() * tgt[2]),
                vec![rel(0), rel(1)],
            ));
            if let Some(theta) = p.pointing_max_deg {
                out.push(NodalConstraint::Soc(
                    "pointing",
                    Affine::var(Var::U(ix::T + 2), 1.0 / (theta * DEG2RAD).cos()),
                    vec![t(0), t(1), t(2)],
                ));
            }
        }
        out
    }

    fn initial_state(&self) -> Vec<f64> {
        let i = &self.params.initial;
        let mut x = vec![i.mass_kg];
        x.extend(i.position_m);
        x.extend(i.velocity_m_s);
        x
    }

    fn terminal_conditions(&self) -> Vec<(usize, f64)> {
        let t = &self.params.target;
        (0..3)
            .map(|i| (ix::R + i, t.position_m[i]))
            .chain((0..3).map(|i| (ix::V + i, t.velocity_m_s[i])))
            .collect()
    }

    fn mass_index(&self) -> usize {
        ix::M
    }

    fn position_indices(&self) -> [usize; 3] {
        [ix::R, ix::R + 1, ix::R + 2]
    }

    fn velocity_indices(&self) -> [usize; 3] {
        [ix::V, ix::V + 1, ix::V + 2]
    }

    fn dilation_bounds(&self) -> [(f64, f64); 2] {
        self.params.phases.dilation_bounds_s()
    }

    fn ctcs_names(&self) -> Vec<&'static str> {
        CTCS_NAMES.to_vec()
    }

    fn path_values(&self, x: &[f64], u: &[f64], phase: Phase) -> Vec<PathValue> {
        let p = &self.params;
        let pv = PathValue::new;
        let mut out = vec![pv("mass", "kg", x[ix::M], p.m_dry_kg, Bound::Lower)];
        match phase {
            Phase::Aero => {
                let a = norm([u[ix::A], u[ix::A + 1], u[ix::A + 2]]);
                out.push(pv(
                    "divert_accel",
                    "m/s^2",
                    a,
                    p.divert_accel_max_m_s2,
                    Bound::Upper,
                ));
            }
            Phase::Powered => {
                let t = [u[ix::T], u[ix::T + 1], u[ix::T + 2]];
                let thrust = norm(t);
                out.push(pv("thrust_min", "N", thrust, p.thrust_min_n, Bound::Lower));
                out.push(pv("thrust_max", "N", thrust, p.thrust_max_n, Bound::Upper));
                if let Some(limit) = p.pointing_max_deg {
                    let off_vertical = norm2(t[0], t[1]).atan2(t[2]) * RAD2DEG;
                    out.push(pv("pointing", "deg", off_vertical, limit, Bound::Upper));
                }
                let tgt = p.target.position_m;
                let rel = [0, 1, 2].map(|i| x[ix::R + i] - tgt[i]);
                if norm(rel) > GLIDESLOPE_REPORT_MIN_RANGE_M {
                    // Angle of the line of sight to the target from the
                    // vertical: the cone holds it at or below the limit.
                    let angle = norm2(rel[0], rel[1]).atan2(rel[2]) * RAD2DEG;
                    out.push(pv(
                        "glideslope",
                        "deg",
                        angle,
                        p.glideslope_deg,
                        Bound::Upper,
                    ));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nodal_constraint_sparsity_does_not_depend_on_reference() {
        let l = Lander::example();
        let x = l.initial_state();
        let nodes = 41;
        for node in [0, 19, 20, 21, 40] {
            let zero = l.nodal_constraints(node, nodes, &x, &[0.0; 6]);
            let thrusting = l.nodal_constraints(node, nodes, &x, &[1.0, 2.0, 3.0, 5e3, -2e3, 2e4]);
            assert_eq!(zero.len(), thrusting.len());
            for (a, b) in zero.iter().zip(&thrusting) {
                assert_eq!(a.name(), b.name());
                let vars = |c: &NodalConstraint| -> Vec<Var> {
                    match c {
                        NodalConstraint::NonNeg(_, e) => e.terms.iter().map(|t| t.0).collect(),
                        NodalConstraint::Soc(_, t, v) => t
                            .terms
                            .iter()
                            .chain(v.iter().flat_map(|e| e.terms.iter()))
                            .map(|t| t.0)
                            .collect(),
                    }
                };
                assert_eq!(vars(a), vars(b), "node {node} {}", a.name());
            }
        }
    }

    #[test]
    fn thrust_min_linearization_is_exact_along_reference_direction() {
        let l = Lander::example();
        let x = l.initial_state();
        let t_ref = [3e3, -4e3, 1.2e4];
        let n = (3e3f64.powi(2) + 4e3f64.powi(2) + 1.2e4f64.powi(2)).sqrt();
        let cons = l.nodal_constraints(30, 41, &x, &[0.0, 0.0, 0.0, t_ref[0], t_ref[1], t_ref[2]]);
        let c = cons.iter().find(|c| c.name() == "thrust_min").unwrap();
        // Along the reference direction the half-space boundary is |T| = rho_min.
        let rho = l.params().thrust_min_n;
        let on = [
            0.0,
            0.0,
            0.0,
            t_ref[0] * rho / n,
            t_ref[1] * rho / n,
            t_ref[2] * rho / n,
        ];
        assert!(c.violation(&x, &on).abs() < 1e-9 * rho);
        let zero_ref = l.nodal_constraints(30, 41, &x, &[0.0; 6]);
        let c0 = zero_ref.iter().find(|c| c.name() == "thrust_min").unwrap();
        assert!((c0.violation(&x, &[0.0, 0.0, 0.0, 0.0, 0.0, rho]).abs()) < 1e-9);
    }

    /// Each reported path value against its formula at hand-picked states.
    #[test]
    fn path_values_are_the_constraints_quantities() {
        let l = Lander::example();
        let p = l.params();
        let get = |vals: &[PathValue], name: &str| vals.iter().find(|v| v.name == name).cloned();
        let x = [1700.0, 30.0, 40.0, 100.0, 0.0, 0.0, -5.0];
        let glide = l.path_values(&x, &[1.0, 2.0, 2.0, 0.0, 0.0, 0.0], Phase::Aero);
        let names: Vec<_> = glide.iter().map(|v| v.name).collect();
        assert_eq!(names, ["mass", "divert_accel"]);
        let mass = get(&glide, "mass").unwrap();
        assert_eq!(
            (mass.value, mass.limit, mass.bound),
            (1700.0, p.m_dry_kg, Bound::Lower)
        );
        let divert = get(&glide, "divert_accel").unwrap();
        assert!((divert.value - 3.0).abs() < 1e-12);
        assert_eq!(divert.limit, p.divert_accel_max_m_s2);

        let powered = l.path_values(&x, &[0.0, 0.0, 0.0, 0.0, 3000.0, 4000.0], Phase::Powered);
        let names: Vec<_> = powered.iter().map(|v| v.name).collect();
        assert_eq!(names, ["mass", "thrust_min", "thrust_max", "glideslope"]);
        let lo = get(&powered, "thrust_min").unwrap();
        let hi = get(&powered, "thrust_max").unwrap();
        assert!((lo.value - 5000.0).abs() < 1e-9 && (hi.value - 5000.0).abs() < 1e-9);
        // 5 kN is below the 8 kN floor: 37.5% short of it.
        assert!((lo.relative_violation() - 0.375).abs() < 1e-12);
        assert!(hi.relative_violation() < 0.0);
        // Line of sight (30, 40, 100) m from the target: atan(50 / 100).
        let gs = get(&powered, "glideslope").unwrap();
        assert!((gs.value - 0.5f64.atan().to_degrees()).abs() < 1e-12);
        assert_eq!(gs.limit, p.glideslope_deg);

        // Within the apex's range no angle; with a pointing limit, the
        // thrust's angle from the vertical (3-4-5: atan(3 / 4)).
        let mut params = p.clone();
        params.pointing_max_deg = Some(30.0);
        let l = Lander::new(params).unwrap();
        let near = [1700.0, 3.0, 4.0, 10.0, 0.0, 0.0, -1.0];
        let vals = l.path_values(&near, &[0.0, 0.0, 0.0, 0.0, 3000.0, 4000.0], Phase::Powered);
        assert!(get(&vals, "glideslope").is_none());
        let pointing = get(&vals, "pointing").unwrap();
        assert!((pointing.value - 0.75f64.atan().to_degrees()).abs() < 1e-12);
        assert!(pointing.relative_violation() > 0.0);
    }

    #[test]
    fn which_constraints_act_where() {
        let l = Lander::example();
        let x = l.initial_state();
        let names = |node| -> Vec<&str> {
            l.nodal_constraints(node, 41, &x, &[0.0; 6])
                .iter()
                .map(|c| c.name())
                .collect()
        };
        assert_eq!(names(0), ["dry_mass", "divert_max"]);
        assert_eq!(
            names(20),
            [
                "dry_mass",
                "divert_max",
                "thrust_max",
                "thrust_min",
                "glideslope"
            ]
        );
        assert_eq!(
            names(40),
            ["dry_mass", "thrust_max", "thrust_min", "glideslope"]
        );
        assert!(l.control_active(ix::A, 20, 41) && !l.control_active(ix::A, 21, 41));
        assert!(l.control_active(ix::T, 20, 41) && !l.control_active(ix::T, 19, 41));
    }
}
