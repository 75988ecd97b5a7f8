//! The prox-linear SCP loop (spec 4.1): linearize the shooting maps about the
//! reference, solve the penalized convex subproblem with a quadratic trust
//! term, accept or reject by the ratio of actual to predicted decrease of the
//! nonlinear penalized cost, and adapt the trust weight.
//!
//! # The subproblem
//!
//! Variables are scaled (see [`Layout`]). Each shooting segment k gives, per
//! state component i, one equality row
//! `x_{k+1,i} - (F_k + J_k (z - z_ref))_i = nu+_{k,i} - nu-_{k,i}`
//! with nonnegative split virtual controls priced at `w_m` each, so the cost
//! of a defect is `w_m |nu|` (the exact L1 penalty) with one dense row per
//! component instead of the two dense inequality rows of an epigraph form.
//! The CTCS end values are variables priced at `w_l`: by default (`l1`) the
//! epigraph `e >= y_end(ref) + J (z - z_ref)`, `e >= 0` with cost `w_l e`;
//! with `squared` (the paper's) `e = y_end(ref) + J (z - z_ref)` with cost
//! `w_l e^2`. Since the integrand is already the squared hinge, the paper's
//! price is quartic in a violation: on the reference booster it left q-alpha
//! 6.3% and the angular rate 1.7% over their limits, and the optimizer crept
//! along the constraint boundary for 100 iterations trading fuel against
//! violation. Priced linearly in y, both solves converge with every sampled
//! path constraint within 0.3% of its limit (BENCHMARKS.md).
//! Every penalty slack is stored in units of its price (see
//! [`crate::optim::transcription::SlackUnits`]): with the prices of 1000
//! and 100 on 1,120 columns Clarabel took about 40 interior-point
//! iterations per booster subproblem; in price units it takes about 20.
//!
//! With `exact_dynamics_first`, while the reference is nearly feasible the
//! subproblem is first solved without virtual controls (the exact form: one
//! KKT system of 2,462 rows instead of 4,222). Its solution is kept only if
//! every dynamics multiplier is within `w_m`: then it also solves the
//! penalized subproblem (the exact-penalty argument), so the iterates are
//! the paper's. Otherwise (infeasible linearization, or a multiplier above
//! `w_m`) the penalized form is solved, and the exact form is not tried
//! again until a step is accepted.
//! The trust term `(r / 2) |z - z_ref|^2` covers states, controls
//! and dilations. The initial state is exact; the terminal conditions are
//! exact rows by default (they are linear in the last node, so they have no
//! linearization error; infeasibility is absorbed by the virtual controls) or
//! an L1 penalty `w_n |x_N - target|` with `soft_terminal`.
//!
//! The trajectory variables enter the conic problem as the step from the
//! reference (rows are shifted by `ConeRows::shift_origin`), so the conic
//! objective is of the size of the decrease it predicts: centred on
//! `z` itself, `r/2 |z|^2 - r z_ref.z` is O(10) and Clarabel's relative gap
//! of 1e-8 left predicted decreases of 1e-7 (the lander's tail) in the noise.
//!
//! # The merit function of the ratio test (deviation from the paper)
//!
//! The paper measures actual and predicted decrease on
//! `phi = objective + w_m sum|defect| + ...` with the same `w_m = 1000` as the
//! subproblem. In scaled units the dynamics multipliers are far smaller than
//! that (for a fuel objective the mass row's multiplier is exactly 1, the
//! velocity rows' about 0.1; only position rows near touchdown reach ~20),
//! and a step of size s leaves a second-order defect of order s^2 that the
//! next subproblem removes at the price of its multiplier, not of `w_m`.
//! Charging it at `w_m` makes the merit's curvature along the constraint
//! manifold `w_m / lambda` (10^3..10^4) times the Lagrangian's: rho stalls
//! around 0.45 at any trust weight where the objective gain is comparable
//! to `w_m` times the second-order defect, so r never shrinks and the SCP
//! creeps with a constant, tiny step (the 3-DoF lander: 1.3e-3 per
//! iteration, 218 kg after 65 iterations against the exact 184.28 kg).
//!
//! With `adaptive_merit` (the default) the merit charges defect component
//! (k, i) at `mu_ki = clamp(kappa |lambda_ki|, mu_min, w_m)`, lambda_ki being
//! that row's multiplier in the subproblem just solved (likewise the exact
//! terminal rows). This is the classical choice of the L1 merit's weights in
//! SQP (Han 1977, Powell 1978): any weights above the multipliers make the
//! model's predicted decrease at least `r |step|^2` (so rho is well defined)
//! and make the merit exact. Rows with active virtual control have
//! |lambda| = w_m and keep the paper's weight. The subproblem itself still
//! prices virtual control at `w_m`.
//!
//! # Convergence and status
//!
//! Converged when a step is below `tol` in every scaled trajectory component
//! (the spec's test), or when an accepted step's predicted decrease is below
//! `tol_decrease` times the merit (for the ray and support goals, whose
//! objective carries an arbitrary offset, below `reach_tol_progress_m` of
//! predicted progress). The second test exists because the
//! prox-linear method is first order: near a curved optimum its progress is
//! linear with a rate set by the curvature the trust term does not model, and
//! on the booster the last per-mille of fuel takes hundreds of iterations with
//! steps of 1e-3 (the fin-box CTCS, interpolated from tables with kinks, is
//! the term whose prediction fails most there). A subproblem whose predicted
//! decrease is not positive (solver noise only, given the weights above)
//! counts as a rejection; the earlier loop accepted such a step when the
//! actual change was negative too (rho > 0) and then declared convergence,
//! which is how the lander "converged" at 218 kg.
//!
//! A run that stops (stationary or at the iteration limit) with a scaled
//! dynamics defect above `feasibility_tol` (spec 5.3's 1e-3) ends
//! [`ScpStatus::Infeasible`], naming the worst segment and state.

use super::assembly::{ConeRows, ConvexProblem, SubSolution, SubproblemError};
use super::linearize::{linearize_all, propagate_all, supported};
use super::settings::ScpSettings;
use super::solution::{IterationRecord, Solution};
use super::transcription::{Goal, Iterate, Layout};
use crate::integrate::segment::SegmentMap;
use crate::model::{ignition_node, Model, NodalConstraint, Var};
use crate::scenario::CtcsPenalty;
use crate::wire::Objective;
use std::time::Instant;

