//! Reference solutions of the lander's two-phase problem by lossless
//! convexification (Açıkmeşe & Ploen 2007, Blackmore et al. 2010), solved
//! directly with Clarabel, independent of the SCP.
//!
//! The phase durations are fixed at tau_a/2 and tau_p/2. On a uniform grid of
//! K intervals per phase the controls are piecewise linear (first-order hold)
//! and the double integrator is discretized exactly. The glide phase is linear
//! with a ball of divert accelerations. The powered phase uses z = ln m,
//! u = T/m and the slack sigma >= |u|, with the thrust bounds
//! rho_min e^-z <= sigma <= rho_max e^-z replaced by their second-order
//! (lower) and first-order (upper) expansions about
//! z0(t) = ln(m_ign - rho_max t / (g0 Isp)); both expansions are conservative,
//! so a tight solution (|u| = sigma) is feasible for the true problem.
//!
//! Whereas the SCP enforces the thrust-only constraints at its nodes, this
//! grid enforces them at every grid node, and FOH acts on u = T/m rather than
//! on T; both differences vanish as the grids are refined.
//!
//! The set of ignition points r(1/2) from which a landing is feasible is the
//! projection of a convex set, so its support function is one conic problem
//! per direction ([`SupportProblem`]). Its maximizers are tight except, for a
//! few directions, at one isolated node where the glideslope becomes active
//! (a state-constraint contact point; in the example 3 of 100 directions, up
//! to 5% slack at that node). By the relaxation theorem the relaxed set is the
//! closure of the continuous-time reachable set, so the support is an upper
//! bound for every landing and is attained wherever the maximizer is tight.

use super::{ix, Lander, LanderParams, LanderParamsError};
use crate::env::G0;
use crate::model::{Model, Phase};
use crate::scalar::DEG2RAD;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// Weight of the fuel tiebreak in the support objective, per unit log-mass
/// and per unit |d| in position-scale units. Without it the thrust slack is
/// free and the interior-point solution is not tight; the price is a support
/// value that may fall short of the exact one by at most
/// [`SupportSolution::gap_bound_m`].
const FUEL_TIEBREAK: f64 = 1e-3;

/// Why a reference solution could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LcvxError {
    #[error(transparent)]
    Params(#[from] LanderParamsError),
    #[error("intervals_per_phase = {0}: must be at least 2")]
    Intervals(usize),
    #[error("direction = {0:?}: must be finite and nonzero")]
    Direction([f64; 3]),
    #[error(
        "nodes = {nodes}: the SCP grid must have an odd node count whose half-interval count divides intervals_per_phase = {intervals_per_phase}"
    )]
    Nodes {
        nodes: usize,
        intervals_per_phase: usize,
    },
    #[error("no feasible landing: Clarabel reports {0}")]
    Infeasible(String),
    #[error("Clarabel did not solve the problem: {0}")]
    Solver(String),
}

/// One grid node of a reference trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct LcvxSample {
    /// Physical time from the start.
    pub t_s: f64,
    pub mass_kg: f64,
    pub position_m: [f64; 3],
    pub velocity_m_s: [f64; 3],
    /// Divert acceleration (glide nodes and the ignition node; zero after).
    pub divert_accel_m_s2: [f64; 3],
    /// Thrust u m (ignition node and after; zero before).
    pub thrust_n: [f64; 3],
    /// u = T/m (zero before ignition).
    pub thrust_accel_m_s2: [f64; 3],
    /// The slack sigma >= |u| (zero before ignition).
    pub sigma_m_s2: f64,
}

/// A reference trajectory on 2K + 1 grid nodes; node K is the ignition.
#[derive(Debug, Clone, PartialEq)]
pub struct LcvxTrajectory {
    pub intervals_per_phase: usize,
    /// Physical durations of the glide and powered phases.
    pub phase_durations_s: [f64; 2],
    pub samples: Vec<LcvxSample>,
}

