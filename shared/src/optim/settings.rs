//! Settings of the sequential convex programming (prox-linear, penalized
//! trust region) of spec section 4.1 and of the transcription; defaults are
//! the paper's values. This is their one definition and one validation:
//! scenarios embed them as their `[optimizer]` section.

use crate::validation::{Checker, FieldError};
use serde::{Deserialize, Serialize};

/// Most stages of the objective continuation: each is a full SCP solve.
pub const MAX_CONTINUATION_STAGES: usize = 12;

/// The settings [`crate::optim::solve`] reads.
pub type ScpSettings = OptimizerSettings;

/// SCP and transcription settings. Every field may be omitted from a scenario
/// file; a missing one takes the paper's value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizerSettings {
    /// Number of uniform nodes in normalized time (odd, so that tau = 1/2 is a node).
    pub nodes: usize,
    /// Fixed RK4 substeps per shooting segment.
    pub steps_per_segment: usize,
    /// Initial proximal (trust-region) weight r of a reachability
    /// subproblem (ray or support), which starts from a certified
    /// neighbour.
    pub trust_weight_init: f64,
    /// Initial proximal weight of a P1 solve (min-fuel, min-time) and of
    /// each stage of its objective continuation, which start far from any
    /// answer: a light weight lets the heavily weighted first stages take
    /// long steps, and the solve reaches a better basin (BENCHMARKS.md).
    pub trust_weight_init_p1: f64,
    /// Factor alpha by which r grows after a rejected or poor step.
    pub trust_grow: f64,
    /// Factor beta by which r shrinks after a very good step.
    pub trust_shrink: f64,
    /// Ratio below which a step is rejected.
    pub rho0: f64,
    /// Ratio below which an accepted step still grows r.
    pub rho1: f64,
    /// Ratio above which r shrinks.
    pub rho2: f64,
    /// Penalty w_m on the L1 norm of the dynamics defects (virtual control).
    pub w_defect: f64,
    /// Penalty w_n on the L1 norm of the terminal defect.
    pub w_terminal: f64,
    /// Penalty w_l on the CTCS end values (squared or L1, `ctcs_penalty`).
    pub w_ctcs: f64,
    /// How the CTCS end values are priced: `squared` (the paper's
    /// w_l sum y^2) or `l1` (w_l sum y, exact in y since y >= 0).
    pub ctcs_penalty: CtcsPenalty,
    /// Length (m) that counts as one unit of the reachability objectives
    /// (progress along the ray, support value). The optimizer's position
    /// scale would make a gain of metres look like convergence.
    pub reach_scale_m: f64,
    /// Penalty on the slack of the reachability problem's point constraint
    /// (per scaled unit of position, as `w_defect` on a position defect).
    /// Priced just below `w_defect`, a ray the trajectory cannot follow
    /// ends off the ray with a feasible trajectory, whose ignition point is
    /// accepted, instead of with a defect into the ignition node. Much
    /// cheaper, the point strays from the ray and runs explore less; at
    /// the progress price (`reach_scale_m`) it no longer follows the ray
    /// at all (docs/optimizer.md, BENCHMARKS.md).
    pub w_point: f64,
    /// Step-size convergence tolerance of the initialization solves (scaled units).
    pub tol: f64,
    /// Step-size convergence tolerance inside reachability (scaled units).
    pub tol_reach: f64,
    /// Largest scaled dynamics (and soft terminal) defect of a solution the
    /// SCP reports as feasible (spec 5.3's acceptance threshold); above it the
    /// status is `Infeasible`.
    pub feasibility_tol: f64,
    /// Converged also when an accepted step's predicted decrease of the
    /// merit is below this fraction of the merit.
    pub tol_decrease: f64,
    /// A reachability subproblem (ray or support goal) is also converged
    /// when a step moves the point less than this length along its
    /// direction, m, and the trajectory the loop keeps (an accepted step's
    /// candidate, a rejected step's reference) is feasible. The booster's
    /// default buys volume per second (BENCHMARKS.md); the lander
    /// scenario's is finer, for its comparison with the exact reachable set.
    pub reach_tol_progress_m: f64,
    /// A reachability subproblem is also converged when a step moves the
    /// point less than this fraction of the progress made so far (the
    /// merit decrease of its accepted steps, for a ray at least its length
    /// from the origin to the candidate), on the same feasibility
    /// condition (0: off).
    pub reach_tol_progress_relative: f64,
    /// A reachability subproblem that ends with a dynamics defect left or
    /// a path constraint beyond its acceptance limit is solved once more
    /// from where it ended, with `w_ctcs` multiplied and `w_point` divided
    /// by this factor (the repair solve, `reach::execute`); 1 turns it off.
    pub reach_repair_factor: f64,
    /// Weights of the objective continuation of a P1 solve (min-fuel,
    /// min-time): before the real problem, one warm-started solve per
    /// weight minimizes the objective times that weight, so that the
    /// exact penalties, at their fixed prices, weigh less. From the
    /// zero-control guess the penalties outweigh the objective by about
    /// 1e6, the SCP first solves a feasibility problem and the objective
    /// only polishes the first feasible trajectory it finds; the
    /// continuation lets the objective shape the trajectory before
    /// feasibility fixes it (BENCHMARKS.md, docs/optimizer.md). Each
    /// weight above 1, in decreasing order; empty turns it off.
    pub objective_continuation: Vec<f64>,
    /// Iteration cap of the initialization solves (of each stage of the
    /// objective continuation).
    pub max_iterations: usize,
    /// Iteration cap of each reachability subproblem.
    pub reach_max_iterations: usize,
    /// Floor of the proximal weight.
    pub trust_weight_min: f64,
    /// Ceiling of the proximal weight (beyond it the SCP has stalled).
    pub trust_weight_max: f64,
    /// Terminal conditions as an L1 penalty (`w_terminal`) instead of exact
    /// rows (the default: they are linear in the last node, so exact rows
    /// carry no linearization error and the virtual controls absorb any
    /// infeasibility at `w_defect`).
    pub soft_terminal: bool,
    /// Merit of the ratio test with per-row weights from the subproblem's
    /// multipliers (`merit_multiplier_factor` |lambda|, within
    /// [`merit_weight_min`, `w_defect`]) instead of `w_defect` on every
    /// defect; see `optim::merit` for why. `false` is the paper's merit.
    pub adaptive_merit: bool,
    /// While the reference's largest scaled defect is within
    /// `feasibility_tol`, solve each subproblem first without virtual
    /// controls (exact linearized dynamics). That solution is kept only when
    /// every dynamics multiplier is within `w_defect`, which makes it a
    /// solution of the penalized subproblem as well (the L1 penalty is
    /// exact there); otherwise the penalized subproblem is solved. The
    /// iterates are the same; the exact form needs fewer interior-point
    /// iterations (BENCHMARKS.md).
    pub exact_dynamics_first: bool,
    /// kappa >= 1 of the adaptive merit weights kappa |lambda|.
    pub merit_multiplier_factor: f64,
    /// Floor of the adaptive merit weights.
    pub merit_weight_min: f64,
    /// Clarabel's duality-gap (absolute and relative) and feasibility
    /// tolerances of every convex subproblem; the default is Clarabel's own
    /// 1e-8. Coarser subproblems save interior-point iterations but cost
    /// more SCP iterations: 1e-6 made reach slower (BENCHMARKS.md).
    pub conic_tolerance: f64,
}