/// How the SCP ended.
#[derive(Debug, Clone, PartialEq)]
pub enum ScpStatus {
    Converged,
    IterationLimit,
    /// The convex solver failed repeatedly, or the trust weight ran away.
    SolverFailure(String),
    /// A non-finite value appeared in the iterate or the cost.
    NonFinite(String),
    /// The SCP stopped (stationary or at the iteration limit) with dynamics
    /// virtual control above `feasibility_tol`: no feasible trajectory was
    /// found near this one (an unreachable target, an impossible start).
    Infeasible(String),
}

/// Inputs the SCP refuses.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ScpError {
    #[error("initial guess: {0}")]
    BadGuess(String),
    #[error("model: {0}")]
    Unsupported(String),
    #[error("goal: {0}")]
    BadGoal(String),
    #[error("settings: {0}")]
    BadSettings(String),
}

/// Result and how it ended.
#[derive(Debug, Clone)]
pub struct ScpOutcome {
    pub solution: Solution,
    pub status: ScpStatus,
}

/// The parts of the penalized cost at one point, either nonlinear (an
/// iterate and its propagated segment ends) or as the subproblem models them.
#[derive(Debug, Clone)]
struct Terms {
    /// Scaled objective.
    objective: f64,
    /// Signed scaled defect of every segment and state component (k * nx + i).
    defect: Vec<f64>,
    /// Signed scaled terminal defect of every terminal condition.
    terminal: Vec<f64>,
    /// Sum of squared CTCS end values, and the largest one.
    ctcs_sq: f64,
    max_ctcs: f64,
    /// L1 norm of the scaled off-ray offset (ray goal).
    point: f64,
}

impl Terms {
    fn max_defect(&self) -> f64 {
        self.defect.iter().fold(0.0, |a, d| a.max(d.abs()))
    }
    fn defect_l1(&self) -> f64 {
        self.defect.iter().map(|d| d.abs()).sum()
    }
    fn max_terminal(&self) -> f64 {
        self.terminal.iter().fold(0.0, |a, d| a.max(d.abs()))
    }
}

/// Weights of the merit function (see the module notes).
#[derive(Debug, Clone)]
struct MeritWeights {
    defect: Vec<f64>,
    terminal: Vec<f64>,
}

struct Problem<'a, M: Model> {
    model: &'a M,
    goal: Goal,
    layout: Layout,
    settings: &'a ScpSettings,
    terminal: Vec<(usize, f64)>,
    x0: Vec<f64>,
    bounds: [(f64, f64); 2],
    ignition: usize,
    pos_idx: [usize; 3],
    pos_scale: f64,
    /// Length that counts as one unit of the ray and support objectives, m.
    reach_scale: f64,
}

/// Row indices of the subproblem whose multipliers set the merit weights.
#[derive(Debug, Default)]
struct RowIndex {
    /// Dynamics row of (k, i), k * nx + i.
    defect: Vec<usize>,
    /// Exact terminal rows (empty when soft).
    terminal: Vec<usize>,
}

impl<'a, M: Model> Problem<'a, M> {
    /// Linear objective coefficients over the scaled trajectory variables and
    /// the penalty prices of the slack variables.
    fn objective_q(&self, l: &Layout) -> Vec<f64> {
        let s = self.settings;
        let u = l.slack_units;
        let mut q = vec![0.0; l.n_vars()];
        let m = self.model.mass_index();
        let n = l.nodes - 1;
        let mut fuel_time = |wf: f64, wt: f64| {
            q[l.x(0, m)] += wf;
            q[l.x(n, m)] -= wf;
            q[l.dilation(0)] += 0.5 * wt;
            q[l.dilation(1)] += 0.5 * wt;
        };
        match self.goal {
            Goal::Objective(Objective::MinFuel) => fuel_time(1.0, 0.0),
            Goal::Objective(Objective::MinTime) => fuel_time(0.0, 1.0),
            Goal::Objective(Objective::Weighted {
                fuel_weight,
                time_weight,
            }) => fuel_time(fuel_weight, time_weight),
            Goal::Ray { direction, .. } | Goal::Support { direction } => {
                for (a, &i) in self.pos_idx.iter().enumerate() {
                    q[l.x(self.ignition, i)] -= direction[a] * l.x_scale[i] / self.reach_scale;
                }
            }
        }
        // Slacks are in units of their prices (`SlackUnits`).
        if l.has_virtual_controls {
            for k in 0..l.segments() {
                for i in 0..l.dims.nx {
                    let (p, m) = l.virtual_control(k, i);
                    q[p] = s.w_defect / u.defect;
                    q[m] = s.w_defect / u.defect;
                }
            }
        }
        if s.ctcs_penalty == CtcsPenalty::L1 {
            for k in 0..l.segments() {
                for j in 0..l.dims.nc {
                    q[l.ctcs_end(k, j)] = s.w_ctcs / u.ctcs;
                }
            }
        }
        if l.soft_terminal {
            for i in 0..l.n_terminal {
                let (p, m) = l.terminal_slack(i);
                q[p] = s.w_terminal / u.terminal;
                q[m] = s.w_terminal / u.terminal;
            }
        }
        if l.has_point_slack {
            for a in 0..3 {
                let (p, m) = l.point_slack(a);
                q[p] = s.w_point / u.point;
                q[m] = s.w_point / u.point;
            }
        }
        q
    }

    /// Scaled objective of an iterate and its physical value.
    fn objective_of(&self, it: &Iterate) -> (f64, f64) {
        let l = &self.layout;
        let m = self.model.mass_index();
        let fuel = it.x[0][m] - it.x[l.nodes - 1][m];
        let time = 0.5 * (it.dilation[0] + it.dilation[1]);
        let r = it.ignition_point(self.model);
        let (ws, wt) = (l.x_scale[m], l.dilation_scale);
        match self.goal {
            Goal::Objective(Objective::MinFuel) => (fuel / ws, fuel),
            Goal::Objective(Objective::MinTime) => (time / wt, time),
            Goal::Objective(Objective::Weighted {
                fuel_weight,
                time_weight,
            }) => (
                fuel_weight * fuel / ws + time_weight * time / wt,
                fuel_weight * fuel + time_weight * time,
            ),
            Goal::Ray { origin, direction } => {
                let mu: f64 = (0..3).map(|a| direction[a] * (r[a] - origin[a])).sum();
                (-mu / self.reach_scale, mu)
            }
            Goal::Support { direction } => {
                let s: f64 = (0..3).map(|a| direction[a] * r[a]).sum();
                (-s / self.reach_scale, s)
            }
        }
    }