/// The minimum-fuel landing.
#[derive(Debug, Clone, PartialEq)]
pub struct LcvxSolution {
    pub fuel_kg: f64,
    /// r(tau = 1/2).
    pub ignition_position_m: [f64; 3],
    pub ignition_velocity_m_s: [f64; 3],
    pub trajectory: LcvxTrajectory,
    /// Clarabel's own solve time and interior-point iterations.
    pub solve_time_s: f64,
    pub iterations: u32,
}

/// The support function of the reachable ignition set in one direction.
#[derive(Debug, Clone, PartialEq)]
pub struct SupportSolution {
    pub direction: [f64; 3],
    /// direction . point_m.
    pub support_m: f64,
    /// The maximizing ignition point.
    pub point_m: [f64; 3],
    /// The exact support h(d) of this grid's relaxed problem satisfies
    /// support_m <= h(d) <= support_m + gap_bound_m (up to solver tolerance),
    /// the cost of the fuel tiebreak.
    pub gap_bound_m: f64,
    /// Fuel of the maximizing trajectory.
    pub fuel_kg: f64,
    pub trajectory: LcvxTrajectory,
    /// Clarabel's own solve time and interior-point iterations.
    pub solve_time_s: f64,
    pub iterations: u32,
}

/// The minimum-fuel landing of `params` with fixed phase durations.
pub fn min_fuel(
    params: &LanderParams,
    intervals_per_phase: usize,
) -> Result<LcvxSolution, LcvxError> {
    let mut prob = Problem::new(params, intervals_per_phase, Objective::MinFuel)?;
    let x = prob.solve()?;
    let trajectory = prob.trajectory(&x);
    let ign = &trajectory.samples[intervals_per_phase];
    Ok(LcvxSolution {
        fuel_kg: prob.fuel_kg(&x),
        ignition_position_m: ign.position_m,
        ignition_velocity_m_s: ign.velocity_m_s,
        solve_time_s: prob.solver.solution.solve_time,
        iterations: prob.solver.solution.iterations,
        trajectory,
    })
}

/// max direction . r(1/2) over every feasible landing (one-shot form of
/// [`SupportProblem`]).
pub fn max_support(
    params: &LanderParams,
    direction: [f64; 3],
    intervals_per_phase: usize,
) -> Result<SupportSolution, LcvxError> {
    SupportProblem::new(params, intervals_per_phase)?.solve(direction)
}

/// The support problem built once; each direction only replaces the linear
/// cost and re-solves.
pub struct SupportProblem {
    prob: Problem,
}

impl SupportProblem {
    pub fn new(params: &LanderParams, intervals_per_phase: usize) -> Result<Self, LcvxError> {
        Ok(Self {
            prob: Problem::new(
                params,
                intervals_per_phase,
                Objective::Support([0.0, 0.0, 1.0]),
            )?,
        })
    }

    /// max direction . r(1/2); `direction` need not be a unit vector (the
    /// support is positively homogeneous) but must be finite and nonzero.
    pub fn solve(&mut self, direction: [f64; 3]) -> Result<SupportSolution, LcvxError> {
        let dn = (direction.iter().map(|c| c * c).sum::<f64>()).sqrt();
        if !(dn.is_finite() && dn > 0.0) {
            return Err(LcvxError::Direction(direction));
        }
        let q = cost(&self.prob.lay, Objective::Support(direction));
        self.prob
            .solver
            .update_q(&q)
            .map_err(|e| LcvxError::Solver(e.to_string()))?;
        let x = self.prob.solve()?;
        let trajectory = self.prob.trajectory(&x);
        let point_m = trajectory.samples[self.prob.lay.k].position_m;
        Ok(SupportSolution {
            direction,
            support_m: dot3(direction, point_m),
            point_m,
            gap_bound_m: self.prob.units.l * FUEL_TIEBREAK * dn * self.prob.zeta_range(),
            fuel_kg: self.prob.fuel_kg(&x),
            solve_time_s: self.prob.solver.solution.solve_time,
            iterations: self.prob.solver.solution.iterations,
            trajectory,
        })
    }
}

