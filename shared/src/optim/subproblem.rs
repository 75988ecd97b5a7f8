//! The convex subproblem of one SCP iteration: its rows (fixed initial
//! state, dilation bounds, linearized dynamics with split virtual controls,
//! CTCS end values, terminal conditions, the ray's point constraint, the
//! model's nodal cones) and its objective (the goal, the penalty prices, the
//! trust term). Penalty slacks are stored in units of their price and the
//! trajectory enters as the step from the reference, so that Clarabel's
//! tolerances apply to the decrease a step predicts (docs/optimizer.md).

use super::assembly::ConeRows;
use super::goal::{Goal, Objective};
use super::linearize::linearize_all;
use super::problem::{Problem, ScpError};
use super::settings::{CtcsPenalty, ScpSettings};
use super::transcription::{Iterate, Layout};
use crate::integrate::segment::SegmentMap;
use crate::model::{Affine, Model, NodalConstraint, Var};

/// Row indices of the subproblem whose multipliers set the merit weights.
#[derive(Debug, Default)]
pub(super) struct RowIndex {
    /// Dynamics row of (k, i), k * nx + i.
    pub defect: Vec<usize>,
    /// Exact terminal rows (empty when soft).
    pub terminal: Vec<usize>,
    /// The ray goal's three point rows (empty for other goals).
    pub point: Vec<usize>,
}

/// The reference a subproblem is built about: the iterate, its packed
/// scaled vector, its segment linearizations, and the trust weight.
pub(super) struct About<'a> {
    pub reference: &'a Iterate,
    pub z_ref: &'a [f64],
    pub lin: &'a [SegmentMap],
    pub trust: f64,
}

impl<'a, M: Model> Problem<'a, M> {
    /// Fills `rows`, `index` and the quadratic cost `p_diag` of the
    /// subproblem in the columns `l` about `about`.
    pub fn build_subproblem(
        &self,
        l: &Layout,
        about: &About<'_>,
        rows: &mut ConeRows,
        index: &mut RowIndex,
        p_diag: &mut [f64],
    ) {
        self.rows(l, about.reference, about.z_ref, about.lin, rows, index);
        // The trajectory variables enter as the step from the reference, so
        // that the subproblem's objective is of the size of the decrease it
        // predicts and the solver's tolerances apply to the step.
        rows.shift_origin(about.z_ref);
        self.fill_quadratic(l, p_diag, about.trust);
    }

    /// Linear objective coefficients over the scaled trajectory variables and
    /// the penalty prices of the slack variables.
    pub fn objective_q(&self, l: &Layout) -> Vec<f64> {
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

    /// Every row of the subproblem about `it`, in the unshifted variables.
    fn rows(
        &self,
        l: &Layout,
        it: &Iterate,
        z_ref: &[f64],
        lin: &[SegmentMap],
        rows: &mut ConeRows,
        index: &mut RowIndex,
    ) {
        rows.clear();
        index.defect.clear();
        index.terminal.clear();
        index.point.clear();
        self.boundary_rows(l, rows);
        self.dynamics_and_ctcs_rows(l, z_ref, lin, rows, index);
        self.terminal_rows(l, rows, index);
        self.point_rows(l, rows, index);
        slack_sign_rows(l, rows);
        self.nodal_rows(l, it, rows);
    }

    /// The fixed initial state, the inactive controls and the dilation bounds.
    fn boundary_rows(&self, l: &Layout, rows: &mut ConeRows) {
        for i in 0..l.dims.nx {
            rows.zero([(l.x(0, i), 1.0)], -self.x0[i] / l.x_scale[i]);
        }
        for k in 0..l.nodes {
            for j in 0..l.dims.nu {
                if !self.model.control_active(j, k, l.nodes) {
                    rows.zero([(l.u(k, j), 1.0)], 0.0);
                }
            }
        }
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
    }

    /// Linearized dynamics (with virtual controls in the penalized form) and
    /// CTCS end values of every segment.
    fn dynamics_and_ctcs_rows(
        &self,
        l: &Layout,
        z_ref: &[f64],
        lin: &[SegmentMap],
        rows: &mut ConeRows,
        index: &mut RowIndex,
    ) {
        let (nx, nu, nc) = (l.dims.nx, l.dims.nu, l.dims.nc);
        let units = l.slack_units;
        // Columns of the map, as (scaled variable index, physical scale).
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
    }

    /// Terminal conditions: exact rows, or rows with split slacks.
    fn terminal_rows(&self, l: &Layout, rows: &mut ConeRows, index: &mut RowIndex) {
        for (n, &(i, v)) in self.terminal.iter().enumerate() {
            let xi = l.x(l.nodes - 1, i);
            let c = v / l.x_scale[i];
            if l.soft_terminal {
                let (p, m) = l.terminal_slack(n);
                let t = 1.0 / l.slack_units.terminal;
                rows.zero([(xi, 1.0), (p, -t), (m, t)], -c);
            } else {
                index.terminal.push(rows.zero([(xi, 1.0)], -c));
            }
        }
    }

    /// P2's point constraint (soft): (I - dd')(r - origin) = p+ - p-.
    fn point_rows(&self, l: &Layout, rows: &mut ConeRows, index: &mut RowIndex) {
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
                terms.push((p, -1.0 / l.slack_units.point));
                terms.push((m, 1.0 / l.slack_units.point));
                index.point.push(rows.zero(terms, c));
            }
        }
    }

    /// The model's convex constraints at every node.
    fn nodal_rows(&self, l: &Layout, it: &Iterate, rows: &mut ConeRows) {
        for k in 0..l.nodes {
            for con in self.model.nodal_constraints(k, l.nodes, &it.x[k], &it.u[k]) {
                let conv = |a: &Affine| -> (Vec<(usize, f64)>, f64) {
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

/// Sign of every split slack (virtual controls, terminal and point slacks).
fn slack_sign_rows(l: &Layout, rows: &mut ConeRows) {
    let mut nonneg_pair = |(p, m): (usize, usize)| {
        rows.nonneg([(p, 1.0)], 0.0);
        rows.nonneg([(m, 1.0)], 0.0);
    };
    if l.has_virtual_controls {
        for k in 0..l.segments() {
            for i in 0..l.dims.nx {
                nonneg_pair(l.virtual_control(k, i));
            }
        }
    }
    if l.soft_terminal {
        for n in 0..l.n_terminal {
            nonneg_pair(l.terminal_slack(n));
        }
    }
    if l.has_point_slack {
        for a in 0..3 {
            nonneg_pair(l.point_slack(a));
        }
    }
}

/// The convex subproblem of the first SCP iteration about an initial guess,
/// exactly as [`crate::optim::solve`] builds it (rows in the step from the
/// reference), for inspection and tests.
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
    let (problem, reference) = Problem::new(model, goal, init, settings)?;
    let l = &problem.layout;
    let lin = linearize_all(model, &reference, settings.steps_per_segment);
    let z_ref = l.pack(&reference);
    let mut rows = ConeRows::default();
    let mut index = RowIndex::default();
    let mut p_diag = vec![0.0; l.n_vars()];
    let about = About {
        reference: &reference,
        z_ref: &z_ref,
        lin: &lin,
        trust: settings.initial_trust_weight(goal),
    };
    problem.build_subproblem(l, &about, &mut rows, &mut index, &mut p_diag);
    Ok(Subproblem {
        q: problem.objective_q(l),
        layout: l.clone(),
        reference,
        rows,
        p_diag,
        defect_rows: index.defect,
    })
}