    /// Ray goal: the part of r(1/2) - origin off the ray, scaled.
    fn off_ray(&self, r: [f64; 3]) -> [f64; 3] {
        match self.goal {
            Goal::Ray { origin, direction } => {
                let w: [f64; 3] = std::array::from_fn(|a| r[a] - origin[a]);
                let along: f64 = (0..3).map(|a| direction[a] * w[a]).sum();
                std::array::from_fn(|a| (w[a] - along * direction[a]) / self.pos_scale)
            }
            _ => [0.0; 3],
        }
    }

    /// Terms that are exact functions of the node values (objective,
    /// terminal, point); defects and CTCS are filled by the caller.
    fn node_terms(&self, it: &Iterate) -> Terms {
        let l = &self.layout;
        let last = &it.x[l.nodes - 1];
        Terms {
            objective: self.objective_of(it).0,
            defect: Vec::new(),
            terminal: self
                .terminal
                .iter()
                .map(|&(i, v)| (last[i] - v) / l.x_scale[i])
                .collect(),
            ctcs_sq: 0.0,
            max_ctcs: 0.0,
            point: self
                .off_ray(it.ignition_point(self.model))
                .iter()
                .map(|v| v.abs())
                .sum(),
        }
    }

    /// Nonlinear terms of an iterate whose segments end at `ends`.
    fn nonlinear_terms(&self, it: &Iterate, ends: &[Vec<f64>]) -> Terms {
        let l = &self.layout;
        let nx = l.dims.nx;
        let mut t = self.node_terms(it);
        t.defect = Vec::with_capacity(ends.len() * nx);
        for (k, end) in ends.iter().enumerate() {
            t.defect.extend(
                it.x[k + 1]
                    .iter()
                    .zip(&end[..nx])
                    .zip(&l.x_scale)
                    .map(|((x, e), s)| (x - e) / s),
            );
            for y in &end[nx..] {
                t.ctcs_sq += self.ctcs_price(*y);
                t.max_ctcs = t.max_ctcs.max(y.abs());
            }
        }
        t
    }

    /// The subproblem's model of the terms at its solution `z`.
    fn model_terms(&self, l: &Layout, z: &[f64], it: &Iterate) -> Terms {
        let u = l.slack_units;
        let mut t = self.node_terms(it);
        t.defect = Vec::with_capacity(l.segments() * l.dims.nx);
        for k in 0..l.segments() {
            for i in 0..l.dims.nx {
                t.defect.push(if l.has_virtual_controls {
                    let (p, m) = l.virtual_control(k, i);
                    (z[p] - z[m]) / u.defect
                } else {
                    0.0
                });
            }
            for j in 0..l.dims.nc {
                let e = z[l.ctcs_end(k, j)] / u.ctcs;
                t.ctcs_sq += self.ctcs_price(e);
                t.max_ctcs = t.max_ctcs.max(e.abs());
            }
        }
        t
    }

    /// Penalty (before w_l) of one CTCS end value.
    fn ctcs_price(&self, y: f64) -> f64 {
        match self.settings.ctcs_penalty {
            CtcsPenalty::Squared => y * y,
            CtcsPenalty::L1 => y.max(0.0),
        }
    }

    fn merit(&self, t: &Terms, w: &MeritWeights) -> f64 {
        let s = self.settings;
        let defect: f64 = t
            .defect
            .iter()
            .zip(&w.defect)
            .map(|(d, w)| w * d.abs())
            .sum();
        let terminal: f64 = if self.layout.soft_terminal {
            s.w_terminal * t.terminal.iter().map(|d| d.abs()).sum::<f64>()
        } else {
            t.terminal
                .iter()
                .zip(&w.terminal)
                .map(|(d, w)| w * d.abs())
                .sum()
        };
        let total = t.objective + defect + terminal + s.w_ctcs * t.ctcs_sq + s.w_point * t.point;
        if total.is_finite() {
            total
        } else {
            f64::INFINITY
        }
    }

    /// Diagonal of the subproblem's quadratic cost: the trust weight on the
    /// trajectory variables and, with `squared` CTCS pricing, 2 w_l on the
    /// CTCS end values (in their slack units).
    fn fill_quadratic(&self, l: &Layout, p_diag: &mut [f64], trust: f64) {
        p_diag.iter_mut().for_each(|v| *v = 0.0);
        p_diag[..l.n_trajectory()]
            .iter_mut()
            .for_each(|v| *v = trust);
        if self.settings.ctcs_penalty == CtcsPenalty::Squared {
            for k in 0..l.segments() {
                for j in 0..l.dims.nc {
                    p_diag[l.ctcs_end(k, j)] =
                        2.0 * self.settings.w_ctcs / l.slack_units.ctcs.powi(2);
                }
            }
        }
    }

    /// The paper's fixed weights.
    fn fixed_weights(&self) -> MeritWeights {
        let l = &self.layout;
        MeritWeights {
            defect: vec![self.settings.w_defect; l.segments() * l.dims.nx],
            terminal: vec![self.settings.w_terminal; l.n_terminal],
        }
    }

    /// Whether a solution of the exact form also solves the penalized
    /// subproblem: with every dynamics multiplier within the virtual
    /// control's price, (z, nu = 0) satisfies the penalized problem's
    /// optimality conditions (the sign rows of nu+ and nu- take the duals
    /// w_m + lambda and w_m - lambda, both nonnegative).
    fn penalty_is_exact(&self, y: &[f64], rows: &RowIndex) -> bool {
        rows.defect
            .iter()
            .all(|&r| y[r].abs() <= self.settings.w_defect)
    }

