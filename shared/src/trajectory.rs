//! The trajectory file of spec section 7 (`ignition-trajectory/1`): what every
//! solution, hull-vertex certificate and API download carries, in SI units.

use serde::{Deserialize, Serialize};

pub const FORMAT: &str = "ignition-trajectory/1";

/// A two-phase trajectory on a uniform normalized-time grid. Generic over
/// the model: `states` rows have the model's state length, `thrust` and
/// `fins` split the booster's control (other models put all controls in
/// `thrust` and leave `fins` rows empty).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Trajectory {
    pub format: String,
    pub nodes: usize,
    /// Aerodynamic-phase dilation, s (the phase lasts tau_a / 2).
    pub tau_a: f64,
    /// Powered-phase dilation, s.
    pub tau_p: f64,
    pub x0: Vec<f64>,
    /// Physical time of each node, s.
    pub t: Vec<f64>,
    pub states: Vec<Vec<f64>>,
    pub thrust: Vec<Vec<f64>>,
    pub fins: Vec<Vec<f64>>,
    pub ignition_point: [f64; 3],
    /// Extra keys (objective, cost history, scenario name, verification...).
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// Why a trajectory file cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TrajectoryError {
    #[error("trajectory field `{field}`: {reason}")]
    Field { field: String, reason: String },
}

fn bad(field: &str, reason: impl Into<String>) -> TrajectoryError {
    TrajectoryError::Field {
        field: field.into(),
        reason: reason.into(),
    }
}

impl Trajectory {
    /// Physical time at normalized time tau.
    pub fn time_at(tau: f64, tau_a: f64, tau_p: f64) -> f64 {
        if tau < 0.5 {
            tau_a * tau
        } else {
            0.5 * tau_a + tau_p * (tau - 0.5)
        }
    }

    /// Node times for `nodes` uniform nodes.
    pub fn node_times(nodes: usize, tau_a: f64, tau_p: f64) -> Vec<f64> {
        (0..nodes)
            .map(|k| Self::time_at(k as f64 / (nodes - 1) as f64, tau_a, tau_p))
            .collect()
    }

    /// Full control row of node k (thrust then fins).
    pub fn control(&self, k: usize) -> Vec<f64> {
        let mut u = self.thrust[k].clone();
        u.extend_from_slice(&self.fins[k]);
        u
    }

    /// Checks shape and finiteness against the expected state and control sizes.
    pub fn validate(
        &self,
        nx: usize,
        n_thrust: usize,
        n_fins: usize,
    ) -> Result<(), TrajectoryError> {
        if self.format != FORMAT {
            return Err(bad(
                "format",
                format!("`{}` is not `{FORMAT}`", self.format),
            ));
        }
        if self.nodes < 3 || self.nodes.is_multiple_of(2) {
            return Err(bad(
                "nodes",
                format!("{} must be odd and at least 3", self.nodes),
            ));
        }
        for (name, v) in [("tau_a", self.tau_a), ("tau_p", self.tau_p)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, format!("{v} must be finite and positive")));
            }
        }
        if self.x0.len() != nx {
            return Err(bad(
                "x0",
                format!("has {} entries, the model's state has {nx}", self.x0.len()),
            ));
        }
        let rows = [
            ("states", &self.states, nx),
            ("thrust", &self.thrust, n_thrust),
            ("fins", &self.fins, n_fins),
        ];
        for (name, m, w) in rows {
            if m.len() != self.nodes {
                return Err(bad(
                    name,
                    format!("has {} rows, `nodes` is {}", m.len(), self.nodes),
                ));
            }
            for (k, row) in m.iter().enumerate() {
                if row.len() != w {
                    return Err(bad(
                        name,
                        format!("row {k} has {} entries, expected {w}", row.len()),
                    ));
                }
                if let Some(v) = row.iter().find(|v| !v.is_finite()) {
                    return Err(bad(name, format!("row {k} holds the non-finite value {v}")));
                }
            }
        }
        if let Some(v) = self.x0.iter().find(|v| !v.is_finite()) {
            return Err(bad("x0", format!("holds the non-finite value {v}")));
        }
        Ok(())
    }
}
