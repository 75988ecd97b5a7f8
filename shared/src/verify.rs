//! Independent check of a solution: re-integrate its controls from the fixed
//! initial state with the tight adaptive integrator (not the shooting map the
//! optimizer saw) and measure the landing and every path constraint densely.

use crate::integrate::dopri::Tolerance;
use crate::integrate::simulate::{simulate, ControlHistory, Sample};
use crate::model::{ignition_node, Model, PathValue, Phase};
use crate::optim::transcription::Iterate;
use serde::Serialize;

/// Worst value of one path quantity over the re-integrated flight.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WorstPath {
    pub name: String,
    pub unit: String,
    /// Value where the relative violation is largest.
    pub value: f64,
    pub limit: f64,
    /// (value - limit) / |limit| for upper bounds, mirrored for lower; <= 0 is satisfied.
    pub relative_violation: f64,
    pub t_s: f64,
}

impl WorstPath {
    /// `q_alpha reaches 1.2e5 Pa deg at t = 40.10 s, 6.00% beyond its limit
    /// ... (allowed 5%)`: the message of a value beyond `allowed`.
    pub fn beyond(&self, allowed: f64) -> String {
        format!(
            "{} reaches {:.6e} {} at t = {:.2} s, {:.2}% beyond its limit {:.6e} (allowed {}%)",
            self.name,
            self.value,
            self.unit,
            self.t_s,
            100.0 * self.relative_violation,
            self.limit,
            100.0 * allowed
        )
    }
}

/// How far beyond its limit a re-integrated value may lie before the check
/// calls it violated. A value at an active limit lands a hair on either side
/// of it: the optimizer meets the limit to its convergence tolerance, the
/// integrator adds its own error, and nodal constraints are imposed at the
/// nodes only. Within these bounds a value is at its limit, not beyond it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ViolationTolerance {
    /// Of a path constraint: (value - limit) / |limit|.
    pub path_relative: f64,
    /// Of a nodal constraint between nodes: violation / magnitude of the
    /// constraint's terms ([`crate::model::NodalConstraint::magnitude`]).
    pub nodal_relative: f64,
}

impl Default for ViolationTolerance {
    fn default() -> Self {
        ViolationTolerance {
            path_relative: 1e-3,
            nodal_relative: 1e-3,
        }
    }
}

/// What re-integration found.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Verification {
    pub samples: usize,
    /// Distance of the final position from the target position, m.
    pub landing_miss_m: f64,
    /// Speed relative to the target velocity at the end, m/s.
    pub final_speed_m_s: f64,
    /// Largest |terminal state - target| over the remaining terminal conditions
    /// (attitude rad and rate rad/s for the booster).
    pub final_other_max: f64,
    pub final_state: Vec<f64>,
    pub ignition_point: [f64; 3],
    pub worst: Vec<WorstPath>,
    /// Largest nodal-constraint violation sampled between nodes: `value` in
    /// physical units, `relative_violation` against the constraint's
    /// magnitude there, `limit` 0.
    pub nodal_worst: Vec<WorstPath>,
}

impl Verification {
    /// The path and nodal constraints broken beyond `tol`.
    pub fn violations(&self, tol: &ViolationTolerance) -> Vec<&WorstPath> {
        let path = self
            .worst
            .iter()
            .filter(|w| w.relative_violation > tol.path_relative);
        let nodal = self
            .nodal_worst
            .iter()
            .filter(|w| w.relative_violation > tol.nodal_relative);
        path.chain(nodal).collect()
    }

    /// The path quantity with the largest relative violation (the one
    /// nearest its limit when all hold); `None` for a model without path
    /// constraints.
    pub fn worst_path(&self) -> Option<&WorstPath> {
        self.worst
            .iter()
            .max_by(|a, b| a.relative_violation.total_cmp(&b.relative_violation))
    }