impl LcvxTrajectory {
    /// The active control of `phase` at grid interval `j` (0-based within the
    /// phase) and fraction `s` in [0, 1], as the Lander's control vector.
    fn control(&self, phase: Phase, j: usize, s: f64) -> [f64; ix::NU] {
        let k = self.intervals_per_phase;
        let (a, b) = match phase {
            Phase::Aero => (&self.samples[j], &self.samples[j + 1]),
            Phase::Powered => (&self.samples[k + j], &self.samples[k + j + 1]),
        };
        let mut u = [0.0; ix::NU];
        for i in 0..3 {
            match phase {
                Phase::Aero => {
                    u[ix::A + i] = (1.0 - s) * a.divert_accel_m_s2[i] + s * b.divert_accel_m_s2[i]
                }
                Phase::Powered => u[ix::T + i] = (1.0 - s) * a.thrust_n[i] + s * b.thrust_n[i],
            }
        }
        u
    }

    /// Re-integrates the Lander's own equations from its initial state with
    /// the piecewise-linear divert acceleration and thrust of this trajectory
    /// (classic RK4, `steps_per_interval` steps per grid interval); the state
    /// at every grid node.
    pub fn reintegrate(&self, lander: &Lander, steps_per_interval: usize) -> Vec<[f64; ix::NX]> {
        let k = self.intervals_per_phase;
        let n = steps_per_interval.max(1);
        let mut x = [0.0; ix::NX];
        x.copy_from_slice(&lander.initial_state());
        let mut out = vec![x];
        for (phase, dur) in [
            (Phase::Aero, self.phase_durations_s[0]),
            (Phase::Powered, self.phase_durations_s[1]),
        ] {
            let h = dur / (k * n) as f64;
            for j in 0..k {
                for step in 0..n {
                    let s0 = step as f64 / n as f64;
                    let s1 = (step as f64 + 0.5) / n as f64;
                    let s2 = (step as f64 + 1.0) / n as f64;
                    let (u0, u1, u2) = (
                        self.control(phase, j, s0),
                        self.control(phase, j, s1),
                        self.control(phase, j, s2),
                    );
                    x = rk4_step(lander, phase, &x, [&u0, &u1, &u2], h);
                }
                out.push(x);
            }
        }
        out
    }

    /// States and controls at the nodes of an SCP grid of `nodes` nodes
    /// (uniform in tau, ignition at node (nodes-1)/2), in the Lander's layout;
    /// the controls follow [`Model::control_active`](crate::model::Model):
    /// divert acceleration up to the ignition node, thrust from it on.
    #[allow(clippy::type_complexity)]
    pub fn at_nodes(
        &self,
        nodes: usize,
    ) -> Result<(Vec<[f64; ix::NX]>, Vec<[f64; ix::NU]>), LcvxError> {
        let k = self.intervals_per_phase;
        let bad = LcvxError::Nodes {
            nodes,
            intervals_per_phase: k,
        };
        if nodes < 3 || nodes.is_multiple_of(2) || !k.is_multiple_of((nodes - 1) / 2) {
            return Err(bad);
        }
        let half = (nodes - 1) / 2;
        let stride = k / half;
        let mut xs = Vec::with_capacity(nodes);
        let mut us = Vec::with_capacity(nodes);
        for n in 0..nodes {
            let s = &self.samples[n * stride];
            let mut x = [0.0; ix::NX];
            x[ix::M] = s.mass_kg;
            x[ix::R..ix::R + 3].copy_from_slice(&s.position_m);
            x[ix::V..ix::V + 3].copy_from_slice(&s.velocity_m_s);
            let mut u = [0.0; ix::NU];
            if n <= half {
                u[ix::A..ix::A + 3].copy_from_slice(&s.divert_accel_m_s2);
            }
            if n >= half {
                u[ix::T..ix::T + 3].copy_from_slice(&s.thrust_n);
            }
            xs.push(x);
            us.push(u);
        }
        Ok((xs, us))
    }

