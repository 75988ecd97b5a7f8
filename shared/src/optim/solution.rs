//! A converged (or abandoned) SCP result, and its conversion to the
//! trajectory file.

use super::transcription::Iterate;
use crate::model::{ignition_node, Model};
use crate::trajectory::{Trajectory, FORMAT};
use serde::Serialize;

/// One SCP iteration's record.
#[derive(Debug, Clone, Serialize)]
pub struct IterationRecord {
    pub iteration: usize,
    /// Nonlinear penalized cost at the reference before the step.
    pub cost: f64,
    /// Nonlinear penalized cost of the candidate.
    pub candidate_cost: f64,
    /// Largest scaled dynamics defect of the candidate.
    pub max_defect: f64,
    /// L1 norm of scaled defects of the candidate.
    pub defect_l1: f64,
    pub trust_weight: f64,
    pub rho: f64,
    pub accepted: bool,
    /// Largest scaled step component.
    pub step: f64,
    /// Decrease of the merit the subproblem predicted, and the actual one
    /// (rho = actual / predicted).
    pub predicted: f64,
    pub actual: f64,
    /// Scaled objective of the candidate (no penalties).
    pub objective: f64,
    pub linearize_s: f64,
    pub assemble_s: f64,
    pub solve_s: f64,
    /// Interior-point iterations of every convex solve of this iteration.
    pub clarabel_iterations: u32,
    /// The subproblem was solved in its exact-dynamics form (no virtual
    /// controls; `exact_dynamics_first`).
    pub exact_dynamics: bool,
    /// The weight the objective carried in this iteration's stage of the
    /// objective continuation (1: the real problem); `cost`, `objective`
    /// and the decreases are at that weight.
    pub objective_weight: f64,
}

/// Result of one optimization.
#[derive(Debug, Clone)]
pub struct Solution {
    pub iterate: Iterate,
    pub history: Vec<IterationRecord>,
    pub converged: bool,
    /// Largest scaled dynamics defect of the final iterate.
    pub max_defect: f64,
    /// Largest scaled terminal defect.
    pub terminal_defect: f64,
    /// Largest CTCS end value.
    pub max_ctcs: f64,
    /// Objective of the final iterate in physical units (kg, s or m).
    pub objective: f64,
    /// Ray goal: the unit outward normal of the reachable set at the final
    /// point, from the multipliers of the subproblem that produced it
    /// ([`super::problem::Problem::ray_normal`]).
    pub ray_normal: Option<[f64; 3]>,
    pub wall_s: f64,
}

impl Solution {
    /// Fuel used, kg.
    pub fn fuel<M: Model>(&self, model: &M) -> f64 {
        let m = model.mass_index();
        self.iterate.x[0][m] - self.iterate.x.last().expect("nodes")[m]
    }
    /// Flight time, s.
    pub fn flight_time(&self) -> f64 {
        0.5 * (self.iterate.dilation[0] + self.iterate.dilation[1])
    }
    pub fn ignition_point<M: Model>(&self, model: &M) -> [f64; 3] {
        self.iterate.ignition_point(model)
    }

    /// The trajectory file; `n_thrust` leading controls go to `thrust`, the
    /// rest to `fins`.
    pub fn to_trajectory<M: Model>(&self, model: &M, n_thrust: usize) -> Trajectory {
        iterate_to_trajectory(model, &self.iterate, n_thrust)
    }
}

/// Trajectory file of an iterate.
pub fn iterate_to_trajectory<M: Model>(model: &M, it: &Iterate, n_thrust: usize) -> Trajectory {
    let nodes = it.nodes();
    let _ = ignition_node(nodes);
    Trajectory {
        format: FORMAT.into(),
        nodes,
        tau_a: it.dilation[0],
        tau_p: it.dilation[1],
        x0: model.initial_state(),
        t: Trajectory::node_times(nodes, it.dilation[0], it.dilation[1]),
        states: it.x.clone(),
        thrust: it.u.iter().map(|u| u[..n_thrust].to_vec()).collect(),
        fins: it.u.iter().map(|u| u[n_thrust..].to_vec()).collect(),
        ignition_point: it.ignition_point(model),
        extra: Default::default(),
    }
}

/// Iterate of a trajectory file.
pub fn trajectory_to_iterate(t: &Trajectory) -> Iterate {
    Iterate {
        x: t.states.clone(),
        u: (0..t.nodes).map(|k| t.control(k)).collect(),
        dilation: [t.tau_a, t.tau_p],
    }
}
