//! The prox-linear SCP loop (spec 4.1): linearize the shooting maps about the
//! reference, solve the penalized convex subproblem with a quadratic trust
//! term, accept or reject by the ratio of actual to predicted decrease of the
//! nonlinear penalized cost, and adapt the trust weight.

use super::assembly::{ConeRows, ConvexProblem, SubproblemError};
use super::linearize::{linearize_all, propagate_all, supported};
use super::settings::ScpSettings;
use super::solution::{IterationRecord, Solution};
use super::transcription::{Goal, Iterate, Layout};
use crate::integrate::segment::SegmentMap;
use crate::model::{ignition_node, Model, NodalConstraint, Var};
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
}

/// Result and how it ended.
#[derive(Debug, Clone)]
pub struct ScpOutcome {
    pub solution: Solution,
    pub status: ScpStatus,
}

/// Nonlinear penalized cost and its parts.
#[derive(Debug, Clone, Copy)]
struct Penalized {
    total: f64,
    max_defect: f64,
    defect_l1: f64,
    terminal: f64,
    max_ctcs: f64,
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
}

impl<'a, M: Model> Problem<'a, M> {
    /// Linear objective coefficients over the scaled variables.
    fn objective_q(&self) -> Vec<f64> {
        let l = &self.layout;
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
                    q[l.x(self.ignition, i)] -= direction[a] * l.x_scale[i] / self.pos_scale;
                }
            }
        }
        for k in 0..l.segments() {
            for i in 0..l.dims.nx {
                q[l.defect_slack(k, i)] = self.settings.w_defect;
            }
        }
        for i in 0..l.n_terminal {
            q[l.terminal_slack(i)] = self.settings.w_terminal;
        }
        if l.has_point_slack {
            for i in 0..3 {
                q[l.point_slack(i)] = self.settings.w_point;
            }
        }
        q
    }

    /// Scaled objective (no penalties) of an iterate, and its physical value.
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
                (-mu / self.pos_scale, mu)
            }
            Goal::Support { direction } => {
                let s: f64 = (0..3).map(|a| direction[a] * r[a]).sum();
                (-s / self.pos_scale, s)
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

    fn penalized(&self, it: &Iterate, ends: &[Vec<f64>]) -> Penalized {
        let l = &self.layout;
        let s = self.settings;
        let nx = l.dims.nx;
        let (objective, _) = self.objective_of(it);
        let mut defect_l1 = 0.0;
        let mut max_defect: f64 = 0.0;
        let mut ctcs_sq = 0.0;
        let mut max_ctcs: f64 = 0.0;
        for (k, end) in ends.iter().enumerate() {
            for i in 0..nx {
                let d = ((it.x[k + 1][i] - end[i]) / l.x_scale[i]).abs();
                defect_l1 += d;
                max_defect = max_defect.max(d);
            }
            for y in &end[nx..] {
                ctcs_sq += y * y;
                max_ctcs = max_ctcs.max(y.abs());
            }
        }
        let last = &it.x[l.nodes - 1];
        let mut terminal = 0.0;
        for &(i, v) in &self.terminal {
            terminal += ((last[i] - v) / l.x_scale[i]).abs();
        }
        let point: f64 = self
            .off_ray(it.ignition_point(self.model))
            .iter()
            .map(|v| v.abs())
            .sum();
        let total = objective
            + s.w_defect * defect_l1
            + s.w_terminal * terminal
            + s.w_ctcs * ctcs_sq
            + s.w_point * point;
        Penalized {
            total: if total.is_finite() {
                total
            } else {
                f64::INFINITY
            },
            max_defect,
            defect_l1,
            terminal,
            max_ctcs,
        }
    }

    /// Linearized penalized cost of a subproblem solution (no trust term).
    fn linear_cost(&self, z: &[f64], q: &[f64]) -> f64 {
        let l = &self.layout;
        let mut c: f64 = q.iter().zip(z).map(|(a, b)| a * b).sum();
        for k in 0..l.segments() {
            for j in 0..l.dims.nc {
                let e = z[l.ctcs_end(k, j)];
                c += self.settings.w_ctcs * e * e;
            }
        }
        c
    }

    fn rows(&self, it: &Iterate, z_ref: &[f64], lin: &[SegmentMap]) -> ConeRows {
        let l = &self.layout;
        let (nx, nu, nc) = (l.dims.nx, l.dims.nu, l.dims.nc);
        let mut rows = ConeRows::default();
        // Initial state.
        for i in 0..nx {
            rows.zero(vec![(l.x(0, i), 1.0)], -self.x0[i] / l.x_scale[i]);
        }
        // Inactive controls.
        for k in 0..l.nodes {
            for j in 0..nu {
                if !self.model.control_active(j, k, l.nodes) {
                    rows.zero(vec![(l.u(k, j), 1.0)], 0.0);
                }
            }
        }
        // Dilation bounds.
        for p in 0..2 {
            let (lo, hi) = self.bounds[p];
            let ds = l.dilation_scale;
            if lo == hi {
                rows.zero(vec![(l.dilation(p), 1.0)], -lo / ds);
            } else {
                rows.nonneg(vec![(l.dilation(p), 1.0)], -lo / ds);
                rows.nonneg(vec![(l.dilation(p), -1.0)], hi / ds);
            }
        }
        // Linearized dynamics: defect d = x_{k+1} - lin_end, |d| <= s.
        for (k, map) in lin.iter().enumerate() {
            let phase_p = if 2 * k < l.nodes - 1 { 0 } else { 1 };
            // Columns of the map, as (scaled variable index, physical scale).
            let mut cols: Vec<(usize, f64)> = Vec::with_capacity(map.cols);
            cols.extend((0..nx).map(|i| (l.x(k, i), l.x_scale[i])));
            cols.extend((0..nu).map(|j| (l.u(k, j), l.u_scale[j])));
            cols.extend((0..nu).map(|j| (l.u(k + 1, j), l.u_scale[j])));
            cols.push((l.dilation(phase_p), l.dilation_scale));
            for r in 0..nx + nc {
                let jrow = &map.jac[r * map.cols..(r + 1) * map.cols];
                let row_scale = if r < nx { l.x_scale[r] } else { 1.0 };
                // lin_end_r (scaled) = const + sum coeff * zhat
                let mut terms: Vec<(usize, f64)> = Vec::with_capacity(map.cols + 1);
                let mut constant = map.end[r] / row_scale;
                for (c, &(var, sc)) in cols.iter().enumerate() {
                    let coeff = jrow[c] * sc / row_scale;
                    terms.push((var, coeff));
                    constant -= coeff * z_ref[var];
                }
                if r < nx && std::env::var("HARDPOS").is_ok() && self.pos_idx.contains(&r) {
                    let mut t: Vec<(usize, f64)> = vec![(l.x(k + 1, r), 1.0)];
                    t.extend(terms.iter().map(|&(v, c)| (v, -c)));
                    rows.zero(t, -constant);
                    rows.zero(vec![(l.defect_slack(k, r), 1.0)], 0.0);
                } else if r < nx {
                    // s - d >= 0 and s + d >= 0, d = x_{k+1} - lin_end.
                    let slack = l.defect_slack(k, r);
                    let mut minus: Vec<(usize, f64)> = vec![(slack, 1.0), (l.x(k + 1, r), -1.0)];
                    minus.extend(terms.iter().copied());
                    rows.nonneg(minus, constant);
                    let mut plus: Vec<(usize, f64)> = vec![(slack, 1.0), (l.x(k + 1, r), 1.0)];
                    plus.extend(terms.iter().map(|&(v, c)| (v, -c)));
                    rows.nonneg(plus, -constant);
                } else {
                    // e = lin_end.
                    let mut t = vec![(l.ctcs_end(k, r - nx), 1.0)];
                    t.extend(terms.iter().map(|&(v, c)| (v, -c)));
                    rows.zero(t, -constant);
                }
            }
        }
        // Terminal conditions. They are linear in the last node's state, so
        // their linearization error is zero: enforced exactly by default, the
        // dynamics' virtual controls absorbing any infeasibility (the driving
        // penalty is then w_m, the same weight as the linearization error, so
        // steps are not throttled by a w_n / w_m ratio). Optionally soft (L1).
        for (n, &(i, v)) in self.terminal.iter().enumerate() {
            let xi = l.x(l.nodes - 1, i);
            let t = l.terminal_slack(n);
            let c = v / l.x_scale[i];
            if self.settings.soft_terminal {
                rows.nonneg(vec![(t, 1.0), (xi, -1.0)], c);
                rows.nonneg(vec![(t, 1.0), (xi, 1.0)], -c);
            } else {
                rows.zero(vec![(xi, 1.0)], -c);
                rows.zero(vec![(t, 1.0)], 0.0);
            }
        }
        // P2 point constraint (soft): |(I - dd')(r - origin)| <= p.
        if let Goal::Ray { origin, direction } = self.goal {
            for a in 0..3 {
                // w_a = sum_b (delta_ab - d_a d_b) (r_b - o_b) / pos_scale
                let mut terms = Vec::new();
                let mut c = 0.0;
                for b in 0..3 {
                    let m = if a == b { 1.0 } else { 0.0 } - direction[a] * direction[b];
                    let i = self.pos_idx[b];
                    terms.push((l.x(self.ignition, i), m * l.x_scale[i] / self.pos_scale));
                    c -= m * origin[b] / self.pos_scale;
                }
                let p = l.point_slack(a);
                let mut minus = vec![(p, 1.0)];
                minus.extend(terms.iter().map(|&(v, k)| (v, -k)));
                rows.nonneg(minus, -c);
                let mut plus = vec![(p, 1.0)];
                plus.extend(terms.iter().copied());
                rows.nonneg(plus, c);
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
        rows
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
    if !supported(model) {
        return Err(ScpError::Unsupported(format!(
            "nx + 2 nu + 1 = {} is outside the compiled dual widths",
            d.nx + 2 * d.nu + 1
        )));
    }
    let nodes = init.nodes();
    if nodes < 5 || nodes % 2 == 0 || init.u.len() != nodes {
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
    if let Goal::Ray { direction, .. } | Goal::Support { direction } = goal {
        let n = direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !((n - 1.0).abs() < 1e-9) {
            return Err(ScpError::BadGoal(format!(
                "direction {direction:?} is not a unit vector"
            )));
        }
    }
    let layout = Layout::new(model, nodes, goal);
    let pos_idx = model.position_indices();
    let problem = Problem {
        model,
        goal: *goal,
        pos_scale: layout.x_scale[pos_idx[0]],
        layout,
        settings,
        terminal: model.terminal_conditions(),
        x0: model.initial_state(),
        bounds: model.dilation_bounds(),
        ignition: ignition_node(nodes),
        pos_idx,
    };
    let l = &problem.layout;
    let steps = settings.steps_per_segment.max(1);
    let mut reference = init;
    // The initial state is fixed: start from it.
    reference.x[0] = problem.x0.clone();
    for p in 0..2 {
        reference.dilation[p] =
            reference.dilation[p].clamp(problem.bounds[p].0, problem.bounds[p].1);
    }
    let q_base = problem.objective_q();
    let mut convex = ConvexProblem::new(l.n_vars());
    let mut trust = settings.trust_weight_init;
    let mut history = Vec::new();

    let t0 = Instant::now();
    let mut lin = linearize_all(model, &reference, steps);
    let mut lin_time = t0.elapsed().as_secs_f64();
    let ends: Vec<Vec<f64>> = lin.iter().map(|m| m.end.clone()).collect();
    let mut cost = problem.penalized(&reference, &ends);
    let mut status = ScpStatus::IterationLimit;
    let mut failures = 0usize;

    for iteration in 1..=settings.max_iterations {
        let ta = Instant::now();
        let z_ref = l.pack(&reference);
        let rows = problem.rows(&reference, &z_ref, &lin);
        let mut p_diag = vec![0.0; l.n_vars()];
        let mut q = q_base.clone();
        let state_trust: f64 = std::env::var("STATE_TRUST").ok().and_then(|v| v.parse().ok()).unwrap_or(1.0);
        for v in 0..l.n_trajectory() {
            let w = if v < l.nodes * (d.nx + d.nu) && (v % (d.nx + d.nu)) < d.nx { trust * state_trust } else { trust };
            p_diag[v] = w;
            q[v] -= w * z_ref[v];
        }
        for k in 0..l.segments() {
            for j in 0..d.nc {
                p_diag[l.ctcs_end(k, j)] = 2.0 * settings.w_ctcs;
            }
        }
        let assemble_s = ta.elapsed().as_secs_f64();
        let ts = Instant::now();
        let sub = convex.solve(&p_diag, &q, &rows);
        let solve_s = ts.elapsed().as_secs_f64();
        let sub = match sub {
            Ok(s) => s,
            Err(SubproblemError::Status(msg)) => {
                failures += 1;
                let rec = IterationRecord {
                    iteration,
                    cost: cost.total,
                    candidate_cost: f64::NAN,
                    max_defect: f64::NAN,
                    defect_l1: f64::NAN,
                    trust_weight: trust,
                    rho: f64::NAN,
                    accepted: false,
                    step: f64::NAN,
                    linearize_s: std::mem::take(&mut lin_time),
                    assemble_s,
                    solve_s,
                    clarabel_iterations: 0,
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
        let candidate = l.unpack(&sub.z);
        let step = (0..l.n_trajectory())
            .map(|v| (sub.z[v] - z_ref[v]).abs())
            .fold(0.0, f64::max);
        let tl = Instant::now();
        let cand_ends = if candidate.is_finite() {
            propagate_all(model, &candidate, steps)
        } else {
            vec![vec![f64::NAN; d.nx + d.nc]; l.segments()]
        };
        let cand_cost = problem.penalized(&candidate, &cand_ends);
        lin_time += tl.elapsed().as_secs_f64();
        let predicted = cost.total - problem.linear_cost(&sub.z, &q_base);
        let actual = cost.total - cand_cost.total;
        let rho = if predicted.abs() > 0.0 {
            actual / predicted
        } else {
            1.0
        };
        let accept = cand_cost.total.is_finite() && rho >= settings.rho0;
        let converged_step = step < settings.tol;
        let no_progress = predicted <= 1e-12 * (1.0 + cost.total.abs());
        let rec = IterationRecord {
            iteration,
            cost: cost.total,
            candidate_cost: cand_cost.total,
            max_defect: cand_cost.max_defect,
            defect_l1: cand_cost.defect_l1,
            trust_weight: trust,
            rho,
            accepted: accept,
            step,
            linearize_s: std::mem::take(&mut lin_time),
            assemble_s,
            solve_s,
            clarabel_iterations: sub.iterations,
        };
        observer(&rec);
        history.push(rec);
        if accept {
            reference = candidate;
            cost = cand_cost;
            if rho < settings.rho1 {
                trust *= settings.trust_grow;
            } else if rho > settings.rho2 {
                trust /= settings.trust_shrink;
            }
            trust = trust.clamp(settings.trust_weight_min, settings.trust_weight_max);
            if converged_step || no_progress {
                status = ScpStatus::Converged;
                break;
            }
            let t1 = Instant::now();
            lin = linearize_all(model, &reference, steps);
            lin_time += t1.elapsed().as_secs_f64();
        } else {
            if converged_step || no_progress {
                status = ScpStatus::Converged;
                break;
            }
            if !cand_cost.total.is_finite() && !candidate.is_finite() {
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
    let (_, objective) = problem.objective_of(&reference);
    Ok(ScpOutcome {
        solution: Solution {
            iterate: reference,
            history,
            converged: status == ScpStatus::Converged,
            max_defect: cost.max_defect,
            terminal_defect: cost.terminal,
            max_ctcs: cost.max_ctcs,
            objective,
            wall_s: start.elapsed().as_secs_f64(),
        },
        status,
    })
}