    /// Weights from the subproblem's multipliers (module notes).
    fn multiplier_weights(&self, y: &[f64], rows: &RowIndex) -> MeritWeights {
        let s = self.settings;
        let w = |r: usize| {
            (s.merit_multiplier_factor * y[r].abs()).clamp(s.merit_weight_min, s.w_defect)
        };
        MeritWeights {
            defect: rows.defect.iter().map(|&r| w(r)).collect(),
            terminal: if self.layout.soft_terminal {
                vec![s.w_terminal; self.layout.n_terminal]
            } else {
                rows.terminal.iter().map(|&r| w(r)).collect()
            },
        }
    }

    fn rows(
        &self,
        l: &Layout,
        it: &Iterate,
        z_ref: &[f64],
        lin: &[SegmentMap],
        rows: &mut ConeRows,
        index: &mut RowIndex,
    ) {
        let (nx, nu, nc) = (l.dims.nx, l.dims.nu, l.dims.nc);
        let units = l.slack_units;
        rows.clear();
        index.defect.clear();
        index.terminal.clear();
        // Initial state.
        for i in 0..nx {
            rows.zero([(l.x(0, i), 1.0)], -self.x0[i] / l.x_scale[i]);
        }
        // Inactive controls.
        for k in 0..l.nodes {
            for j in 0..nu {
                if !self.model.control_active(j, k, l.nodes) {
                    rows.zero([(l.u(k, j), 1.0)], 0.0);
                }
            }
        }
        // Dilation bounds.
        for p in 0..2 {
            let (lo, hi) = self.bounds[p];
            let ds = l.dilation_scale;
            if lo == hi {
                rows.zero([(l.dilation(p), 1.0)], -lo / ds);
            } else {
                rows.nonneg([(l.dilation(p), 1.0)], -lo / ds);
                rows.nonneg([(l.dilation(p), -1.0)], hi / ds);
            }
        }
        // Linearized dynamics and CTCS ends. Columns of the map, as (scaled
        // variable index, physical scale).
        let mut cols: Vec<(usize, f64)> = Vec::with_capacity(nx + 2 * nu + 1);
        for (k, map) in lin.iter().enumerate() {
            let phase_p = if 2 * k < l.nodes - 1 { 0 } else { 1 };
            cols.clear();
            cols.extend((0..nx).map(|i| (l.x(k, i), l.x_scale[i])));
            cols.extend((0..nu).map(|j| (l.u(k, j), l.u_scale[j])));
            cols.extend((0..nu).map(|j| (l.u(k + 1, j), l.u_scale[j])));
            cols.push((l.dilation(phase_p), l.dilation_scale));
            for r in 0..nx + nc {
                let jrow = &map.jac[r * map.cols..(r + 1) * map.cols];
                let row_scale = if r < nx { l.x_scale[r] } else { 1.0 };
                // Scaled linearized end: lin_r = c0 + sum coeff * zhat.
                let mut c0 = map.end[r] / row_scale;
                for (c, &(var, sc)) in cols.iter().enumerate() {
                    c0 -= jrow[c] * sc / row_scale * z_ref[var];
                }
                let lin_terms = cols
                    .iter()
                    .enumerate()
                    .map(|(c, &(var, sc))| (var, -jrow[c] * sc / row_scale));
                if r < nx {
                    // x_{k+1} - lin - nu+ + nu- = 0, or x_{k+1} - lin = 0.
                    let virtual_control = l.has_virtual_controls.then(|| {
                        let (p, m) = l.virtual_control(k, r);
                        [(p, -1.0 / units.defect), (m, 1.0 / units.defect)]
                    });
                    let row = rows.zero(
                        std::iter::once((l.x(k + 1, r), 1.0))
                            .chain(lin_terms)
                            .chain(virtual_control.into_iter().flatten()),
                        -c0,
                    );
                    index.defect.push(row);
                } else {
                    let e = (l.ctcs_end(k, r - nx), 1.0 / units.ctcs);
                    match self.settings.ctcs_penalty {
                        // e - lin = 0.
                        CtcsPenalty::Squared => {
                            rows.zero(std::iter::once(e).chain(lin_terms), -c0);
                        }
                        // e >= lin and e >= 0: priced linearly, e = max(0, lin).
                        CtcsPenalty::L1 => {
                            rows.nonneg(std::iter::once(e).chain(lin_terms), -c0);
                            rows.nonneg([(e.0, 1.0)], 0.0);
                        }
                    }
                }
            }
        }
        // Terminal conditions.
        for (n, &(i, v)) in self.terminal.iter().enumerate() {
            let xi = l.x(l.nodes - 1, i);
            let c = v / l.x_scale[i];
            if l.soft_terminal {
                let (p, m) = l.terminal_slack(n);
                let t = 1.0 / units.terminal;
                rows.zero([(xi, 1.0), (p, -t), (m, t)], -c);
            } else {
                index.terminal.push(rows.zero([(xi, 1.0)], -c));
            }
        }
        // P2 point constraint (soft): (I - dd')(r - origin) = p+ - p-.
        if let Goal::Ray { origin, direction } = self.goal {
            for a in 0..3 {
                let mut terms = Vec::with_capacity(5);
                let mut c = 0.0;
                for b in 0..3 {
                    let m = if a == b { 1.0 } else { 0.0 } - direction[a] * direction[b];
                    let i = self.pos_idx[b];
                    terms.push((l.x(self.ignition, i), m * l.x_scale[i] / self.pos_scale));
                    c -= m * origin[b] / self.pos_scale;
                }
                let (p, m) = l.point_slack(a);
                terms.push((p, -1.0 / units.point));
                terms.push((m, 1.0 / units.point));
                rows.zero(terms, c);
            }
        }
        // Sign of every split slack.
        if l.has_virtual_controls {
            for k in 0..l.segments() {
                for i in 0..nx {
                    let (p, m) = l.virtual_control(k, i);
                    rows.nonneg([(p, 1.0)], 0.0);
                    rows.nonneg([(m, 1.0)], 0.0);
                }
            }
        }
        if l.soft_terminal {
            for n in 0..l.n_terminal {
                let (p, m) = l.terminal_slack(n);
                rows.nonneg([(p, 1.0)], 0.0);
                rows.nonneg([(m, 1.0)], 0.0);
            }
        }
        if l.has_point_slack {
            for a in 0..3 {
                let (p, m) = l.point_slack(a);
                rows.nonneg([(p, 1.0)], 0.0);
                rows.nonneg([(m, 1.0)], 0.0);
            }
        }
        // Nodal convex constraints.
        for k in 0..l.nodes {
            for con in self.model.nodal_constraints(k, l.nodes, &it.x[k], &it.u[k]) {
                let conv = |a: &crate::model::Affine| -> (Vec<(usize, f64)>, f64) {
                    let t = a
                        .terms
                        .iter()
                        .map(|(v, c)| match v {
                            Var::X(i) => (l.x(k, *i), c * l.x_scale[*i]),
                            Var::U(j) => (l.u(k, *j), c * l.u_scale[*j]),
                        })
                        .collect();
                    (t, a.constant)
                };
                match con {
                    NodalConstraint::NonNeg(_, a) => {
                        let (t, c) = conv(&a);
                        rows.nonneg(t, c);
                    }
                    NodalConstraint::Soc(_, t, v) => {
                        let mut group = vec![conv(&t)];
                        group.extend(v.iter().map(conv));
                        rows.soc(group);
                    }
                }
            }
        }
    }
}

