//! The prox-linear SCP loop (spec 4.1): solve the convex subproblem about the
//! reference ([`super::subproblem`], in the form `forms` picks), evaluate
//! the candidate on the nonlinear problem, judge it by the ratio of actual
//! to predicted decrease of the merit (`merit`), then accept
//! or reject it and adapt the trust weight. [`solve`] is the loop; each step
//! is a method of `Scp`.
//!
//! Converged when a step is below `tol`; for a P1 goal, when an accepted
//! step predicts a decrease below `tol_decrease` of the merit; for the ray
//! and support goals, when a step moves the point along its direction by
//! less than `reach_tol_progress_m` or a fraction of the progress so far
//! (for a ray, at least its length from the origin), and only where the
//! trajectory it keeps is feasible: the method is first order and its tail
//! is slow. A run that stops with a dynamics defect above
//! `feasibility_tol` ends [`ScpStatus::Infeasible`].

use super::assembly::SubproblemError;
use super::forms::{FormTiming, Forms, Solved};
use super::goal::Goal;
use super::linearize::{linearize_all, propagate_all};
use super::merit::{MeritWeights, Reduction, Terms};
use super::problem::{Problem, ScpError};
use super::settings::ScpSettings;
use super::solution::{IterationRecord, Solution};
use super::subproblem::About;
use super::transcription::Iterate;
use crate::integrate::segment::SegmentMap;
use crate::model::Model;
use std::time::Instant;

/// Consecutive subproblems the convex solver may fail on (each retried with
/// a larger trust weight) before the run ends.
const MAX_CONSECUTIVE_SOLVER_FAILURES: usize = 6;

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

/// Result and how it ended.
#[derive(Debug, Clone)]
pub struct ScpOutcome {
    pub solution: Solution,
    pub status: ScpStatus,
}

/// What the ratio test makes of a candidate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    /// The merit fell by at least `rho0` of the predicted decrease: the
    /// candidate becomes the reference.
    Accept,
    /// The reference stays and the trust weight grows.
    Reject,
}

/// Whether the loop goes on after an iteration.
#[derive(Debug, Clone, PartialEq)]
enum Decision {
    Continue,
    Stop(ScpStatus),
}

/// Solves `goal` from `init` with the SCP. `observer` sees every iteration.
///
/// A P1 goal first runs the objective continuation
/// (`objective_continuation`): one warm-started SCP per weight, each
/// minimizing the objective times that weight, then the real problem from
/// where the last one ended, each stage from the P1 proximal weight
/// `trust_weight_init_p1`. The history holds every stage's iterations,
/// numbered on, each with its `objective_weight`; the status and solution
/// are the real problem's.
pub fn solve<M: Model>(
    model: &M,
    goal: &Goal,
    init: Iterate,
    settings: &ScpSettings,
    observer: &mut dyn FnMut(&IterationRecord),
) -> Result<ScpOutcome, ScpError> {
    let start = Instant::now();
    let weights: &[f64] = match goal {
        Goal::Objective(_) => &settings.objective_continuation,
        Goal::Ray { .. } | Goal::Support { .. } => &[],
    };
    let mut reference = init;
    let mut history = Vec::new();
    for &weight in weights {
        let Goal::Objective(objective) = goal else {
            break;
        };
        let stage = Stage {
            objective_weight: weight,
            first_iteration: history.len() + 1,
        };
        let staged = Goal::Objective(objective.weighted_by(weight));
        let out = solve_stage(model, &staged, reference.clone(), settings, stage, observer)?;
        history.extend(out.solution.history);
        // A stage that ends anywhere finite is a start: the next, more
        // exact stage restores what it broke (the first, most lopsided one
        // often ends infeasible).
        if out.solution.iterate.is_finite() {
            reference = out.solution.iterate;
        }
    }
    let stage = Stage {
        objective_weight: 1.0,
        first_iteration: history.len() + 1,
    };
    let mut out = solve_stage(model, goal, reference, settings, stage, observer)?;
    history.append(&mut out.solution.history);
    out.solution.history = history;
    out.solution.wall_s = start.elapsed().as_secs_f64();
    Ok(out)
}

/// Which stage of the objective continuation a run of the loop is.
#[derive(Debug, Clone, Copy)]
struct Stage {
    objective_weight: f64,
    /// Number of its first iteration in the whole history.
    first_iteration: usize,
}