    /// Largest relative violation over all path quantities.
    pub fn max_relative_violation(&self) -> f64 {
        self.worst
            .iter()
            .map(|w| w.relative_violation)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Why verification could not run.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum VerifyError {
    #[error("re-integration failed: {0}")]
    Integration(#[from] crate::integrate::dopri::IntegrationError),
    #[error("re-integrated state is not finite")]
    NonFinite,
}

/// Re-integrates `it` with `samples_per_segment` outputs per segment.
pub fn verify<M: Model>(
    model: &M,
    it: &Iterate,
    samples_per_segment: usize,
    tol: Tolerance,
) -> Result<(Verification, Vec<Sample>), VerifyError> {
    let controls = ControlHistory {
        u: it.u.clone(),
        tau_a: it.dilation[0],
        tau_p: it.dilation[1],
    };
    let x0 = model.initial_state();
    let samples = simulate(model, &x0, &controls, samples_per_segment.max(1), tol)?;
    let last = samples.last().ok_or(VerifyError::NonFinite)?;
    if last.x.iter().any(|v| !v.is_finite()) {
        return Err(VerifyError::NonFinite);
    }
    let pos = model.position_indices();
    let targets = model.terminal_conditions();
    let target_of = |i: usize| {
        targets
            .iter()
            .find(|(j, _)| *j == i)
            .map(|(_, v)| *v)
            .unwrap_or(0.0)
    };
    let miss = pos
        .iter()
        .map(|&i| (last.x[i] - target_of(i)).powi(2))
        .sum::<f64>()
        .sqrt();
    let vel: Vec<usize> = pos.iter().map(|&i| i + 3).collect();
    let speed = vel
        .iter()
        .map(|&i| (last.x[i] - target_of(i)).powi(2))
        .sum::<f64>()
        .sqrt();
    let other = targets
        .iter()
        .filter(|(i, _)| !pos.contains(i) && !vel.contains(i))
        .map(|(i, v)| (last.x[*i] - v).abs())
        .fold(0.0, f64::max);
    let nodes = it.nodes();
    let ign_tau = 0.5;
    let ignition = samples
        .iter()
        .min_by(|a, b| (a.tau - ign_tau).abs().total_cmp(&(b.tau - ign_tau).abs()))
        .map(|s| pos.map(|i| s.x[i]))
        .unwrap_or([f64::NAN; 3]);
    // Names are the model's static strings until the end: the worst of a
    // quantity is replaced at many of the 2,000 samples.
    let mut worst: Vec<Worst> = Vec::new();
    let mut nodal: Vec<Worst> = Vec::new();
    let update = |list: &mut Vec<Worst>, found: Worst| {
        if !found.relative_violation.is_finite() {
            return;
        }
        match list.iter_mut().find(|w| w.name == found.name) {
            Some(w) if found.relative_violation > w.relative_violation => *w = found,
            Some(_) => {}
            None => list.push(found),
        }
    };
    for s in &samples {
        for PathValue {
            name,
            unit,
            value,
            limit,
            bound,
        } in model.path_values(&s.x, &s.u, s.phase)
        {
            let pv = PathValue {
                name,
                unit,
                value,
                limit,
                bound,
            };
            let found = Worst {
                name,
                unit,
                value,
                limit,
                relative_violation: pv.relative_violation(),
                t_s: s.t,
            };
            update(&mut worst, found);
        }
        // Nodal constraints of the nearest node of the sample's own phase:
        // a sample at the end of the aerodynamic phase (engine still off)
        // is held to the last aerodynamic node's constraints, not to the
        // ignition node's thrust limits.
        let nearest = ((s.tau * (nodes - 1) as f64).round() as usize).min(nodes - 1);
        let k = match s.phase {
            Phase::Aero => nearest.min(ignition_node(nodes).saturating_sub(1)),
            Phase::Powered => nearest.max(ignition_node(nodes)),
        };
        for con in model.nodal_constraints_at(k, nodes, &s.x, &s.u) {
            if !model.nodal_checked_at(con.name(), &s.x) {
                continue;
            }
            let v = con.violation(&s.x, &s.u);
            let rel = v / con.magnitude(&s.x, &s.u).max(f64::MIN_POSITIVE);
            let found = Worst {
                name: con.name(),
                unit: "physical",
                value: v,
                limit: 0.0,
                relative_violation: rel,
                t_s: s.t,
            };
            update(&mut nodal, found);
        }
    }
    Ok((
        Verification {
            samples: samples.len(),
            landing_miss_m: miss,
            final_speed_m_s: speed,
            final_other_max: other,
            final_state: last.x.clone(),
            ignition_point: ignition,
            worst: worst.into_iter().map(Worst::into_report).collect(),
            nodal_worst: nodal.into_iter().map(Worst::into_report).collect(),
        },
        samples,
    ))
}

/// A [`WorstPath`] while the samples are read.
struct Worst {
    name: &'static str,
    unit: &'static str,
    value: f64,
    limit: f64,
    relative_violation: f64,
    t_s: f64,
}

impl Worst {
    fn into_report(self) -> WorstPath {
        WorstPath {
            name: self.name.into(),
            unit: self.unit.into(),
            value: self.value,
            limit: self.limit,
            relative_violation: self.relative_violation,
            t_s: self.t_s,
        }
    }
}

/// The integrator tolerance of a verification at relative tolerance `rtol`.
pub fn tolerance(rtol: f64) -> Tolerance {
    Tolerance {
        rtol,
        atol: rtol,
        max_steps: 1_000_000,
    }
}

/// Default verification: 50 samples per segment (2,000 on 41 nodes), tight tolerance.
pub fn verify_default<M: Model>(
    model: &M,
    it: &Iterate,
    rtol: f64,
) -> Result<(Verification, Vec<Sample>), VerifyError> {
    verify(model, it, 50, tolerance(rtol))
}
