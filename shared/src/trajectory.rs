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

/// What a model's trajectory files hold: the state's length and the split
/// of the control into `thrust` and `fins` ([`crate::mission::Mission::trajectory_shape`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrajectoryShape {
    pub nx: usize,
    pub n_thrust: usize,
    pub n_fins: usize,
}

/// What a scenario's certificates hold: its model's trajectory shape on
/// the scenario's grid ([`crate::mission::Mission::certificate_shape`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CertificateShape {
    pub trajectory: TrajectoryShape,
    pub nodes: usize,
}

impl CertificateShape {
    /// Checks `t` as a certificate of this scenario: [`Trajectory::validate`]
    /// and the scenario's node count.
    pub fn check(&self, t: &Trajectory) -> Result<(), TrajectoryError> {
        t.validate(&self.trajectory)?;
        if t.nodes != self.nodes {
            return Err(bad(
                "nodes",
                format!("is {}, the scenario has {}", t.nodes, self.nodes),
            ));
        }
        Ok(())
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

    /// Checks shape and finiteness against the model's state and control sizes.
    pub fn validate(&self, shape: &TrajectoryShape) -> Result<(), TrajectoryError> {
        let TrajectoryShape {
            nx,
            n_thrust,
            n_fins,
        } = *shape;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Mission;
    use crate::optim::guess;
    use crate::optim::solution::iterate_to_trajectory;
    use crate::scenario::Scenario;
    use crate::with_model;

    fn field(e: TrajectoryError) -> String {
        let TrajectoryError::Field { field, .. } = e;
        field
    }

    /// A guess on the scenario's grid passes; another grid or another
    /// control split is named by its field.
    #[test]
    fn a_certificate_must_have_its_scenarios_shape() {
        let mission = Mission::new(&Scenario::bundled("kerbin-rtls").unwrap()).unwrap();
        let shape = mission.certificate_shape();
        assert_eq!(
            shape.trajectory,
            TrajectoryShape {
                nx: 11,
                n_thrust: 3,
                n_fins: 2
            }
        );
        let on = |nodes: usize| {
            with_model!(&mission.vehicle, m => {
                let it = guess::zero_control(m, nodes, mission.dilation_guess, 4);
                iterate_to_trajectory(m, &it, mission.n_thrust())
            })
        };
        let good = on(shape.nodes);
        shape.check(&good).unwrap();
        assert_eq!(field(shape.check(&on(21)).unwrap_err()), "nodes");
        let mut merged = good.clone();
        for (t, f) in merged.thrust.iter_mut().zip(&good.fins) {
            t.extend_from_slice(f);
        }
        assert_eq!(field(shape.check(&merged).unwrap_err()), "thrust");
        let mut short = good;
        short.x0.pop();
        assert_eq!(field(shape.check(&short).unwrap_err()), "x0");
    }
}