/// One run of the SCP loop.
fn solve_stage<M: Model>(
    model: &M,
    goal: &Goal,
    init: Iterate,
    settings: &ScpSettings,
    stage: Stage,
    observer: &mut dyn FnMut(&IterationRecord),
) -> Result<ScpOutcome, ScpError> {
    let start = Instant::now();
    let (problem, reference) = Problem::new(model, goal, init, settings)?;
    let mut scp = Scp::new(problem, reference, stage);
    let mut status = ScpStatus::IterationLimit;
    for iteration in 1..=settings.max_iterations {
        let mut timing = FormTiming::default();
        let decision = match scp.solve_subproblem(&mut timing) {
            Err(failure) => scp.subproblem_failed(iteration, failure, timing, observer),
            Ok(solved) => {
                scp.reweigh_merit(&solved);
                let trial = scp.evaluate(solved);
                let verdict = scp.judge(&trial);
                let converged = scp.converged(&trial, verdict);
                scp.record_trial(iteration, &trial, verdict, timing, observer);
                match verdict {
                    Verdict::Accept => scp.accept(trial, converged),
                    Verdict::Reject => scp.reject(&trial, converged),
                }
            }
        };
        if let Decision::Stop(s) = decision {
            status = s;
            break;
        }
    }
    let status = scp.check_feasibility(status);
    Ok(scp.finish(status, start))
}

/// The reference of an iteration and what the loop derives from it.
struct Reference {
    iterate: Iterate,
    /// Its packed scaled vector.
    z: Vec<f64>,
    /// Segment linearizations about it.
    lin: Vec<SegmentMap>,
    /// Its nonlinear terms.
    terms: Terms,
}

/// A step the subproblem proposes, evaluated on the nonlinear problem.
struct Trial {
    candidate: Iterate,
    /// Nonlinear terms at the candidate.
    terms: Terms,
    reduction: Reduction,
    /// Largest scaled component of the trajectory step.
    step: f64,
    exact_dynamics: bool,
    /// The ray goal's supporting normal from this subproblem's multipliers.
    ray_normal: Option<[f64; 3]>,
}

/// The state of the loop between its steps.
struct Scp<'a, M: Model> {
    problem: Problem<'a, M>,
    forms: Forms,
    reference: Reference,
    trust: f64,
    /// Merit decrease of every accepted step so far, in the goal's units.
    progress: f64,
    weights: MeritWeights,
    /// Consecutive subproblems the convex solver failed on.
    failures: usize,
    history: Vec<IterationRecord>,
    /// Time spent linearizing and propagating since the last record, s.
    lin_time: f64,
    /// The ray normal of the subproblem whose candidate is the reference.
    ray_normal: Option<[f64; 3]>,
    /// The reference breaks a cone constraint the merit does not price (a
    /// warm start from a looser problem): the next finite candidate, which
    /// meets it, is accepted whatever the ratio (a restoration step).
    restoring: bool,
    stage: Stage,
}

impl<'a, M: Model> Scp<'a, M> {
    fn new(problem: Problem<'a, M>, iterate: Iterate, stage: Stage) -> Self {
        let settings = problem.settings;
        let t0 = Instant::now();
        let lin = linearize_all(problem.model, &iterate, settings.steps_per_segment);
        let lin_time = t0.elapsed().as_secs_f64();
        let ends: Vec<Vec<f64>> = lin.iter().map(|m| m.end.clone()).collect();
        let terms = problem.nonlinear_terms(&iterate, &ends);
        let restoring = problem.breaks_cone_constraints(&iterate);
        Self {
            forms: Forms::new(&problem),
            weights: problem.fixed_weights(),
            trust: settings.initial_trust_weight(&problem.goal),
            progress: 0.0,
            reference: Reference {
                z: problem.layout.pack(&iterate),
                iterate,
                lin,
                terms,
            },
            problem,
            failures: 0,
            history: Vec::new(),
            lin_time,
            ray_normal: None,
            restoring,
            stage,
        }
    }