    /// Largest relative thrust slack (sigma - |u|) / sigma on the powered grid:
    /// zero when the convexification is lossless (see the module notes for
    /// the isolated glideslope-contact exception of support maximizers).
    pub fn max_relative_slack(&self) -> f64 {
        self.samples[self.intervals_per_phase..]
            .iter()
            .map(|s| (s.sigma_m_s2 - norm3(s.thrust_accel_m_s2)) / s.sigma_m_s2)
            .fold(0.0, f64::max)
    }
}

fn rk4_step(
    lander: &Lander,
    phase: Phase,
    x: &[f64; ix::NX],
    u: [&[f64; ix::NU]; 3],
    h: f64,
) -> [f64; ix::NX] {
    let f = |x: &[f64; ix::NX], u: &[f64; ix::NU]| {
        let mut dx = [0.0; ix::NX];
        let mut c = [0.0; 1];
        lander.rates(x, u, phase, &mut dx, &mut c);
        dx
    };
    let axpy = |a: f64, d: &[f64; ix::NX]| std::array::from_fn(|i| x[i] + a * d[i]);
    let k1 = f(x, u[0]);
    let k2 = f(&axpy(h / 2.0, &k1), u[1]);
    let k3 = f(&axpy(h / 2.0, &k2), u[1]);
    let k4 = f(&axpy(h, &k3), u[2]);
    std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm3(a: [f64; 3]) -> f64 {
    dot3(a, a).sqrt()
}

/// Units of the conic problem: length L, velocity V, time L/V, acceleration
/// V^2/L; log-mass is taken relative to the ignition mass.
#[derive(Debug, Clone, Copy)]
struct Units {
    l: f64,
    v: f64,
    t: f64,
    acc: f64,
}

/// Variable indices: r, v on every node, a on glide nodes, u, sigma, zeta on
/// powered nodes (global node j, ignition at j = k).
#[derive(Debug, Clone, Copy)]
struct Layout {
    k: usize,
    off_a: usize,
    off_u: usize,
    off_s: usize,
    off_z: usize,
    n: usize,
}

impl Layout {
    fn new(k: usize) -> Self {
        let nodes = 2 * k + 1;
        let off_a = 6 * nodes;
        let off_u = off_a + 3 * (k + 1);
        let off_s = off_u + 3 * (k + 1);
        let off_z = off_s + (k + 1);
        Self {
            k,
            off_a,
            off_u,
            off_s,
            off_z,
            n: off_z + (k + 1),
        }
    }
    fn r(&self, j: usize, i: usize) -> usize {
        6 * j + i
    }
    fn v(&self, j: usize, i: usize) -> usize {
        6 * j + 3 + i
    }
    fn a(&self, j: usize, i: usize) -> usize {
        self.off_a + 3 * j + i
    }
    fn u(&self, j: usize, i: usize) -> usize {
        self.off_u + 3 * (j - self.k) + i
    }
    fn sigma(&self, j: usize) -> usize {
        self.off_s + (j - self.k)
    }
    fn zeta(&self, j: usize) -> usize {
        self.off_z + (j - self.k)
    }
    /// The acceleration variable acting at node j in `phase`.
    fn accel(&self, phase: Phase, j: usize, i: usize) -> usize {
        match phase {
            Phase::Aero => self.a(j, i),
            Phase::Powered => self.u(j, i),
        }
    }
}

/// c + sum coeff x_col.
#[derive(Debug, Clone, Default)]
struct Lin {
    terms: Vec<(usize, f64)>,
    c: f64,
}

impl Lin {
    fn new(terms: &[(usize, f64)], c: f64) -> Self {
        Self {
            terms: terms.to_vec(),
            c,
        }
    }
}

/// Accumulates rows of A x + s = b, s in K, in Clarabel's form.
#[derive(Default)]
struct Conic {
    rows: usize,
    ti: Vec<usize>,
    tj: Vec<usize>,
    tv: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

impl Conic {
    /// s = expr, i.e. A row = -coefficients, b = constant.
    fn row(&mut self, e: &Lin) {
        for &(j, c) in &e.terms {
            self.ti.push(self.rows);
            self.tj.push(j);
            self.tv.push(-c);
        }
        self.b.push(e.c);
        self.rows += 1;
    }
    fn zero(&mut self, e: Lin) {
        self.row(&e);
        match self.cones.last_mut() {
            Some(SupportedConeT::ZeroConeT(n)) => *n += 1,
            _ => self.cones.push(SupportedConeT::ZeroConeT(1)),
        }
    }
    fn nonneg(&mut self, e: Lin) {
        self.row(&e);
        match self.cones.last_mut() {
            Some(SupportedConeT::NonnegativeConeT(n)) => *n += 1,
            _ => self.cones.push(SupportedConeT::NonnegativeConeT(1)),
        }
    }
    /// ||v|| <= t.
    fn soc(&mut self, t: Lin, v: Vec<Lin>) {
        self.row(&t);
        for e in &v {
            self.row(e);
        }
        self.cones
            .push(SupportedConeT::SecondOrderConeT(v.len() + 1));
    }
}

#[derive(Debug, Clone, Copy)]
enum Objective {
    MinFuel,
    Support([f64; 3]),
}

/// One assembled LCvx problem and its solver.
struct Problem {
    params: LanderParams,
    lay: Layout,
    units: Units,
    /// Expansion points zeta0 = ln(m0(t)/m_ign) and the upper bounds
    /// ln(1 - rho_min t/(g0 Isp m_ign)) on the powered nodes.
    zeta_lo: Vec<f64>,
    zeta_hi: Vec<f64>,
    solver: DefaultSolver<f64>,
}

impl Problem {
    fn new(params: &LanderParams, k: usize, objective: Objective) -> Result<Self, LcvxError> {
        params.validate()?;
        if k < 2 {
            return Err(LcvxError::Intervals(k));
        }
        let p = params;
        let l = p.scaling.position_m;
        let v = p.scaling.velocity_m_s;
        let units = Units {
            l,
            v,
            t: l / v,
            acc: v * v / l,
        };
        let lay = Layout::new(k);
        let m_ign = p.initial.mass_kg;
        let alpha = 1.0 / (G0 * p.isp_s);
        let dur = [0.5 * p.phases.tau_a_guess_s, 0.5 * p.phases.tau_p_guess_s];
        let h = [dur[0] / k as f64 / units.t, dur[1] / k as f64 / units.t];
        let g: [f64; 3] = std::array::from_fn(|i| p.gravity_m_s2[i] / units.acc);
        let beta = units.v / (G0 * p.isp_s);
        let zeta_lo: Vec<f64> = (0..=k)
            .map(|j| {
                let t = j as f64 * dur[1] / k as f64;
                ((m_ign - alpha * p.thrust_max_n * t).max(p.m_dry_kg) / m_ign).ln()
            })
            .collect();
        let zeta_hi: Vec<f64> = (0..=k)
            .map(|j| {
                let t = j as f64 * dur[1] / k as f64;
                ((m_ign - alpha * p.thrust_min_n * t).max(p.m_dry_kg) / m_ign).ln()
            })
            .collect();

        let mut c = Conic::default();
        // Boundary conditions.
        for i in 0..3 {
            c.zero(Lin::new(
                &[(lay.r(0, i), 1.0)],
                -p.initial.position_m[i] / l,
            ));
            c.zero(Lin::new(
                &[(lay.v(0, i), 1.0)],
                -p.initial.velocity_m_s[i] / v,
            ));
            c.zero(Lin::new(
                &[(lay.r(2 * k, i), 1.0)],
                -p.target.position_m[i] / l,
            ));
            c.zero(Lin::new(
                &[(lay.v(2 * k, i), 1.0)],
                -p.target.velocity_m_s[i] / v,
            ));
        }
        c.zero(Lin::new(&[(lay.zeta(k), 1.0)], 0.0));
        // Exact double integrator under linearly interpolated acceleration.
        for j in 0..2 * k {
            let (phase, hh) = if j < k {
                (Phase::Aero, h[0])
            } else {
                (Phase::Powered, h[1])
            };
            for (i, gi) in g.iter().enumerate() {
                let (c0, c1) = (lay.accel(phase, j, i), lay.accel(phase, j + 1, i));
                c.zero(Lin::new(
                    &[
                        (lay.v(j + 1, i), 1.0),
                        (lay.v(j, i), -1.0),
                        (c0, -hh / 2.0),
                        (c1, -hh / 2.0),
                    ],
                    -hh * gi,
                ));
                c.zero(Lin::new(
                    &[
                        (lay.r(j + 1, i), 1.0),
                        (lay.r(j, i), -1.0),
                        (lay.v(j, i), -hh),
                        (c0, -hh * hh / 3.0),
                        (c1, -hh * hh / 6.0),
                    ],
                    -hh * hh / 2.0 * gi,
                ));
            }
            if phase == Phase::Powered {
                c.zero(Lin::new(
                    &[
                        (lay.zeta(j + 1), 1.0),
                        (lay.zeta(j), -1.0),
                        (lay.sigma(j), beta * hh / 2.0),
                        (lay.sigma(j + 1), beta * hh / 2.0),
                    ],
                    0.0,
                ));
            }
        }
        // Mass bounds that keep the expansions valid, and the dry mass.
        for j in k + 1..=2 * k {
            let jj = j - k;
            c.nonneg(Lin::new(&[(lay.zeta(j), 1.0)], -zeta_lo[jj]));
            c.nonneg(Lin::new(&[(lay.zeta(j), -1.0)], zeta_hi[jj]));
        }
        c.nonneg(Lin::new(
            &[(lay.zeta(2 * k), 1.0)],
            -(p.m_dry_kg / m_ign).ln(),
        ));
        // Thrust upper bound sigma <= mu_max (1 - (zeta - zeta0)).
        for j in k..=2 * k {
            let z0 = zeta_lo[j - k];
            let mu_max = p.thrust_max_n / (m_ign * z0.exp()) / units.acc;
            c.nonneg(Lin::new(
                &[(lay.sigma(j), -1.0), (lay.zeta(j), -mu_max)],
                mu_max * (1.0 + z0),
            ));
        }
        if let Some(theta) = p.pointing_max_deg {
            let ct = (theta * DEG2RAD).cos();
            for j in k..=2 * k {
                c.nonneg(Lin::new(&[(lay.u(j, 2), 1.0), (lay.sigma(j), -ct)], 0.0));
            }
        }
        // Divert acceleration ball.
        let a_max = p.divert_accel_max_m_s2 / units.acc;
        for j in 0..=k {
            c.soc(
                Lin::new(&[], a_max),
                (0..3)
                    .map(|i| Lin::new(&[(lay.a(j, i), 1.0)], 0.0))
                    .collect(),
            );
        }
        for j in k..=2 * k {
            // |u| <= sigma.
            c.soc(
                Lin::new(&[(lay.sigma(j), 1.0)], 0.0),
                (0..3)
                    .map(|i| Lin::new(&[(lay.u(j, i), 1.0)], 0.0))
                    .collect(),
            );
            // sigma >= mu_min (1 - d + d^2/2), d = zeta - zeta0, as
            // d^2 <= y with y = 2 (sigma/mu_min - 1 + d).
            if p.thrust_min_n > 0.0 {
                let z0 = zeta_lo[j - k];
                let mu_min = p.thrust_min_n / (m_ign * z0.exp()) / units.acc;
                let (s, z) = (lay.sigma(j), lay.zeta(j));
                c.soc(
                    Lin::new(&[(s, 2.0 / mu_min), (z, 2.0)], -2.0 * z0 - 1.0),
                    vec![
                        Lin::new(&[(z, 2.0)], -2.0 * z0),
                        Lin::new(&[(s, 2.0 / mu_min), (z, 2.0)], -2.0 * z0 - 3.0),
                    ],
                );
            }
        }
        // Glideslope about the target; at the last node it is implied by the
        // terminal condition and would only pin the cone's apex.
        let tan_gs = (p.glideslope_deg * DEG2RAD).tan();
        let tgt = p.target.position_m;
        for j in k..2 * k {
            c.soc(
                Lin::new(&[(lay.r(j, 2), tan_gs)], -tan_gs * tgt[2] / l),
                (0..2)
                    .map(|i| Lin::new(&[(lay.r(j, i), 1.0)], -tgt[i] / l))
                    .collect(),
            );
        }

        let a = CscMatrix::new_from_triplets(c.rows, lay.n, c.ti, c.tj, c.tv);
        let pm = CscMatrix::zeros((lay.n, lay.n));
        let q = cost(&lay, objective);
        let refine = matches!(objective, Objective::MinFuel);
        let solver = DefaultSolver::new(&pm, &q, &a, &c.b, &c.cones, quiet_settings(refine))
            .map_err(|e| LcvxError::Solver(e.to_string()))?;
        Ok(Self {
            params: p.clone(),
            lay,
            units,
            zeta_lo,
            zeta_hi,
            solver,
        })
    }

    /// Width of the feasible final log-mass interval.
    fn zeta_range(&self) -> f64 {
        let k = self.lay.k;
        let lo = self.zeta_lo[k].max((self.params.m_dry_kg / self.params.initial.mass_kg).ln());
        self.zeta_hi[k] - lo
    }

    fn solve(&mut self) -> Result<Vec<f64>, LcvxError> {
        self.solver.solve();
        let status = self.solver.solution.status;
        match status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(self.solver.solution.x.clone()),
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                Err(LcvxError::Infeasible(format!("{status:?}")))
            }
            _ => Err(LcvxError::Solver(format!("{status:?}"))),
        }
    }

    fn fuel_kg(&self, x: &[f64]) -> f64 {
        self.params.initial.mass_kg * (1.0 - x[self.lay.zeta(2 * self.lay.k)].exp())
    }

    fn trajectory(&self, x: &[f64]) -> LcvxTrajectory {
        let lay = &self.lay;
        let k = lay.k;
        let u = &self.units;
        let p = &self.params;
        let dur = [0.5 * p.phases.tau_a_guess_s, 0.5 * p.phases.tau_p_guess_s];
        let samples = (0..=2 * k)
            .map(|j| {
                let t_s = if j <= k {
                    j as f64 * dur[0] / k as f64
                } else {
                    dur[0] + (j - k) as f64 * dur[1] / k as f64
                };
                let powered = j >= k;
                let mass_kg = if powered {
                    p.initial.mass_kg * x[lay.zeta(j)].exp()
                } else {
                    p.initial.mass_kg
                };
                let vec3 = |f: &dyn Fn(usize) -> usize, s: f64| -> [f64; 3] {
                    std::array::from_fn(|i| x[f(i)] * s)
                };
                let zero = [0.0; 3];
                let ua = if powered {
                    vec3(&|i| lay.u(j, i), u.acc)
                } else {
                    zero
                };
                LcvxSample {
                    t_s,
                    mass_kg,
                    position_m: vec3(&|i| lay.r(j, i), u.l),
                    velocity_m_s: vec3(&|i| lay.v(j, i), u.v),
                    divert_accel_m_s2: if j <= k {
                        vec3(&|i| lay.a(j, i), u.acc)
                    } else {
                        zero
                    },
                    thrust_n: std::array::from_fn(|i| ua[i] * mass_kg),
                    thrust_accel_m_s2: ua,
                    sigma_m_s2: if powered {
                        x[lay.sigma(j)] * u.acc
                    } else {
                        0.0
                    },
                }
            })
            .collect();
        LcvxTrajectory {
            intervals_per_phase: k,
            phase_durations_s: dur,
            samples,
        }
    }
}