fn check_settings(s: &ScpSettings) -> Result<(), ScpError> {
    let positive = [
        ("trust_weight_init", s.trust_weight_init),
        ("trust_weight_min", s.trust_weight_min),
        ("trust_weight_max", s.trust_weight_max),
        ("w_defect", s.w_defect),
        ("w_terminal", s.w_terminal),
        ("w_point", s.w_point),
        ("tol", s.tol),
        ("tol_decrease", s.tol_decrease),
        ("reach_tol_progress_m", s.reach_tol_progress_m),
        ("feasibility_tol", s.feasibility_tol),
        ("merit_weight_min", s.merit_weight_min),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(ScpError::BadSettings(format!(
                "{name} = {v}: must be finite and positive"
            )));
        }
    }
    for (name, v) in [
        ("trust_grow", s.trust_grow),
        ("trust_shrink", s.trust_shrink),
        ("merit_multiplier_factor", s.merit_multiplier_factor),
    ] {
        if !(v.is_finite() && v >= 1.0) {
            return Err(ScpError::BadSettings(format!(
                "{name} = {v}: must be finite and at least 1"
            )));
        }
    }
    if !(s.w_ctcs.is_finite() && s.w_ctcs >= 0.0) {
        return Err(ScpError::BadSettings(format!(
            "w_ctcs = {}: must be finite and nonnegative",
            s.w_ctcs
        )));
    }
    if !(s.rho0 <= s.rho1 && s.rho1 <= s.rho2 && s.rho0.is_finite() && s.rho2.is_finite()) {
        return Err(ScpError::BadSettings(format!(
            "rho0 = {}, rho1 = {}, rho2 = {}: must be finite and ordered",
            s.rho0, s.rho1, s.rho2
        )));
    }
    Ok(())
}

/// Validates the inputs and sets up the transcription and the reference.
fn setup<'a, M: Model>(
    model: &'a M,
    goal: &Goal,
    init: Iterate,
    settings: &'a ScpSettings,
) -> Result<(Problem<'a, M>, Iterate), ScpError> {
    let d = model.dims();
    if !supported(model) {
        return Err(ScpError::Unsupported(format!(
            "nx + nu = {} is outside the compiled dual widths",
            d.nx + d.nu
        )));
    }
    check_settings(settings)?;
    let nodes = init.nodes();
    if nodes < 5 || nodes.is_multiple_of(2) || init.u.len() != nodes {
        return Err(ScpError::BadGuess(format!(
            "{nodes} nodes; need an odd number >= 5 with matching controls"
        )));
    }
    if init.x.iter().any(|r| r.len() != d.nx) || init.u.iter().any(|r| r.len() != d.nu) {
        return Err(ScpError::BadGuess(
            "state or control rows of the wrong length".into(),
        ));
    }
    if !init.is_finite() {
        return Err(ScpError::BadGuess("non-finite value".into()));
    }
    let x0 = model.initial_state();
    if x0.len() != d.nx || x0.iter().any(|v| !v.is_finite()) {
        return Err(ScpError::Unsupported(format!(
            "initial state {x0:?} is not {} finite numbers",
            d.nx
        )));
    }
    let bounds = model.dilation_bounds();
    for (p, (lo, hi)) in bounds.iter().enumerate() {
        if !(lo.is_finite() && hi.is_finite() && *lo > 0.0 && lo <= hi) {
            return Err(ScpError::Unsupported(format!(
                "dilation bounds [{lo}, {hi}] s of phase {p}: need 0 < lo <= hi, finite"
            )));
        }
    }
    let scales_ok = |v: &[f64]| v.iter().all(|s| s.is_finite() && *s > 0.0);
    if !scales_ok(&model.state_scale())
        || !scales_ok(&model.control_scale())
        || !scales_ok(&[model.dilation_scale()])
    {
        return Err(ScpError::Unsupported(
            "state, control and dilation scales must be finite and positive".into(),
        ));
    }
    if let Goal::Ray { direction, .. } | Goal::Support { direction } = goal {
        let n = direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (n - 1.0).abs() >= 1e-9 || !n.is_finite() {
            return Err(ScpError::BadGoal(format!(
                "direction {direction:?} is not a unit vector"
            )));
        }
    }
    if let Goal::Ray { origin, .. } = goal {
        if origin.iter().any(|v| !v.is_finite()) {
            return Err(ScpError::BadGoal(format!(
                "origin {origin:?} is not finite"
            )));
        }
    }
    let layout = Layout::new(model, nodes, goal, settings);
    let pos_idx = model.position_indices();
    let problem = Problem {
        model,
        goal: *goal,
        pos_scale: layout.x_scale[pos_idx[0]],
        reach_scale: settings.reach_scale_m,
        layout,
        settings,
        terminal: model.terminal_conditions(),
        x0,
        bounds,
        ignition: ignition_node(nodes),
        pos_idx,
    };
    let mut reference = init;
    // The initial state is fixed: start from it.
    reference.x[0] = problem.x0.clone();
    for p in 0..2 {
        reference.dilation[p] =
            reference.dilation[p].clamp(problem.bounds[p].0, problem.bounds[p].1);
    }
    Ok((problem, reference))
}

