//! The 5-DoF booster of spec section 3: state (m, r, v, theta, omega),
//! control (thrust u_T in body frame, normalized; fin commands u1, u2).

pub mod aero;
pub mod vehicle;

use crate::aero_data::AeroData;
use crate::env::{Atmosphere, Planet, G0};
use crate::model::{Affine, Bound, Dims, Model, NodalConstraint, PathValue, Phase, Var};
use crate::scalar::*;
use aero::*;
use std::sync::Arc;
pub use vehicle::{CtcsScales, Limits, Vehicle};

/// State layout.
pub mod ix {
    pub const M: usize = 0;
    pub const R: usize = 1;
    pub const V: usize = 4;
    pub const THETA: usize = 7;
    pub const OMEGA: usize = 9;
    pub const NX: usize = 11;
    /// Controls.
    pub const UT: usize = 0;
    pub const UF: usize = 3;
    pub const NU: usize = 5;
}

/// CTCS constraint order (augmented state index).
pub const CTCS_NAMES: [&str; 6] = ["throttle_min", "alpha", "omega", "q", "q_alpha", "fin_box"];

/// Everything the booster's equations read, assembled from a scenario.
#[derive(Debug, Clone)]
pub struct Booster {
    pub planet: Planet,
    pub atmosphere: Atmosphere,
    pub data: Arc<AeroData>,
    pub vehicle: Vehicle,
    pub limits: Limits,
    pub ctcs: CtcsScales,
    pub x0: [f64; 11],
    /// Terminal target: position, velocity, attitude, rate.
    pub target: [f64; 10],
    pub dilation_bounds_s: [(f64, f64); 2],
    /// Transcription scales.
    pub scales: Scales,
    rho_ref: f64,
}

/// Nondimensionalization of the transcription.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scales {
    pub position_m: f64,
    pub velocity_m_s: f64,
    pub mass_kg: f64,
    pub angle_rad: f64,
    pub rate_rad_s: f64,
    pub dilation_s: f64,
}

impl Default for Scales {
    fn default() -> Self {
        Self {
            position_m: 1.0e4,
            velocity_m_s: 100.0,
            mass_kg: 1.0e4,
            angle_rad: 1.0,
            rate_rad_s: 0.25,
            dilation_s: 10.0,
        }
    }
}

/// Quantities along the flight that constraints and reports need.
#[derive(Debug, Clone, Copy)]
pub struct FlightCondition<S> {
    pub altitude: S,
    pub speed: S,
    pub mach: S,
    pub q_pa: S,
    pub alpha_deg: S,
    pub alpha1_deg: S,
    pub alpha2_deg: S,
}

