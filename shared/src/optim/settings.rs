//! SCP parameters (the paper's defaults).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScpSettings {
    pub nodes: usize,
    /// RK4 steps per shooting segment.
    pub steps_per_segment: usize,
    /// Initial trust weight r.
    pub trust_weight_init: f64,
    /// alpha: r *= alpha on poor or rejected steps.
    pub trust_grow: f64,
    /// beta: r /= beta on very good steps.
    pub trust_shrink: f64,
    pub rho0: f64,
    pub rho1: f64,
    pub rho2: f64,
    /// w_m, on the L1 norm of the dynamics defects (scaled units).
    pub w_defect: f64,
    /// w_n, on the L1 norm of the terminal defect.
    pub w_terminal: f64,
    /// w_l, on the squared CTCS end values.
    pub w_ctcs: f64,
    /// Penalty on the L1 slack of P2's point constraint.
    pub w_point: f64,
    /// Converged when every component of the (scaled) step is below this.
    pub tol: f64,
    pub max_iterations: usize,
    pub trust_weight_min: f64,
    pub trust_weight_max: f64,
    /// Terminal conditions as an L1 penalty (w_terminal) instead of exact
    /// constraints.
    pub soft_terminal: bool,
}

impl Default for ScpSettings {
    fn default() -> Self {
        Self {
            nodes: 41,
            steps_per_segment: 8,
            trust_weight_init: 8.0,
            trust_grow: 2.0,
            trust_shrink: 2.0,
            rho0: 0.0,
            rho1: 0.25,
            rho2: 0.7,
            w_defect: 1000.0,
            w_terminal: 50.0,
            w_ctcs: 100.0,
            w_point: 1000.0,
            tol: 1e-5,
            max_iterations: 100,
            trust_weight_min: 1e-3,
            trust_weight_max: 1e8,
            soft_terminal: false,
        }
    }
}