/// The convex subproblem of the first SCP iteration about an initial guess,
/// exactly as [`solve`] builds it (rows in the step from the reference), for
/// inspection and tests.
#[derive(Debug, Clone)]
pub struct Subproblem {
    pub layout: Layout,
    /// The reference (the guess with the fixed initial state and clamped
    /// dilations).
    pub reference: Iterate,
    pub rows: ConeRows,
    /// Diagonal of the quadratic cost and the linear cost.
    pub p_diag: Vec<f64>,
    pub q: Vec<f64>,
    /// Row of every dynamics defect component, segment-major.
    pub defect_rows: Vec<usize>,
}

/// Builds the first subproblem of `solve(model, goal, init, settings)`.
pub fn first_subproblem<M: Model>(
    model: &M,
    goal: &Goal,
    init: Iterate,
    settings: &ScpSettings,
) -> Result<Subproblem, ScpError> {
    let (problem, reference) = setup(model, goal, init, settings)?;
    let l = &problem.layout;
    let lin = linearize_all(model, &reference, settings.steps_per_segment.max(1));
    let z_ref = l.pack(&reference);
    let mut rows = ConeRows::default();
    let mut index = RowIndex::default();
    let mut form = Form::new(&problem, l.clone(), ConvexProblem::new(l.n_vars()));
    let about = About {
        reference: &reference,
        z_ref: &z_ref,
        lin: &lin,
        trust: settings.trust_weight_init,
    };
    form.build(&problem, &about, &mut rows, &mut index);
    Ok(Subproblem {
        layout: form.layout,
        reference,
        rows,
        p_diag: form.p_diag,
        q: form.q,
        defect_rows: index.defect,
    })
}

/// Interior-point iteration cap of an exact-form attempt: it needs about 25;
/// a failing attempt should not cost more than the penalized solve it
/// precedes.
const EXACT_FORM_MAX_IPM_ITERATIONS: u32 = 60;

/// One form of the convex subproblem: its columns, its linear cost and its
/// solver (whose structure is fixed after the first solve).
struct Form {
    layout: Layout,
    q: Vec<f64>,
    p_diag: Vec<f64>,
    convex: ConvexProblem,
}

/// The reference a subproblem is built about: the iterate, its packed
/// scaled vector, its segment linearizations, and the trust weight.
struct About<'a> {
    reference: &'a Iterate,
    z_ref: &'a [f64],
    lin: &'a [SegmentMap],
    trust: f64,
}

/// Time and interior-point iterations spent on one SCP iteration's
/// subproblems (one or two attempts).
#[derive(Debug, Default)]
struct FormTiming {
    assemble_s: f64,
    solve_s: f64,
    ipm_iterations: u32,
}

impl Form {
    fn new<M: Model>(problem: &Problem<'_, M>, layout: Layout, convex: ConvexProblem) -> Self {
        Self {
            q: problem.objective_q(&layout),
            p_diag: vec![0.0; layout.n_vars()],
            layout,
            convex,
        }
    }

    /// Fills `rows`, `index` and the quadratic cost about `about`.
    fn build<M: Model>(
        &mut self,
        problem: &Problem<'_, M>,
        about: &About<'_>,
        rows: &mut ConeRows,
        index: &mut RowIndex,
    ) {
        problem.rows(
            &self.layout,
            about.reference,
            about.z_ref,
            about.lin,
            rows,
            index,
        );
        // The trajectory variables enter as the step from the reference, so
        // that the subproblem's objective is of the size of the decrease it
        // predicts and the solver's tolerances apply to the step.
        rows.shift_origin(about.z_ref);
        problem.fill_quadratic(&self.layout, &mut self.p_diag, about.trust);
    }

    fn solve<M: Model>(
        &mut self,
        problem: &Problem<'_, M>,
        about: &About<'_>,
        rows: &mut ConeRows,
        index: &mut RowIndex,
        timing: &mut FormTiming,
    ) -> Result<SubSolution, SubproblemError> {
        let ta = Instant::now();
        self.build(problem, about, rows, index);
        timing.assemble_s += ta.elapsed().as_secs_f64();
        let ts = Instant::now();
        let sub = self.convex.solve(&self.p_diag, &self.q, rows);
        timing.solve_s += ts.elapsed().as_secs_f64();
        timing.ipm_iterations += self.convex.last_iterations();
        sub
    }
}