impl Booster {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        planet: Planet,
        atmosphere: Atmosphere,
        data: Arc<AeroData>,
        vehicle: Vehicle,
        limits: Limits,
        ctcs: CtcsScales,
        x0: [f64; 11],
        target: [f64; 10],
        dilation_bounds_s: [(f64, f64); 2],
        scales: Scales,
    ) -> Self {
        let rho_ref = data.rho_ref();
        Self {
            planet,
            atmosphere,
            data,
            vehicle,
            limits,
            ctcs,
            x0,
            target,
            dilation_bounds_s,
            scales,
            rho_ref,
        }
    }

    /// The spec's reference scenario (Kerbin return to launch site).
    pub fn kerbin_reference() -> Self {
        let theta1 = -(150.0f64 / 350.0).atan();
        Self::new(
            Planet::kerbin(),
            Atmosphere {
                model: crate::env::AtmosphereModel::Table,
            },
            Arc::new(AeroData::kerbin()),
            Vehicle::kerbin_booster(),
            Limits::default(),
            CtcsScales::default(),
            [
                19_516.0, 500.0, 2500.0, 15_000.0, 0.0, -150.0, -350.0, theta1, 0.0, 0.0, 0.0,
            ],
            [0.0; 10],
            [(2.0, 400.0), (2.0, 400.0)],
            Scales::default(),
        )
    }

    /// Diagonal inertia at mass m.
    #[inline]
    pub fn inertia<S: Real>(&self, m: S) -> [S; 3] {
        let v = &self.vehicle;
        let f = (m - v.m_dry_kg) / (v.m_wet_kg - v.m_dry_kg);
        std::array::from_fn(|i| f * (v.j_wet_kgm2[i] - v.j_dry_kgm2[i]) + v.j_dry_kgm2[i])
    }

    /// Flight condition at a state (for constraints and reports).
    pub fn flight_condition<S: Real>(&self, x: &[S]) -> FlightCondition<S> {
        let r = [x[ix::R], x[ix::R + 1], x[ix::R + 2]];
        let v = [x[ix::V], x[ix::V + 1], x[ix::V + 2]];
        let rot = attitude([x[ix::THETA], x[ix::THETA + 1]]);
        let tail = scale(S::cst(-1.0), [rot[0][2], rot[1][2], rot[2][2]]);
        let altitude = self.planet.altitude(r);
        let air = self.atmosphere.air(&self.data, altitude);
        let speed = norm(v);
        let vhat = unit_velocity(v, speed);
        let (e1, e2) = wind_axes(vhat);
        let (alpha1_deg, alpha2_deg) = fin_angles(vhat, tail, e1, e2);
        FlightCondition {
            altitude,
            speed,
            mach: speed / air.speed_of_sound,
            q_pa: air.density * speed * speed * 0.5,
            alpha_deg: angle_deg(tail, v),
            alpha1_deg,
            alpha2_deg,
        }
    }

    /// The continuous-time constraint functions g_j (<= 0 when satisfied), in
    /// the units their CTCS scales assume; `phase` decides whether the throttle
    /// floor applies.
    pub fn path_constraints<S: Real>(&self, x: &[S], u: &[S], phase: Phase) -> [S; 6] {
        let fc = self.flight_condition(x);
        let l = &self.limits;
        let throttle = norm([u[ix::UT], u[ix::UT + 1], u[ix::UT + 2]]);
        let g_thr = match phase {
            Phase::Powered => S::cst(l.throttle_min) - throttle,
            Phase::Aero => S::cst(-1.0),
        };
        let g_alpha = (fc.speed / l.v_small_m_s).tanh() * fc.alpha_deg - l.alpha_max_deg;
        let g_omega =
            norm2(x[ix::OMEGA], x[ix::OMEGA + 1]) * RAD2DEG - self.vehicle.omega_max_deg_s;
        let g_q = fc.q_pa - l.q_max_pa;
        let g_qa = fc.q_pa * fc.alpha_deg - l.q_alpha_max_pa_deg;
        let g_fin = if fc.speed.val() >= l.fin_box_min_speed_m_s {
            let bx = fin_box(&self.data, fc.mach, fc.alpha1_deg, fc.alpha2_deg);
            let mut worst = S::cst(f64::NEG_INFINITY);
            for (i, (lo, hi)) in bx.iter().enumerate() {
                let ui = u[ix::UF + i];
                for g in [ui - *hi, *lo - ui] {
                    if g.val() > worst.val() {
                        worst = g;
                    }
                }
            }
            worst
        } else {
            S::cst(-1.0)
        };
        [g_thr, g_alpha, g_omega, g_q, g_qa, g_fin]
    }

    /// The fin box at a node, linearized about the reference state:
    /// `upper_i(x) - u_i >= 0` and `u_i - lower_i(x) >= 0` to first order in
    /// (r, v, theta), on top of its CTCS term. The squared-hinge integrand
    /// has no gradient where the box is not violated, so the subproblem
    /// could not see the box until a step had crossed it: on reachability
    /// subproblems, where the fins ride the box, most rejected steps were
    /// fin-box violations the model predicted as zero. The rows are
    /// feasible at u = 0 (the tables' limits are at least 0.5), and at the
    /// reference itself they are the exact box, so verification reports
    /// them exactly. Below the box's minimum speed (or without aerodynamics)
    /// they are the travel limits, with the same terms.
    ///
    /// With `FinBoxRows::ValueOnly` the rows carry no state terms: their
    /// value at x_ref is the same box, for verification, which only reads
    /// that value, without the dual-number evaluation of the gradient.
    fn fin_box_rows(&self, x_ref: &[f64], rows: FinBoxRows) -> Vec<NodalConstraint> {
        type D = num_dual::DualSVec64<{ ix::NX }>;
        const STATES: [usize; 8] = [
            ix::R,
            ix::R + 1,
            ix::R + 2,
            ix::V,
            ix::V + 1,
            ix::V + 2,
            ix::THETA,
            ix::THETA + 1,
        ];
        let travel = self.limits.fin_travel_max;
        let active_at =
            |speed: f64| self.vehicle.aerodynamics && speed >= self.limits.fin_box_min_speed_m_s;
        // (lower, upper) of each fin as (value, gradient in STATES), or
        // None below the box's minimum speed.
        type Bound = (f64, [f64; 8]);
        let bounds: Option<[[Bound; 2]; 2]> = match rows {
            FinBoxRows::Linearized => {
                let x: Vec<D> = x_ref
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| D::from_re(v).derivative(i))
                    .collect();
                let fc = self.flight_condition(&x);
                active_at(fc.speed.val()).then(|| {
                    let bx = fin_box(&self.data, fc.mach, fc.alpha1_deg, fc.alpha2_deg);
                    let split = |b: &D| {
                        let g = |j: usize| b.eps.0.as_ref().map_or(0.0, |e| e[j]);
                        (b.re, STATES.map(g))
                    };
                    bx.map(|(lower, upper)| [split(&lower), split(&upper)])
                })
            }
            FinBoxRows::ValueOnly => {
                let fc = self.flight_condition(x_ref);
                active_at(fc.speed).then(|| {
                    let bx = fin_box(&self.data, fc.mach, fc.alpha1_deg, fc.alpha2_deg);
                    bx.map(|(lower, upper)| [(lower, [0.0; 8]), (upper, [0.0; 8])])
                })
            }
        };
        let mut out = Vec::with_capacity(4);
        for i in 0..2 {
            // sign * (bound(x) - u_i) >= 0.
            for (b, sign) in [(1, 1.0), (0, -1.0)] {
                let (value, grad) = match &bounds {
                    Some(bx) => bx[i][b],
                    None => (sign * travel, [0.0; 8]),
                };
                let mut row = Affine::var(Var::U(ix::UF + i), -sign);
                let mut constant = value;
                for (&j, &gj) in STATES.iter().zip(&grad) {
                    if rows == FinBoxRows::Linearized {
                        row = row.plus(Var::X(j), sign * gj);
                    }
                    constant -= gj * x_ref[j];
                }
                out.push(NodalConstraint::NonNeg(
                    "fin_box",
                    row.offset(sign * constant),
                ));
            }
        }
        out
    }

    /// The nodal constraints, with the fin box's rows built as `rows` says.
    fn nodal_rows(
        &self,
        node: usize,
        nodes: usize,
        x_ref: &[f64],
        u_ref: &[f64],
        rows: FinBoxRows,
    ) -> Vec<NodalConstraint> {
        let veh = &self.vehicle;
        let l = &self.limits;
        let mut out = vec![NodalConstraint::NonNeg(
            "dry_mass",
            Affine::var(Var::X(ix::M), 1.0).offset(-veh.m_dry_kg),
        )];
        let powered = node >= crate::model::ignition_node(nodes);
        if powered {
            let ut = |i| Affine::var(Var::U(ix::UT + i), 1.0);
            out.push(NodalConstraint::Soc(
                "thrust_max",
                Affine::constant(l.throttle_max),
                vec![ut(0), ut(1), ut(2)],
            ));
            // |u_T| >= throttle_min is nonconvex; the half-space through the
            // reference direction lies inside it (conservative), and keeps
            // the node values off the CTCS floor so that the squared-hinge
            // integrand only sees the chord between nodes.
            let n = (0..3)
                .map(|i| u_ref[ix::UT + i].powi(2))
                .sum::<f64>()
                .sqrt();
            let dir = if n > 1e-6 {
                [0, 1, 2].map(|i| u_ref[ix::UT + i] / n)
            } else {
                [0.0, 0.0, 1.0]
            };
            out.push(NodalConstraint::NonNeg(
                "throttle_min",
                Affine::var(Var::U(ix::UT), dir[0])
                    .plus(Var::U(ix::UT + 1), dir[1])
                    .plus(Var::U(ix::UT + 2), dir[2])
                    .offset(-l.throttle_min),
            ));
            out.push(NodalConstraint::Soc(
                "gimbal",
                Affine::var(Var::U(ix::UT + 2), (veh.gimbal_max_deg * DEG2RAD).tan()),
                vec![ut(0), ut(1)],
            ));
            let r = |i| Affine::var(Var::X(ix::R + i), 1.0);
            out.push(NodalConstraint::Soc(
                "glideslope",
                Affine::var(Var::X(ix::R + 2), (l.glideslope_deg * DEG2RAD).tan()),
                vec![r(0), r(1)],
            ));
        }
        out.push(NodalConstraint::Soc(
            "omega_max",
            Affine::constant(veh.omega_max_deg_s * DEG2RAD),
            vec![
                Affine::var(Var::X(ix::OMEGA), 1.0),
                Affine::var(Var::X(ix::OMEGA + 1), 1.0),
            ],
        ));
        for i in 0..2 {
            let u = Var::U(ix::UF + i);
            out.push(NodalConstraint::NonNeg(
                "fin_travel",
                Affine::var(u, -1.0).offset(l.fin_travel_max),
            ));
            out.push(NodalConstraint::NonNeg(
                "fin_travel",
                Affine::var(u, 1.0).offset(l.fin_travel_max),
            ));
        }
        out.extend(self.fin_box_rows(x_ref, rows));
        out
    }

    /// Whether the glideslope is checked at `x`: not within
    /// `limits.glideslope_min_range_m` of the pad, where the cone's apex
    /// turns centimetres of position into tens of degrees (a landing miss,
    /// held to the landing tolerance instead).
    fn glideslope_applies(&self, x: &[f64]) -> bool {
        norm([x[ix::R], x[ix::R + 1], x[ix::R + 2]]) > self.limits.glideslope_min_range_m
    }

    /// Fin no-stall violations summed as hinge squares (all four bounds).
    fn fin_box_integrand<S: Real>(&self, fc: &FlightCondition<S>, u: &[S]) -> S {
        if fc.speed.val() < self.limits.fin_box_min_speed_m_s {
            return S::cst(0.0);
        }
        let bx = fin_box(&self.data, fc.mach, fc.alpha1_deg, fc.alpha2_deg);
        let k = self.ctcs.fin_box;
        let mut acc = S::cst(0.0);
        for (i, (lo, hi)) in bx.iter().enumerate() {
            let ui = u[ix::UF + i];
            let a = pos(ui - *hi) * k;
            let b = pos(*lo - ui) * k;
            acc += a * a + b * b;
        }
        acc
    }
}

