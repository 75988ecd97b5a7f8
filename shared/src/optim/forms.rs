//! The two forms of the convex subproblem, each with its solver: penalized
//! (virtual controls on the dynamics) and exact-dynamics (none, a smaller
//! KKT system). While the reference is nearly feasible the exact form is
//! tried first; its solution is kept only when every dynamics multiplier is
//! within the virtual control's price, which makes it the penalized form's
//! solution too, so the iterates do not depend on the choice.

use super::assembly::{ConeRows, ConvexProblem, SubSolution, SubproblemError};
use super::problem::Problem;
use super::subproblem::{About, RowIndex};
use super::transcription::Layout;
use crate::model::Model;
use std::time::Instant;

/// Interior-point iteration cap of an exact-form attempt, so that a failing
/// attempt costs no more than the penalized solve it precedes.
const EXACT_FORM_MAX_IPM_ITERATIONS: u32 = 60;

/// Time and interior-point iterations spent on one SCP iteration's
/// subproblems (one or two attempts).
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct FormTiming {
    pub assemble_s: f64,
    pub solve_s: f64,
    pub ipm_iterations: u32,
}

/// A solved subproblem, and whether the exact-dynamics form solved it.
pub(super) struct Solved {
    pub sub: SubSolution,
    pub exact_dynamics: bool,
}

impl<'a, M: Model> Problem<'a, M> {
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
}

/// One form of the convex subproblem: its columns, its linear cost and its
/// solver (whose structure is fixed after the first solve).
struct Form {
    layout: Layout,
    q: Vec<f64>,
    p_diag: Vec<f64>,
    convex: ConvexProblem,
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

    /// Builds the subproblem about `about` into `rows` and `index`, and
    /// solves it.
    fn solve<M: Model>(
        &mut self,
        problem: &Problem<'_, M>,
        about: &About<'_>,
        rows: &mut ConeRows,
        index: &mut RowIndex,
        timing: &mut FormTiming,
    ) -> Result<SubSolution, SubproblemError> {
        let ta = Instant::now();
        problem.build_subproblem(&self.layout, about, rows, index, &mut self.p_diag);
        timing.assemble_s += ta.elapsed().as_secs_f64();
        let ts = Instant::now();
        let sub = self.convex.solve(&self.p_diag, &self.q, rows);
        timing.solve_s += ts.elapsed().as_secs_f64();
        timing.ipm_iterations += self.convex.last_iterations();
        sub
    }
}

/// The penalized and the exact-dynamics form, the rows they share, and the
/// choice between them (module notes).
pub(super) struct Forms {
    penalized: Form,
    exact: Form,
    rows: ConeRows,
    index: RowIndex,
    /// An exact-form attempt failed about the current reference.
    exact_failed: bool,
}

impl Forms {
    pub fn new<M: Model>(problem: &Problem<'_, M>) -> Self {
        let l = &problem.layout;
        let tol = problem.settings.conic_tolerance;
        let penalized = Form::new(
            problem,
            l.clone(),
            ConvexProblem::new(l.n_vars()).with_tolerance(tol),
        );
        let exact_layout = l.without_virtual_controls();
        let exact_convex = ConvexProblem::new(exact_layout.n_vars())
            .with_tolerance(tol)
            .with_max_iterations(EXACT_FORM_MAX_IPM_ITERATIONS);
        Self {
            penalized,
            exact: Form::new(problem, exact_layout, exact_convex),
            rows: ConeRows::default(),
            index: RowIndex::default(),
            exact_failed: false,
        }
    }

    /// Solves the subproblem about `about`: in the exact form first when
    /// `exact_dynamics_first` is set, the reference is `nearly_feasible`
    /// and no exact attempt has failed about it; else, or when that
    /// solution is not the penalized one's, in the penalized form.
    pub fn solve<M: Model>(
        &mut self,
        problem: &Problem<'_, M>,
        about: &About<'_>,
        nearly_feasible: bool,
        timing: &mut FormTiming,
    ) -> Result<Solved, SubproblemError> {
        let try_exact =
            problem.settings.exact_dynamics_first && !self.exact_failed && nearly_feasible;
        if try_exact {
            let (rows, index) = (&mut self.rows, &mut self.index);
            match self.exact.solve(problem, about, rows, index, timing) {
                Ok(sub) if problem.penalty_is_exact(&sub.y, &self.index) => {
                    return Ok(Solved {
                        sub,
                        exact_dynamics: true,
                    })
                }
                _ => self.exact_failed = true,
            }
        }
        let sub = self
            .penalized
            .solve(problem, about, &mut self.rows, &mut self.index, timing)?;
        Ok(Solved {
            sub,
            exact_dynamics: false,
        })
    }

    /// A step was accepted: the exact form may be tried again.
    pub fn reference_moved(&mut self) {
        self.exact_failed = false;
    }

    /// Rows of the multipliers of the last solve.
    pub fn index(&self) -> &RowIndex {
        &self.index
    }

    /// Columns of the form that gave `solved`.
    pub fn layout(&self, solved: &Solved) -> &Layout {
        if solved.exact_dynamics {
            &self.exact.layout
        } else {
            &self.penalized.layout
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lander::Lander;
    use crate::optim::linearize::linearize_all;
    use crate::optim::transcription::Iterate;
    use crate::optim::{guess, solve, Goal, Objective, ScpSettings};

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
        let (problem, reference) = Problem::new(model, &goal, reference, settings).unwrap();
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
}