/// Pricing of the CTCS end values y >= 0 in the subproblem and the merit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CtcsPenalty {
    /// w_l sum y^2 (the paper): smooth, but its gradient vanishes with y,
    /// so small violations are nearly free.
    Squared,
    /// w_l sum y, as the epigraph e >= max(0, y_lin): the price of a
    /// violation does not fade as it shrinks.
    L1,
}

impl Default for OptimizerSettings {
    fn default() -> Self {
        Self {
            nodes: 41,
            steps_per_segment: 10,
            trust_weight_init: 8.0,
            trust_weight_init_p1: 0.1,
            trust_grow: 2.0,
            trust_shrink: 2.0,
            rho0: 0.0,
            rho1: 0.25,
            rho2: 0.7,
            w_defect: 1000.0,
            w_terminal: 50.0,
            w_ctcs: 100.0,
            ctcs_penalty: CtcsPenalty::L1,
            reach_scale_m: 100.0,
            w_point: 900.0,
            tol: 1e-5,
            tol_reach: 1e-3,
            tol_decrease: 1e-4,
            reach_tol_progress_m: 1.0,
            reach_tol_progress_relative: 0.05,
            reach_repair_factor: 10.0,
            feasibility_tol: 1e-3,
            objective_continuation: vec![1000.0, 300.0, 100.0, 30.0, 10.0, 3.0],
            max_iterations: 100,
            reach_max_iterations: 60,
            trust_weight_min: 1e-3,
            trust_weight_max: 1e8,
            soft_terminal: false,
            adaptive_merit: true,
            exact_dynamics_first: true,
            merit_multiplier_factor: 2.0,
            merit_weight_min: 1e-2,
            conic_tolerance: 1e-8,
        }
    }
}