/// Linear cost for an objective.
fn cost(lay: &Layout, objective: Objective) -> Vec<f64> {
    let mut q = vec![0.0; lay.n];
    let z_end = lay.zeta(2 * lay.k);
    match objective {
        Objective::MinFuel => q[z_end] = -1.0,
        Objective::Support(d) => {
            for i in 0..3 {
                q[lay.r(lay.k, i)] = -d[i];
            }
            q[z_end] = -FUEL_TIEBREAK * norm3(d);
        }
    }
    q
}

/// Clarabel settings; `refine` enables iterative refinement of the KKT
/// solves, which costs about 40% of the time and moves the equality residuals
/// from ~1e-6 m to ~1e-9 m.
fn quiet_settings(refine: bool) -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        iterative_refinement_enable: refine,
        // Presolve would forbid replacing the cost between directions.
        presolve_enable: false,
        input_sparse_dropzeros: false,
        ..DefaultSettings::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_inputs_are_typed_errors() {
        let p = LanderParams::example();
        assert_eq!(min_fuel(&p, 1).unwrap_err(), LcvxError::Intervals(1));
        assert!(matches!(
            max_support(&p, [0.0; 3], 20).unwrap_err(),
            LcvxError::Direction(_)
        ));
        assert!(matches!(
            max_support(&p, [f64::NAN, 0.0, 1.0], 20).unwrap_err(),
            LcvxError::Direction(_)
        ));
        let mut bad = p.clone();
        bad.isp_s = -1.0;
        assert!(
            matches!(min_fuel(&bad, 20).unwrap_err(), LcvxError::Params(e) if e.errors[0].field == "isp_s")
        );
    }

    #[test]
    fn unreachable_target_is_reported_infeasible() {
        // Far beyond what 20 s of glide and 20 s of powered flight can cover.
        let mut p = LanderParams::example();
        p.target.position_m = [20_000.0, 0.0, 0.0];
        assert!(matches!(
            min_fuel(&p, 20).unwrap_err(),
            LcvxError::Infeasible(_)
        ));
    }

    #[test]
    fn support_problem_can_move_to_a_worker_thread() {
        fn assert_send<T: Send>() {}
        assert_send::<SupportProblem>();
        let p = LanderParams::example();
        let mut prob = SupportProblem::new(&p, 10).unwrap();
        let h = std::thread::spawn(move || prob.solve([0.0, 0.0, 1.0]).map(|s| s.support_m))
            .join()
            .unwrap()
            .unwrap();
        // Falling at 60 m/s with at most 2.19 m/s^2 of net lift, the glide
        // cannot climb back to its start altitude in 20 s.
        assert!(h > 0.0 && h < p.initial.position_m[2]);
    }

    #[test]
    fn layout_indices_are_distinct_and_dense() {
        let lay = Layout::new(5);
        let mut seen = vec![false; lay.n];
        let mut mark = |i: usize| {
            assert!(!seen[i]);
            seen[i] = true;
        };
        for j in 0..=10 {
            for i in 0..3 {
                mark(lay.r(j, i));
                mark(lay.v(j, i));
            }
        }
        for j in 0..=5 {
            (0..3).for_each(|i| mark(lay.a(j, i)));
        }
        for j in 5..=10 {
            (0..3).for_each(|i| mark(lay.u(j, i)));
            mark(lay.sigma(j));
            mark(lay.zeta(j));
        }
        assert!(seen.iter().all(|&s| s));
    }
}