/// How [`Booster::fin_box_rows`] builds the fin box's rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FinBoxRows {
    /// Linearized in the state about the reference (the subproblem's rows).
    Linearized,
    /// The box at the reference alone, no state terms (verification).
    ValueOnly,
}

impl Model for Booster {
    fn dims(&self) -> Dims {
        Dims {
            nx: ix::NX,
            nu: ix::NU,
            nc: CTCS_NAMES.len(),
        }
    }

    fn rates<S: Real>(&self, x: &[S], u: &[S], phase: Phase, dx: &mut [S], ctcs: &mut [S]) {
        let veh = &self.vehicle;
        let m = x[ix::M];
        let r = [x[ix::R], x[ix::R + 1], x[ix::R + 2]];
        let v = [x[ix::V], x[ix::V + 1], x[ix::V + 2]];
        let theta = [x[ix::THETA], x[ix::THETA + 1]];
        let omega = [x[ix::OMEGA], x[ix::OMEGA + 1]];
        let rot = attitude(theta);
        let tail = [-rot[0][2], -rot[1][2], -rot[2][2]];
        let zero = S::cst(0.0);

        // Propulsion: no thrust before ignition.
        let ut = match phase {
            Phase::Powered => [u[ix::UT], u[ix::UT + 1], u[ix::UT + 2]],
            Phase::Aero => [zero; 3],
        };
        let thrust_b = scale(S::cst(veh.thrust_max_n), ut);
        let throttle = norm(ut);
        let mdot = -(throttle * (veh.thrust_max_n / (G0 * veh.isp_s)));

        let mut force = mat_vec(&rot, thrust_b);
        let mut moment_b = cross(v3c(veh.r_engine_m), thrust_b);

        let altitude = self.planet.altitude(r);
        let air = self.atmosphere.air(&self.data, altitude);
        let speed = norm(v);
        let mach = speed / air.speed_of_sound;
        let rho_r = air.density / self.rho_ref;
        let v_b = mat_t_vec(&rot, v);
        let u_fin = [u[ix::UF], u[ix::UF + 1]];
        let mut alpha_deg = angle_deg(tail, v);
        let mut fin_alphas = (zero, zero);
        if veh.aerodynamics {
            let body = body_aero(&self.data, mach, rho_r, v, tail, v_b);
            alpha_deg = body.alpha_deg;
            let fin = fin_aero(&self.data, mach, rho_r, v, tail, u_fin);
            fin_alphas = (fin.alpha1_deg, fin.alpha2_deg);
            force = add(force, add(body.lift, add(body.drag, fin.force)));
            let fin_b = mat_t_vec(&rot, fin.force);
            moment_b = add(moment_b, add(body.moment_b, cross(v3c(veh.r_fin_m), fin_b)));
        }
        let acc = add(scale(m.recip(), force), self.planet.acceleration(r, v));
        let j = self.inertia(m);

        dx[ix::M] = mdot;
        dx[ix::R..ix::R + 3].copy_from_slice(&v);
        dx[ix::V..ix::V + 3].copy_from_slice(&acc);
        dx[ix::THETA] = omega[0];
        dx[ix::THETA + 1] = omega[1];
        for i in 0..2 {
            dx[ix::OMEGA + i] = moment_b[i] / j[i] - omega[i] * veh.c_damp_per_s;
        }

        // CTCS integrands (S max(0, g))^2.
        let l = &self.limits;
        let c = &self.ctcs;
        let sq = |g: S, k: f64| {
            let h = pos(g) * k;
            h * h
        };
        ctcs[0] = match phase {
            Phase::Powered => sq(S::cst(l.throttle_min) - throttle, c.throttle_min),
            Phase::Aero => zero,
        };
        ctcs[1] = sq(
            (speed / l.v_small_m_s).tanh() * alpha_deg - l.alpha_max_deg,
            c.alpha,
        );
        ctcs[2] = sq(
            norm2(omega[0], omega[1]) * RAD2DEG - veh.omega_max_deg_s,
            c.omega,
        );
        let q = air.density * speed * speed * 0.5;
        ctcs[3] = sq(q - l.q_max_pa, c.q);
        ctcs[4] = sq(q * alpha_deg - l.q_alpha_max_pa_deg, c.q_alpha);
        let fc = FlightCondition {
            altitude,
            speed,
            mach,
            q_pa: q,
            alpha_deg,
            alpha1_deg: fin_alphas.0,
            alpha2_deg: fin_alphas.1,
        };
        ctcs[5] = if veh.aerodynamics {
            self.fin_box_integrand(&fc, u)
        } else {
            zero
        };
    }