impl OptimizerSettings {
    /// The proximal weight a solve of `goal` starts from.
    pub fn initial_trust_weight(&self, goal: &super::Goal) -> f64 {
        match goal {
            super::Goal::Objective(_) => self.trust_weight_init_p1,
            super::Goal::Ray { .. } | super::Goal::Support { .. } => self.trust_weight_init,
        }
    }

    /// Checks every field; all problems at once, named by field.
    pub fn validate(&self) -> Result<(), Vec<FieldError>> {
        let mut c = Checker::default();
        if self.nodes < 5 || self.nodes % 2 != 1 {
            c.fail(
                "nodes",
                self.nodes,
                "must be odd and at least 5 (tau = 1/2 must be a node)",
            );
        }
        c.at_least("steps_per_segment", self.steps_per_segment, 1);
        c.at_least("max_iterations", self.max_iterations, 1);
        c.at_least("reach_max_iterations", self.reach_max_iterations, 1);
        // Every penalty is positive: a zero w_ctcs would drop the path
        // constraints from the subproblem without a word.
        for (k, v) in [
            ("trust_weight_init", self.trust_weight_init),
            ("trust_weight_init_p1", self.trust_weight_init_p1),
            ("w_defect", self.w_defect),
            ("w_terminal", self.w_terminal),
            ("w_ctcs", self.w_ctcs),
            ("w_point", self.w_point),
            ("reach_scale_m", self.reach_scale_m),
            ("tol", self.tol),
            ("tol_reach", self.tol_reach),
            ("tol_decrease", self.tol_decrease),
            ("reach_tol_progress_m", self.reach_tol_progress_m),
            ("feasibility_tol", self.feasibility_tol),
            ("trust_weight_min", self.trust_weight_min),
            ("trust_weight_max", self.trust_weight_max),
            ("merit_weight_min", self.merit_weight_min),
            ("conic_tolerance", self.conic_tolerance),
        ] {
            c.positive(k, v);
        }
        let tol = self.conic_tolerance;
        if tol.is_finite() && tol >= 1e-2 {
            c.fail(
                "conic_tolerance",
                tol,
                "must be below 1e-2 (a coarser subproblem solution is no step at all)",
            );
        }
        for (k, v, why) in [
            (
                "reach_repair_factor",
                self.reach_repair_factor,
                "must be at least 1 (1 turns the repair solve off)",
            ),
            (
                "merit_multiplier_factor",
                self.merit_multiplier_factor,
                "must be at least 1 (the merit weights must exceed the multipliers)",
            ),
        ] {
            if c.finite(k, v) && v < 1.0 {
                c.fail(k, v, why);
            }
        }
        let ladder = &self.objective_continuation;
        if ladder.len() > MAX_CONTINUATION_STAGES {
            c.fail(
                "objective_continuation",
                ladder,
                &format!("must have at most {MAX_CONTINUATION_STAGES} weights"),
            );
        }
        if let Some(w) = ladder.iter().find(|w| !(w.is_finite() && **w > 1.0)) {
            c.fail(
                "objective_continuation",
                ladder,
                &format!("every weight must be finite and above 1 ({w} is not; 1 is the real problem, solved last)"),
            );
        } else if ladder.windows(2).any(|p| p[1] >= p[0]) {
            c.fail(
                "objective_continuation",
                ladder,
                "the weights must decrease (each stage is closer to the real problem)",
            );
        }
        let rel = self.reach_tol_progress_relative;
        if c.finite("reach_tol_progress_relative", rel) && !(0.0..1.0).contains(&rel) {
            c.fail(
                "reach_tol_progress_relative",
                rel,
                "must be in [0, 1) (0 turns the relative test off)",
            );
        }
        // A factor of 1 never changes the trust weight: a rejected step
        // would be retried unchanged until the iteration limit.
        for (k, v) in [
            ("trust_grow", self.trust_grow),
            ("trust_shrink", self.trust_shrink),
        ] {
            if c.finite(k, v) && v <= 1.0 {
                c.fail(k, v, "must be greater than 1");
            }
        }
        let (r0, r1, r2) = (self.rho0, self.rho1, self.rho2);
        let ok0 = c.finite("rho0", r0);
        let ok1 = c.finite("rho1", r1);
        let ok2 = c.finite("rho2", r2);
        if ok0 && ok1 && r0 > r1 {
            c.fail("rho0", r0, &format!("must not exceed rho1 = {r1}"));
        }
        if ok1 && ok2 && r1 > r2 {
            c.fail("rho1", r1, &format!("must not exceed rho2 = {r2}"));
        }
        if ok2 && r2 >= 1.0 {
            c.fail("rho2", r2, "must be below 1");
        }
        let (lo, hi) = (self.trust_weight_min, self.trust_weight_max);
        for (field, init) in [
            ("trust_weight_init", self.trust_weight_init),
            ("trust_weight_init_p1", self.trust_weight_init_p1),
        ] {
            if lo > 0.0
                && init > 0.0
                && hi > 0.0
                && lo.is_finite()
                && init.is_finite()
                && hi.is_finite()
            {
                if init < lo {
                    c.fail(
                        field,
                        init,
                        &format!("must not be below trust_weight_min = {lo}"),
                    );
                }
                if init > hi {
                    c.fail(
                        field,
                        init,
                        &format!("must not exceed trust_weight_max = {hi}"),
                    );
                }
            }
        }
        c.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lander::Lander;
    use crate::optim::{guess, solve, Goal, Objective, ScpError};

    #[test]
    fn every_bad_field_is_reported_at_once() {
        OptimizerSettings::default().validate().unwrap();
        let s = OptimizerSettings {
            nodes: 40,
            w_ctcs: 0.0,
            trust_grow: 1.0,
            rho2: 1.0,
            conic_tolerance: 0.1,
            reach_repair_factor: 0.5,
            reach_tol_progress_relative: 1.0,
            objective_continuation: vec![100.0, 300.0],
            ..Default::default()
        };
        let fields: Vec<String> = s
            .validate()
            .unwrap_err()
            .into_iter()
            .map(|e| e.field)
            .collect();
        assert_eq!(
            fields,
            [
                "nodes",
                "w_ctcs",
                "conic_tolerance",
                "reach_repair_factor",
                "objective_continuation",
                "reach_tol_progress_relative",
                "trust_grow",
                "rho2"
            ]
        );
    }

    #[test]
    fn objective_continuation_weights_are_above_one_and_decrease() {
        let reason = |ladder: Vec<f64>| {
            let s = OptimizerSettings {
                objective_continuation: ladder,
                ..Default::default()
            };
            let e = s.validate().unwrap_err();
            assert_eq!(e.len(), 1, "{e:?}");
            assert_eq!(e[0].field, "objective_continuation");
            e[0].reason.clone()
        };
        assert!(reason(vec![3.0, 1.0]).contains("above 1 (1 is not"));
        assert!(reason(vec![f64::NAN]).contains("finite"));
        assert!(reason(vec![10.0, 10.0]).contains("decrease"));
        let many = (0..=MAX_CONTINUATION_STAGES)
            .map(|k| 1e6 / 2f64.powi(k as i32))
            .collect();
        assert!(reason(many).contains("at most"));
        for ok in [vec![], vec![2.0], vec![1000.0, 3.0]] {
            let s = OptimizerSettings {
                objective_continuation: ok,
                ..Default::default()
            };
            s.validate().unwrap();
        }
    }

    /// The solver applies the same rules as the scenario file.
    #[test]
    fn the_solver_refuses_what_validation_refuses() {
        let lander = Lander::example();
        let settings = OptimizerSettings {
            trust_grow: 1.0,
            ..Default::default()
        };
        let init = guess::zero_control(&lander, settings.nodes, [40.0, 40.0], 2);
        let goal = Goal::Objective(Objective::MinFuel);
        let err = solve(&lander, &goal, init, &settings, &mut |_| {}).unwrap_err();
        assert!(
            matches!(&err, ScpError::BadSettings(e) if e.len() == 1 && e[0].field == "trust_grow"),
            "{err}"
        );
        assert!(err.to_string().contains("must be greater than 1"), "{err}");
    }
}