/// Solves `goal` from `init` with the SCP. `observer` sees every iteration.
pub fn solve<M: Model>(
    model: &M,
    goal: &Goal,
    init: Iterate,
    settings: &ScpSettings,
    observer: &mut dyn FnMut(&IterationRecord),
) -> Result<ScpOutcome, ScpError> {
    let start = Instant::now();
    let d = model.dims();
    let (problem, mut reference) = setup(model, goal, init, settings)?;
    let l = &problem.layout;
    let steps = settings.steps_per_segment.max(1);
    let mut penalized = Form::new(&problem, l.clone(), ConvexProblem::new(l.n_vars()));
    let exact_layout = l.without_virtual_controls();
    let exact_convex = ConvexProblem::new(exact_layout.n_vars())
        .with_max_iterations(EXACT_FORM_MAX_IPM_ITERATIONS);
    let mut exact = Form::new(&problem, exact_layout, exact_convex);
    // An exact-form attempt failed about the current reference.
    let mut exact_failed = false;
    let mut rows = ConeRows::default();
    let mut index = RowIndex::default();
    let mut trust = settings.trust_weight_init;
    let mut history = Vec::new();
    let mut weights = problem.fixed_weights();

    let t0 = Instant::now();
    let mut lin = linearize_all(model, &reference, steps);
    let mut lin_time = t0.elapsed().as_secs_f64();
    let ends: Vec<Vec<f64>> = lin.iter().map(|m| m.end.clone()).collect();
    let mut ref_terms = problem.nonlinear_terms(&reference, &ends);
    let mut status = ScpStatus::IterationLimit;
    let mut failures = 0usize;

    for iteration in 1..=settings.max_iterations {
        let z_ref = l.pack(&reference);
        let try_exact = settings.exact_dynamics_first
            && !exact_failed
            && ref_terms.max_defect() <= settings.feasibility_tol;
        let about = About {
            reference: &reference,
            z_ref: &z_ref,
            lin: &lin,
            trust,
        };
        let mut attempt = None;
        let mut timing = FormTiming::default();
        if try_exact {
            let sub = exact.solve(&problem, &about, &mut rows, &mut index, &mut timing);
            match sub {
                Ok(sub) if problem.penalty_is_exact(&sub.y, &index) => attempt = Some(sub),
                _ => exact_failed = true,
            }
        }
        let used_exact = attempt.is_some();
        let sub = match attempt {
            Some(sub) => Ok(sub),
            None => penalized.solve(&problem, &about, &mut rows, &mut index, &mut timing),
        };
        let form = if used_exact { &exact } else { &penalized };
        let FormTiming {
            assemble_s,
            solve_s,
            ipm_iterations,
        } = timing;
        let sub = match sub {
            Ok(s) => s,
            Err(SubproblemError::Status(msg)) => {
                failures += 1;
                let rec = IterationRecord {
                    iteration,
                    cost: problem.merit(&ref_terms, &weights),
                    candidate_cost: f64::NAN,
                    max_defect: f64::NAN,
                    defect_l1: f64::NAN,
                    trust_weight: trust,
                    rho: f64::NAN,
                    accepted: false,
                    step: f64::NAN,
                    predicted: f64::NAN,
                    actual: f64::NAN,
                    objective: ref_terms.objective,
                    linearize_s: std::mem::take(&mut lin_time),
                    assemble_s,
                    solve_s,
                    clarabel_iterations: ipm_iterations,
                    exact_dynamics: false,
                };
                observer(&rec);
                history.push(rec);
                if failures >= 6 || trust * settings.trust_grow > settings.trust_weight_max {
                    status = ScpStatus::SolverFailure(format!(
                        "convex subproblem failed {failures} times; last: {msg}"
                    ));
                    break;
                }
                trust *= settings.trust_grow;
                continue;
            }
            Err(e) => {
                status = ScpStatus::SolverFailure(e.to_string());
                break;
            }
        };
        failures = 0;
        if settings.adaptive_merit {
            weights = problem.multiplier_weights(&sub.y, &index);
        }
        let step = sub.z[..l.n_trajectory()]
            .iter()
            .fold(0.0, |a: f64, v| a.max(v.abs()));
        let mut z_new = sub.z;
        for (v, o) in z_new.iter_mut().zip(&z_ref) {
            *v += o;
        }
        let candidate = l.unpack(&z_new);
        let tl = Instant::now();
        let cand_ends = if candidate.is_finite() {
            propagate_all(model, &candidate, steps)
        } else {
            vec![vec![f64::NAN; d.nx + d.nc]; l.segments()]
        };
        let cand_terms = problem.nonlinear_terms(&candidate, &cand_ends);
        lin_time += tl.elapsed().as_secs_f64();
        let model_terms = problem.model_terms(&form.layout, &z_new, &candidate);
        let cost = problem.merit(&ref_terms, &weights);
        let cand_cost = problem.merit(&cand_terms, &weights);
        let predicted = cost - problem.merit(&model_terms, &weights);
        let actual = cost - cand_cost;
        let rho = if predicted > 0.0 {
            actual / predicted
        } else {
            f64::NEG_INFINITY
        };
        let accept = cand_cost.is_finite() && rho >= settings.rho0;
        // Stationary: the step is below tol, or the model sees no relative
        // decrease worth another linearization (predicted >= r |step|^2, so
        // this also bounds the trust-weighted step).
        // The ray and support objectives carry an arbitrary offset (the
        // origin's position along d), so their decrease is judged as an
        // absolute length.
        let stationary = match goal {
            Goal::Objective(_) => predicted <= settings.tol_decrease * cost.abs().max(1e-3),
            Goal::Ray { .. } | Goal::Support { .. } => {
                predicted * settings.reach_scale_m <= settings.reach_tol_progress_m
            }
        };
        let converged_step = step <= settings.tol || (accept && stationary);
        let rec = IterationRecord {
            iteration,
            cost,
            candidate_cost: cand_cost,
            max_defect: cand_terms.max_defect(),
            defect_l1: cand_terms.defect_l1(),
            trust_weight: trust,
            rho,
            accepted: accept,
            step,
            predicted,
            actual,
            objective: cand_terms.objective,
            linearize_s: std::mem::take(&mut lin_time),
            assemble_s,
            solve_s,
            clarabel_iterations: ipm_iterations,
            exact_dynamics: used_exact,
        };
        observer(&rec);
        history.push(rec);
        if accept {
            reference = candidate;
            ref_terms = cand_terms;
            exact_failed = false;
            if rho < settings.rho1 {
                trust *= settings.trust_grow;
            } else if rho > settings.rho2 {
                trust /= settings.trust_shrink;
            }
            trust = trust.clamp(settings.trust_weight_min, settings.trust_weight_max);
            if converged_step {
                status = ScpStatus::Converged;
                break;
            }
            let t1 = Instant::now();
            lin = linearize_all(model, &reference, steps);
            lin_time += t1.elapsed().as_secs_f64();
        } else {
            if converged_step {
                status = ScpStatus::Converged;
                break;
            }
            if !candidate.is_finite() {
                status = ScpStatus::NonFinite("subproblem produced a non-finite iterate".into());
                break;
            }
            trust *= settings.trust_grow;
            if trust > settings.trust_weight_max {
                status = ScpStatus::SolverFailure(format!(
                    "trust weight exceeded {:e} without an acceptable step",
                    settings.trust_weight_max
                ));
                break;
            }
        }
    }
    if matches!(status, ScpStatus::Converged | ScpStatus::IterationLimit) {
        let (worst, at) = ref_terms
            .defect
            .iter()
            .enumerate()
            .fold(
                (0.0, 0),
                |(m, a), (i, d)| if d.abs() > m { (d.abs(), i) } else { (m, a) },
            );
        let soft_terminal = if l.soft_terminal {
            ref_terms.max_terminal()
        } else {
            0.0
        };
        if worst > settings.feasibility_tol {
            status = ScpStatus::Infeasible(format!(
                "after {} iterations the dynamics defect of segment {} state {} is {worst:.3e} (scaled), above feasibility_tol = {:e}",
                history.len(),
                at / d.nx,
                at % d.nx,
                settings.feasibility_tol
            ));
        } else if soft_terminal > settings.feasibility_tol {
            status = ScpStatus::Infeasible(format!(
                "after {} iterations the terminal defect is {soft_terminal:.3e} (scaled), above feasibility_tol = {:e}",
                history.len(),
                settings.feasibility_tol
            ));
        }
    }
    let (_, objective) = problem.objective_of(&reference);
    Ok(ScpOutcome {
        solution: Solution {
            iterate: reference,
            history,
            converged: status == ScpStatus::Converged,
            max_defect: ref_terms.max_defect(),
            terminal_defect: ref_terms.max_terminal(),
            max_ctcs: ref_terms.max_ctcs,
            objective,
            wall_s: start.elapsed().as_secs_f64(),
        },
        status,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lander::Lander;
    use crate::optim::guess;

    /// Solves the subproblem about `reference` in both forms; returns the
    /// penalized form's trajectory step, the exact form's step if its
    /// solution passed `penalty_is_exact`, and the largest virtual control
    /// of the penalized solution.
    fn both_forms(
        model: &Lander,
        reference: Iterate,
        settings: &ScpSettings,
        trust: f64,
    ) -> (Vec<f64>, Option<Vec<f64>>, f64) {
        let goal = Goal::Objective(Objective::MinFuel);
        let (problem, reference) = setup(model, &goal, reference, settings).unwrap();
        let l = problem.layout.clone();
        let lin = linearize_all(model, &reference, settings.steps_per_segment);
        let z_ref = l.pack(&reference);
        let (mut rows, mut index) = (ConeRows::default(), RowIndex::default());
        let mut run = |layout: Layout, index: &mut RowIndex| {
            let n = layout.n_vars();
            let mut form = Form::new(&problem, layout, ConvexProblem::new(n));
            let about = About {
                reference: &reference,
                z_ref: &z_ref,
                lin: &lin,
                trust,
            };
            form.solve(
                &problem,
                &about,
                &mut rows,
                index,
                &mut FormTiming::default(),
            )
        };
        let pen = run(l.clone(), &mut index).unwrap();
        let largest_nu = (0..l.segments())
            .flat_map(|k| (0..l.dims.nx).map(move |i| (k, i)))
            .map(|(k, i)| {
                let (p, m) = l.virtual_control(k, i);
                (pen.z[p] - pen.z[m]).abs() / l.slack_units.defect
            })
            .fold(0.0, f64::max);
        let exact_step = run(l.without_virtual_controls(), &mut index)
            .ok()
            .filter(|sub| problem.penalty_is_exact(&sub.y, &index))
            .map(|sub| sub.z[..l.n_trajectory()].to_vec());
        (pen.z[..l.n_trajectory()].to_vec(), exact_step, largest_nu)
    }

    /// About a nearly feasible reference the exact form is accepted and its
    /// step is the penalized subproblem's. About the zero-control guess with
    /// a trust weight that makes closing its defects dearer than virtual
    /// control, the penalized solution uses virtual control, and the exact
    /// form is refused.
    #[test]
    fn exact_form_is_kept_only_when_it_solves_the_penalized_subproblem() {
        let lander = Lander::example();
        let settings = ScpSettings::default();
        let init = guess::zero_control(
            &lander,
            settings.nodes,
            [40.0, 40.0],
            settings.steps_per_segment,
        );
        let goal = Goal::Objective(Objective::MinFuel);
        let mut few = settings.clone();
        few.max_iterations = 12;
        let near = solve(&lander, &goal, init.clone(), &few, &mut |_| {}).unwrap();
        assert!(
            near.solution.max_defect < 1e-3,
            "{}",
            near.solution.max_defect
        );

        let trust = settings.trust_weight_init;
        let (pen, exact, largest_nu) = both_forms(&lander, near.solution.iterate, &settings, trust);
        let exact = exact.expect("the exact form solves the penalized subproblem");
        assert!(largest_nu < 1e-6, "virtual control {largest_nu}");
        let gap = pen
            .iter()
            .zip(&exact)
            .fold(0.0, |a: f64, (p, e)| a.max((p - e).abs()));
        // Each is solved to Clarabel's duality gap g = 1e-8; the trust term
        // makes the subproblem r-strongly convex in the step, so a solution
        // within g of the optimal value is within sqrt(2 g / r) of the
        // optimal step.
        let bound = 2.0 * (2.0 * 1e-8 / trust).sqrt();
        assert!(gap <= bound, "steps differ by {gap}, bound {bound}");

        let (_, exact, largest_nu) = both_forms(&lander, init, &settings, 1e6);
        assert!(largest_nu > 1e-3, "virtual control {largest_nu}");
        assert!(exact.is_none(), "the exact form was kept at the guess");
    }

    /// The two settings give the same solution (the same subproblem
    /// solutions, up to the interior-point tolerance), and the exact form
    /// is used on the way.
    #[test]
    fn exact_dynamics_first_does_not_change_the_solution() {
        let lander = Lander::example();
        let goal = Goal::Objective(Objective::MinFuel);
        let mut fuel = Vec::new();
        for exact_first in [true, false] {
            let settings = ScpSettings {
                exact_dynamics_first: exact_first,
                ..ScpSettings::default()
            };
            let init = guess::zero_control(
                &lander,
                settings.nodes,
                [40.0, 40.0],
                settings.steps_per_segment,
            );
            let out = solve(&lander, &goal, init, &settings, &mut |_| {}).unwrap();
            assert_eq!(out.status, ScpStatus::Converged);
            let used = out
                .solution
                .history
                .iter()
                .filter(|r| r.exact_dynamics)
                .count();
            assert_eq!(used > 0, exact_first, "{used} exact-form iterations");
            fuel.push(out.solution.fuel(&lander));
        }
        let rel = (fuel[0] - fuel[1]).abs() / fuel[1];
        assert!(rel < 1e-4, "fuel {fuel:?}");
    }
}