    fn state_scale(&self) -> Vec<f64> {
        let s = &self.scales;
        let mut v = vec![s.mass_kg];
        v.extend([s.position_m; 3]);
        v.extend([s.velocity_m_s; 3]);
        v.extend([s.angle_rad; 2]);
        v.extend([s.rate_rad_s; 2]);
        v
    }

    fn control_scale(&self) -> Vec<f64> {
        vec![1.0; ix::NU]
    }

    fn dilation_scale(&self) -> f64 {
        self.scales.dilation_s
    }

    fn control_active(&self, j: usize, node: usize, nodes: usize) -> bool {
        if j < ix::UF {
            node >= crate::model::ignition_node(nodes)
        } else {
            true
        }
    }

    fn nodal_constraints(
        &self,
        node: usize,
        nodes: usize,
        x_ref: &[f64],
        u_ref: &[f64],
    ) -> Vec<NodalConstraint> {
        self.nodal_rows(node, nodes, x_ref, u_ref, FinBoxRows::Linearized)
    }

    fn nodal_constraints_at(
        &self,
        node: usize,
        nodes: usize,
        x: &[f64],
        u: &[f64],
    ) -> Vec<NodalConstraint> {
        self.nodal_rows(node, nodes, x, u, FinBoxRows::ValueOnly)
    }

