//! The exact-penalty merit function of the ratio test (objective plus
//! weighted L1 defects, CTCS and point penalties), and the decrease a step
//! achieves against the decrease the subproblem predicted.
//!
//! With `adaptive_merit` each defect is charged at a multiple of its row's
//! multiplier in the last subproblem (Han 1977, Powell 1978) instead of at the
//! subproblem's price `w_m`: charged at `w_m`, the second-order defect a step
//! leaves outweighs its gain, rho stalls and the trust weight never shrinks
//! (docs/optimizer.md).

use super::problem::Problem;
use super::settings::CtcsPenalty;
use super::subproblem::RowIndex;
use super::transcription::{Iterate, Layout};
use crate::model::{Model, NodalConstraint};

/// Relative violation of a cone constraint above which a reference is
/// restored by its first subproblem (`Problem::breaks_cone_constraints`).
pub(super) const NODAL_RESTORE_RELATIVE: f64 = 1e-6;

/// The parts of the penalized cost at one point, either nonlinear (an
/// iterate and its propagated segment ends) or as the subproblem models them.
#[derive(Debug, Clone)]
pub(super) struct Terms {
    /// Scaled objective.
    pub objective: f64,
    /// Signed scaled defect of every segment and state component (k * nx + i).
    pub defect: Vec<f64>,
    /// Signed scaled terminal defect of every terminal condition.
    pub terminal: Vec<f64>,
    /// Sum of the CTCS end values' penalties (before w_l), and the largest
    /// end value.
    pub ctcs_sq: f64,
    pub max_ctcs: f64,
    /// L1 norm of the scaled off-ray offset (ray goal).
    pub point: f64,
}

impl Terms {
    pub fn max_defect(&self) -> f64 {
        self.defect.iter().fold(0.0, |a, d| a.max(d.abs()))
    }
    pub fn defect_l1(&self) -> f64 {
        self.defect.iter().map(|d| d.abs()).sum()
    }
    pub fn max_terminal(&self) -> f64 {
        self.terminal.iter().fold(0.0, |a, d| a.max(d.abs()))
    }
    /// The largest absolute defect and its index k * nx + i.
    pub fn worst_defect(&self) -> (f64, usize) {
        self.defect
            .iter()
            .enumerate()
            .fold(
                (0.0, 0),
                |(m, a), (i, d)| if d.abs() > m { (d.abs(), i) } else { (m, a) },
            )
    }
}

/// Weights of the defects and exact terminal conditions in the merit
/// (see the module notes).
#[derive(Debug, Clone)]
pub(super) struct MeritWeights {
    pub defect: Vec<f64>,
    pub terminal: Vec<f64>,
}

/// The merit at the reference and at the candidate, and its decrease:
/// predicted by the subproblem's model, achieved by the candidate.
#[derive(Debug, Clone, Copy)]
pub(super) struct Reduction {
    /// Merit of the reference.
    pub cost: f64,
    /// Merit of the candidate.
    pub candidate_cost: f64,
    pub predicted: f64,
    pub actual: f64,
    /// actual / predicted; minus infinity when nothing was predicted.
    pub rho: f64,
}

impl<'a, M: Model> Problem<'a, M> {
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

    /// Whether `it` breaks a second-order-cone nodal constraint (thrust
    /// pointing and bounds, and the like: convex, enforced exactly by every
    /// subproblem) by more than `NODAL_RESTORE_RELATIVE` of its terms. The
    /// merit does not price these, so from such a reference every
    /// candidate that meets them can look worse than the reference.
    pub fn breaks_cone_constraints(&self, it: &Iterate) -> bool {
        let nodes = it.x.len();
        (0..nodes).any(|k| {
            let (x, u) = (&it.x[k], &it.u[k]);
            self.model
                .nodal_constraints(k, nodes, x, u)
                .iter()
                .filter(|c| matches!(c, NodalConstraint::Soc(..)))
                .any(|c| c.violation(x, u) > NODAL_RESTORE_RELATIVE * c.magnitude(x, u).max(1e-12))
        })
    }

    /// Nonlinear terms of an iterate whose segments end at `ends`.
    pub fn nonlinear_terms(&self, it: &Iterate, ends: &[Vec<f64>]) -> Terms {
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

    /// The subproblem's model of the terms at its solution `z` (columns of
    /// layout `l`, unshifted), whose trajectory is `it`.
    pub fn model_terms(&self, l: &Layout, z: &[f64], it: &Iterate) -> Terms {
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

    /// The merit of `t`; infinite when not finite.
    pub fn merit(&self, t: &Terms, w: &MeritWeights) -> f64 {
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

    /// The merit's decrease from the reference to the candidate, and the
    /// decrease the subproblem's model of the candidate predicts.
    pub fn reduction(
        &self,
        reference: &Terms,
        candidate: &Terms,
        modelled: &Terms,
        w: &MeritWeights,
    ) -> Reduction {
        let cost = self.merit(reference, w);
        let candidate_cost = self.merit(candidate, w);
        let predicted = cost - self.merit(modelled, w);
        let actual = cost - candidate_cost;
        let rho = if predicted > 0.0 {
            actual / predicted
        } else {
            f64::NEG_INFINITY
        };
        Reduction {
            cost,
            candidate_cost,
            predicted,
            actual,
            rho,
        }
    }

    /// The paper's fixed weights.
    pub fn fixed_weights(&self) -> MeritWeights {
        let l = &self.layout;
        MeritWeights {
            defect: vec![self.settings.w_defect; l.segments() * l.dims.nx],
            terminal: vec![self.settings.w_terminal; l.n_terminal],
        }
    }

    /// Weights from the multipliers `y` of the subproblem just solved
    /// (module notes).
    pub fn multiplier_weights(&self, y: &[f64], rows: &RowIndex) -> MeritWeights {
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
}