    fn settings(&self) -> &'a ScpSettings {
        self.problem.settings
    }

    /// Solves the convex subproblem about the reference (the exact form
    /// first while the reference is nearly feasible).
    fn solve_subproblem(&mut self, timing: &mut FormTiming) -> Result<Solved, SubproblemError> {
        let r = &self.reference;
        let about = About {
            reference: &r.iterate,
            z_ref: &r.z,
            lin: &r.lin,
            trust: self.trust,
        };
        let nearly_feasible = r.terms.max_defect() <= self.settings().feasibility_tol;
        let solved = self
            .forms
            .solve(&self.problem, &about, nearly_feasible, timing)?;
        self.failures = 0;
        Ok(solved)
    }

    /// With `adaptive_merit`, takes the merit's weights from the multipliers
    /// of the subproblem just solved.
    fn reweigh_merit(&mut self, solved: &Solved) {
        if self.settings().adaptive_merit {
            self.weights = self
                .problem
                .multiplier_weights(&solved.sub.y, self.forms.index());
        }
    }

    /// The candidate of a solved subproblem, propagated, and the merit's
    /// predicted and actual decrease.
    fn evaluate(&mut self, solved: Solved) -> Trial {
        let p = &self.problem;
        let l = &p.layout;
        let step = solved.sub.z[..l.n_trajectory()]
            .iter()
            .fold(0.0, |a: f64, v| a.max(v.abs()));
        let modelled_layout = self.forms.layout(&solved);
        let exact_dynamics = solved.exact_dynamics;
        let ray_normal = p.ray_normal(&solved.sub.y, &self.forms.index().point);
        let mut z_new = solved.sub.z;
        for (v, o) in z_new.iter_mut().zip(&self.reference.z) {
            *v += o;
        }
        let candidate = l.unpack(&z_new);
        let tl = Instant::now();
        let ends = if candidate.is_finite() {
            propagate_all(p.model, &candidate, p.settings.steps_per_segment)
        } else {
            let d = p.model.dims();
            vec![vec![f64::NAN; d.nx + d.nc]; l.segments()]
        };
        let terms = p.nonlinear_terms(&candidate, &ends);
        self.lin_time += tl.elapsed().as_secs_f64();
        // Off its ray, the point rows' multipliers are the slack's price,
        // not the set's normal.
        let ray_normal = ray_normal.filter(|_| p.ends_on_ray(&candidate));
        let modelled = p.model_terms(modelled_layout, &z_new, &candidate);
        let reduction = p.reduction(&self.reference.terms, &terms, &modelled, &self.weights);
        Trial {
            candidate,
            terms,
            reduction,
            step,
            exact_dynamics,
            ray_normal,
        }
    }

    /// The ratio test (a restoration step is accepted whatever the ratio).
    fn judge(&self, trial: &Trial) -> Verdict {
        let r = &trial.reduction;
        let restored = self.restoring && trial.candidate.is_finite();
        if r.candidate_cost.is_finite() && (restored || r.rho >= self.settings().rho0) {
            Verdict::Accept
        } else {
            Verdict::Reject
        }
    }

    /// Stationary: the step is below tol; for a P1 goal, an accepted step's
    /// model sees no relative decrease worth another linearization
    /// (predicted >= r |step|^2, so this also bounds the trust-weighted
    /// step); for a reachability goal, the step moves the point little
    /// along its direction ([`Self::step_progress_m`]) and the trajectory
    /// the loop keeps is feasible.
    fn converged(&self, trial: &Trial, verdict: Verdict) -> bool {
        let s = self.settings();
        let stationary = match self.problem.goal {
            Goal::Objective(_) => {
                let Reduction {
                    cost, predicted, ..
                } = trial.reduction;
                verdict == Verdict::Accept && predicted <= s.tol_decrease * cost.abs().max(1e-3)
            }
            // The ray and support objectives carry an arbitrary offset (the
            // origin's position along d), so their progress is judged as a
            // length.
            Goal::Ray { .. } | Goal::Support { .. } => {
                let little = self.step_progress_m(trial)
                    <= s.reach_tol_progress_m
                        .max(s.reach_tol_progress_relative * self.progress_so_far(trial));
                // The loop keeps an accepted step's candidate and a rejected
                // step's reference. Little progress stops only a feasible
                // one: one with a defect left would end Infeasible, where a
                // few more steps close it (BENCHMARKS.md).
                let kept = match verdict {
                    Verdict::Accept => &trial.terms,
                    Verdict::Reject => &self.reference.terms,
                };
                little && self.feasible(kept)
            }
        };
        // A restoration step is taken for the cones, not for progress.
        !self.restoring && (trial.step <= s.tol || stationary)
    }

    /// How far the step moves the point along the goal's direction, m: the
    /// objective's decrease from the reference to the candidate, exact in
    /// the model (it is linear in the ignition node). Not the merit's
    /// predicted decrease: that also counts the closing of penalized
    /// defects and CTCS values the step's model mispredicts, so a feasible
    /// ray whose point has stopped moving went on through streaks of
    /// rejected steps that only tried to close them (BENCHMARKS.md).
    fn step_progress_m(&self, trial: &Trial) -> f64 {
        (self.reference.terms.objective - trial.terms.objective) * self.settings().reach_scale_m
    }

    /// What the relative progress test compares with, in metres: the merit
    /// decrease of the accepted steps, this one included, and for a ray at
    /// least the candidate's distance along it from its origin. A ray
    /// warm-started where it leaves the hull has that length before its
    /// first step; measured by its own steps alone, it would take the
    /// same tail of metre-size steps the test exists to cut.
    fn progress_so_far(&self, trial: &Trial) -> f64 {
        let s = self.settings();
        let merit = (self.progress + trial.reduction.actual.max(0.0)) * s.reach_scale_m;
        match self.problem.goal {
            Goal::Ray { origin, direction } => {
                let p = trial.candidate.ignition_point(self.problem.model);
                let along: f64 = (0..3).map(|a| direction[a] * (p[a] - origin[a])).sum();
                merit.max(along)
            }
            _ => merit,
        }
    }

    /// The candidate becomes the reference; the trust weight adapts to how
    /// well the model predicted the decrease.
    fn accept(&mut self, trial: Trial, converged: bool) -> Decision {
        self.reference.iterate = trial.candidate;
        self.reference.terms = trial.terms;
        self.ray_normal = trial.ray_normal;
        self.restoring = false;
        self.progress += trial.reduction.actual.max(0.0);
        self.forms.reference_moved();
        self.adapt_trust(trial.reduction.rho);
        if converged {
            return Decision::Stop(ScpStatus::Converged);
        }
        self.relinearize();
        Decision::Continue
    }

    /// Grows r after a poor prediction, shrinks it after a very good one.
    fn adapt_trust(&mut self, rho: f64) {
        let s = self.settings();
        if rho < s.rho1 {
            self.trust *= s.trust_grow;
        } else if rho > s.rho2 {
            self.trust /= s.trust_shrink;
        }
        self.trust = self.trust.clamp(s.trust_weight_min, s.trust_weight_max);
    }

    /// Linearizes about the new reference.
    fn relinearize(&mut self) {
        let p = &self.problem;
        let r = &mut self.reference;
        let t1 = Instant::now();
        r.z = p.layout.pack(&r.iterate);
        r.lin = linearize_all(p.model, &r.iterate, p.settings.steps_per_segment);
        self.lin_time += t1.elapsed().as_secs_f64();
    }

    /// The reference stays; the next subproblem has a larger trust weight.
    fn reject(&mut self, trial: &Trial, converged: bool) -> Decision {
        let s = self.settings();
        if converged {
            return Decision::Stop(ScpStatus::Converged);
        }
        if !trial.candidate.is_finite() {
            return Decision::Stop(ScpStatus::NonFinite(
                "subproblem produced a non-finite iterate".into(),
            ));
        }
        self.trust *= s.trust_grow;
        if self.trust > s.trust_weight_max {
            return Decision::Stop(ScpStatus::SolverFailure(format!(
                "trust weight exceeded {:e} without an acceptable step",
                s.trust_weight_max
            )));
        }
        Decision::Continue
    }

    /// The convex solver did not solve the subproblem: retried with a
    /// larger trust weight unless it failed too often, or the failure is
    /// not a solver status.
    fn subproblem_failed(
        &mut self,
        iteration: usize,
        failure: SubproblemError,
        timing: FormTiming,
        observer: &mut dyn FnMut(&IterationRecord),
    ) -> Decision {
        let SubproblemError::Status(msg) = failure else {
            return Decision::Stop(ScpStatus::SolverFailure(failure.to_string()));
        };
        let s = self.settings();
        self.failures += 1;
        let rec = IterationRecord {
            iteration,
            cost: self.problem.merit(&self.reference.terms, &self.weights),
            candidate_cost: f64::NAN,
            max_defect: f64::NAN,
            defect_l1: f64::NAN,
            trust_weight: self.trust,
            rho: f64::NAN,
            accepted: false,
            step: f64::NAN,
            predicted: f64::NAN,
            actual: f64::NAN,
            objective: self.reference.terms.objective,
            linearize_s: std::mem::take(&mut self.lin_time),
            assemble_s: timing.assemble_s,
            solve_s: timing.solve_s,
            clarabel_iterations: timing.ipm_iterations,
            exact_dynamics: false,
            objective_weight: 1.0,
        };
        self.record(rec, observer);
        if self.failures >= MAX_CONSECUTIVE_SOLVER_FAILURES
            || self.trust * s.trust_grow > s.trust_weight_max
        {
            return Decision::Stop(ScpStatus::SolverFailure(format!(
                "convex subproblem failed {} times; last: {msg}",
                self.failures
            )));
        }
        self.trust *= s.trust_grow;
        Decision::Continue
    }

    fn record_trial(
        &mut self,
        iteration: usize,
        trial: &Trial,
        verdict: Verdict,
        timing: FormTiming,
        observer: &mut dyn FnMut(&IterationRecord),
    ) {
        let r = &trial.reduction;
        let rec = IterationRecord {
            iteration,
            cost: r.cost,
            candidate_cost: r.candidate_cost,
            max_defect: trial.terms.max_defect(),
            defect_l1: trial.terms.defect_l1(),
            trust_weight: self.trust,
            rho: r.rho,
            accepted: verdict == Verdict::Accept,
            step: trial.step,
            predicted: r.predicted,
            actual: r.actual,
            objective: trial.terms.objective,
            linearize_s: std::mem::take(&mut self.lin_time),
            assemble_s: timing.assemble_s,
            solve_s: timing.solve_s,
            clarabel_iterations: timing.ipm_iterations,
            exact_dynamics: trial.exact_dynamics,
            objective_weight: 1.0,
        };
        self.record(rec, observer);
    }

    fn record(&mut self, mut rec: IterationRecord, observer: &mut dyn FnMut(&IterationRecord)) {
        rec.iteration += self.stage.first_iteration - 1;
        rec.objective_weight = self.stage.objective_weight;
        observer(&rec);
        self.history.push(rec);
    }

    /// Whether `terms` are those of a trajectory the SCP reports as
    /// feasible: every scaled dynamics (and soft terminal) defect within
    /// `feasibility_tol`.
    fn feasible(&self, terms: &Terms) -> bool {
        let tol = self.settings().feasibility_tol;
        terms.max_defect() <= tol
            && (!self.problem.layout.soft_terminal || terms.max_terminal() <= tol)
    }

    /// A run that stopped stationary or at the iteration limit with a
    /// dynamics (or soft terminal) defect above `feasibility_tol` found no
    /// feasible trajectory: `Infeasible`, naming the worst defect.
    fn check_feasibility(&self, status: ScpStatus) -> ScpStatus {
        if !matches!(status, ScpStatus::Converged | ScpStatus::IterationLimit)
            || self.feasible(&self.reference.terms)
        {
            return status;
        }
        let terms = &self.reference.terms;
        let tol = self.settings().feasibility_tol;
        let (worst, at) = terms.worst_defect();
        let nx = self.problem.layout.dims.nx;
        let iterations = self.history.len();
        ScpStatus::Infeasible(if worst > tol {
            format!(
                "after {iterations} iterations the dynamics defect of segment {} state {} is {worst:.3e} (scaled), above feasibility_tol = {tol:e}",
                at / nx,
                at % nx,
            )
        } else {
            format!(
                "after {iterations} iterations the terminal defect is {:.3e} (scaled), above feasibility_tol = {tol:e}",
                terms.max_terminal(),
            )
        })
    }

    fn finish(self, status: ScpStatus, start: Instant) -> ScpOutcome {
        let (_, objective) = self.problem.objective_of(&self.reference.iterate);
        let terms = &self.reference.terms;
        ScpOutcome {
            solution: Solution {
                converged: status == ScpStatus::Converged,
                max_defect: terms.max_defect(),
                terminal_defect: terms.max_terminal(),
                max_ctcs: terms.max_ctcs,
                objective,
                iterate: self.reference.iterate,
                ray_normal: self.ray_normal,
                history: self.history,
                wall_s: start.elapsed().as_secs_f64(),
            },
            status,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lander::Lander;
    use crate::optim::{guess, Objective};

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