    fn initial_state(&self) -> Vec<f64> {
        self.x0.to_vec()
    }

    fn terminal_conditions(&self) -> Vec<(usize, f64)> {
        (0..10).map(|i| (ix::R + i, self.target[i])).collect()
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
        self.dilation_bounds_s
    }

    fn ctcs_names(&self) -> Vec<&'static str> {
        CTCS_NAMES.to_vec()
    }

    fn nodal_checked_at(&self, name: &str, x: &[f64]) -> bool {
        name != "glideslope" || self.glideslope_applies(x)
    }

    fn path_values(&self, x: &[f64], u: &[f64], phase: Phase) -> Vec<PathValue> {
        let fc = self.flight_condition(x);
        let l = &self.limits;
        let veh = &self.vehicle;
        let pv = PathValue::new;
        let omega = norm2(x[ix::OMEGA], x[ix::OMEGA + 1]) * RAD2DEG;
        let mut out = vec![
            pv("mass", "kg", x[ix::M], veh.m_dry_kg, Bound::Lower),
            pv(
                "alpha_weighted",
                "deg",
                (fc.speed / l.v_small_m_s).tanh() * fc.alpha_deg,
                l.alpha_max_deg,
                Bound::Upper,
            ),
            pv("omega", "deg/s", omega, veh.omega_max_deg_s, Bound::Upper),
            pv("q", "Pa", fc.q_pa, l.q_max_pa, Bound::Upper),
            pv(
                "q_alpha",
                "Pa deg",
                fc.q_pa * fc.alpha_deg,
                l.q_alpha_max_pa_deg,
                Bound::Upper,
            ),
        ];
        if fc.speed >= l.fin_box_min_speed_m_s {
            // Fin commands as a fraction of their no-stall bound (limit 1).
            let bx = fin_box(&self.data, fc.mach, fc.alpha1_deg, fc.alpha2_deg);
            let ratio = (0..2)
                .map(|i| {
                    let ui = u[ix::UF + i];
                    let (lo, hi) = bx[i];
                    if ui >= 0.0 {
                        ui / hi.max(1e-9)
                    } else {
                        ui / lo.min(-1e-9)
                    }
                })
                .fold(0.0, f64::max);
            out.push(pv("fin_stall_ratio", "-", ratio, 1.0, Bound::Upper));
        }
        if phase == Phase::Powered {
            let thr = norm([u[ix::UT], u[ix::UT + 1], u[ix::UT + 2]]);
            out.push(pv("throttle_min", "-", thr, l.throttle_min, Bound::Lower));
            out.push(pv("throttle_max", "-", thr, l.throttle_max, Bound::Upper));
            let gimbal = norm2(u[ix::UT], u[ix::UT + 1]).atan2(u[ix::UT + 2]) * RAD2DEG;
            out.push(pv(
                "gimbal",
                "deg",
                gimbal,
                veh.gimbal_max_deg,
                Bound::Upper,
            ));
            let gs = norm2(x[ix::R], x[ix::R + 1]).atan2(x[ix::R + 2]) * RAD2DEG;
            if self.glideslope_applies(x) {
                out.push(pv("glideslope", "deg", gs, l.glideslope_deg, Bound::Upper));
            }
        }
        out
    }
}
