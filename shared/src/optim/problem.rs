//! The inputs of one SCP run, checked once: model, goal, settings, the
//! transcription's layout, and the physical objective of an iterate.

use super::goal::{Goal, Objective};
use super::linearize::supported;
use super::settings::ScpSettings;
use super::transcription::{Iterate, Layout};
use crate::model::{ignition_node, Model};
use crate::validation::{describe, FieldError};

/// Inputs the SCP refuses.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ScpError {
    #[error("initial guess: {0}")]
    BadGuess(String),
    #[error("model: {0}")]
    Unsupported(String),
    #[error("goal: {0}")]
    BadGoal(String),
    #[error("settings: {}", describe(.0))]
    BadSettings(Vec<FieldError>),
}

/// A model, goal and settings the SCP accepts, with what it derives from
/// them once.
pub(super) struct Problem<'a, M: Model> {
    pub model: &'a M,
    pub goal: Goal,
    pub layout: Layout,
    pub settings: &'a ScpSettings,
    /// (state index, value) of every terminal condition.
    pub terminal: Vec<(usize, f64)>,
    pub x0: Vec<f64>,
    /// Dilation bounds of the two phases, s.
    pub bounds: [(f64, f64); 2],
    pub ignition: usize,
    pub pos_idx: [usize; 3],
    pub pos_scale: f64,
    /// Length that counts as one unit of the ray and support objectives, m.
    pub reach_scale: f64,
}

impl<'a, M: Model> Problem<'a, M> {
    /// Validates the inputs; returns the problem and the reference the SCP
    /// starts from (the guess with the fixed initial state and its
    /// dilations clamped to their bounds).
    pub fn new(
        model: &'a M,
        goal: &Goal,
        init: Iterate,
        settings: &'a ScpSettings,
    ) -> Result<(Self, Iterate), ScpError> {
        let d = model.dims();
        if !supported(model) {
            return Err(ScpError::Unsupported(format!(
                "nx + nu = {} is outside the compiled dual widths",
                d.nx + d.nu
            )));
        }
        settings.validate().map_err(ScpError::BadSettings)?;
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

    /// Scaled objective of an iterate and its physical value.
    pub fn objective_of(&self, it: &Iterate) -> (f64, f64) {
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

    /// Ray goal: the outward normal of the reachable set at the ray's end
    /// that the point rows' multipliers `y` (Clarabel's signs) imply, as a
    /// unit vector; `None` for other goals or non-finite multipliers.
    ///
    /// Maximizing `d · r` with `(I - dd')(r - origin) = 0`, stationarity
    /// says the other constraints' outward normal at the optimum is
    /// `d / R + (I - dd') y / P` per metre (R the reach scale, P the
    /// position scale of the point rows): the supporting plane the
    /// defect-hull method records for a ray, which is `d` itself when the
    /// point rows are slack. Its component along `d` is `1 / R`, so it
    /// always faces the way the ray went.
    pub fn ray_normal(&self, y: &[f64], point_rows: &[usize]) -> Option<[f64; 3]> {
        let Goal::Ray { direction: d, .. } = self.goal else {
            return None;
        };
        if point_rows.len() != 3 {
            return None;
        }
        let ya: [f64; 3] =
            std::array::from_fn(|a| y.get(point_rows[a]).copied().unwrap_or(f64::NAN));
        let along: f64 = (0..3).map(|a| d[a] * ya[a]).sum();
        let n: [f64; 3] = std::array::from_fn(|b| {
            d[b] / self.reach_scale + (ya[b] - along * d[b]) / self.pos_scale
        });
        let length = n.iter().map(|v| v * v).sum::<f64>().sqrt();
        (length.is_finite() && length > 0.0).then(|| n.map(|v| v / length))
    }

    /// Ray goal: whether the ignition point of `it` lies on the ray, to
    /// within `reach_tol_progress_m` (the point constraint is soft; a ray
    /// the trajectory cannot follow ends off it).
    pub fn ends_on_ray(&self, it: &Iterate) -> bool {
        let off = self.off_ray(it.ignition_point(self.model));
        let metres = off.iter().map(|v| v * v).sum::<f64>().sqrt() * self.pos_scale;
        metres <= self.settings.reach_tol_progress_m
    }

    /// Ray goal: the part of r(1/2) - origin off the ray, scaled.
    pub fn off_ray(&self, r: [f64; 3]) -> [f64; 3] {
        match self.goal {
            Goal::Ray { origin, direction } => {
                let w: [f64; 3] = std::array::from_fn(|a| r[a] - origin[a]);
                let along: f64 = (0..3).map(|a| direction[a] * w[a]).sum();
                std::array::from_fn(|a| (w[a] - along * direction[a]) / self.pos_scale)
            }
            _ => [0.0; 3],
        }
    }
}
