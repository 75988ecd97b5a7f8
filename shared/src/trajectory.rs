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

    /// The weighted sum of trajectories of one shape (node values, controls,
    /// dilations and ignition points alike), weights nonnegative with sum
    /// one: a warm start between certified points, not itself a
    /// certificate (its defects are of second order in the distance
    /// between them). The extra keys are dropped.
    pub fn blend(parts: &[(&Trajectory, f64)]) -> Result<Trajectory, TrajectoryError> {
        let Some(&(first, _)) = parts.first() else {
            return Err(bad("blend", "has no trajectory"));
        };
        let total: f64 = parts.iter().map(|(_, w)| w).sum();
        if parts.iter().any(|(_, w)| !(w.is_finite() && *w >= 0.0)) || (total - 1.0).abs() > 1e-9 {
            return Err(bad(
                "blend",
                format!(
                    "weights {:?} must be finite, nonnegative and sum to one",
                    parts.iter().map(|(_, w)| *w).collect::<Vec<_>>()
                ),
            ));
        }
        let rows = |t: &Trajectory| {
            [&t.states, &t.thrust, &t.fins].map(|m| m.iter().map(Vec::len).collect::<Vec<_>>())
        };
        if let Some((i, _)) = parts.iter().enumerate().find(|(_, (t, _))| {
            t.nodes != first.nodes || t.x0 != first.x0 || rows(t) != rows(first)
        }) {
            return Err(bad(
                "blend",
                format!("trajectory {i} differs from the first in its grid, x0 or row widths"),
            ));
        }
        let sum = |pick: fn(&Trajectory) -> &Vec<Vec<f64>>| -> Vec<Vec<f64>> {
            let mut out: Vec<Vec<f64>> = pick(first).iter().map(|r| vec![0.0; r.len()]).collect();
            for (t, w) in parts {
                for (o, r) in out.iter_mut().zip(pick(t)) {
                    o.iter_mut().zip(r).for_each(|(o, v)| *o += w * v);
                }
            }
            out
        };
        let scalar =
            |pick: fn(&Trajectory) -> f64| parts.iter().map(|(t, w)| w * pick(t)).sum::<f64>();
        let (tau_a, tau_p) = (scalar(|t| t.tau_a), scalar(|t| t.tau_p));
        Ok(Trajectory {
            format: first.format.clone(),
            nodes: first.nodes,
            tau_a,
            tau_p,
            x0: first.x0.clone(),
            t: Self::node_times(first.nodes, tau_a, tau_p),
            states: sum(|t| &t.states),
            thrust: sum(|t| &t.thrust),
            fins: sum(|t| &t.fins),
            ignition_point: std::array::from_fn(|a| {
                parts.iter().map(|(t, w)| w * t.ignition_point[a]).sum()
            }),
            extra: Default::default(),
        })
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

    /// A blend is the weighted sum of its parts entry by entry; its
    /// recorded ignition point is the one its own states give; weights
    /// off the simplex and parts of another grid are refused.
    #[test]
    fn a_blend_is_the_weighted_sum_of_its_parts() {
        let mission = Mission::new(&Scenario::bundled("kerbin-rtls").unwrap()).unwrap();
        with_model!(&mission.vehicle, m => {
            let nodes = mission.certificate_shape().nodes;
            let mut a = guess::zero_control(m, nodes, mission.dilation_guess, 4);
            let mut b = a.clone();
            for (k, x) in a.x.iter_mut().enumerate() {
                x[1] += 10.0 * k as f64;
            }
            for (k, (x, u)) in b.x.iter_mut().zip(b.u.iter_mut()).enumerate() {
                x[2] -= 3.0 * k as f64;
                u[0] = 0.25;
            }
            b.dilation = [a.dilation[0] + 2.0, a.dilation[1] + 4.0];
            let (ta, tb) = (
                iterate_to_trajectory(m, &a, mission.n_thrust()),
                iterate_to_trajectory(m, &b, mission.n_thrust()),
            );
            let mixed = Trajectory::blend(&[(&ta, 0.25), (&tb, 0.75)]).unwrap();
            mission.certificate_shape().check(&mixed).unwrap();
            for k in 0..nodes {
                for i in 0..ta.states[k].len() {
                    let want = 0.25 * ta.states[k][i] + 0.75 * tb.states[k][i];
                    assert!((mixed.states[k][i] - want).abs() <= 1e-12 * want.abs().max(1.0));
                }
                assert!((mixed.thrust[k][0] - 0.75 * 0.25).abs() < 1e-15);
            }
            assert!((mixed.tau_p - (0.25 * ta.tau_p + 0.75 * tb.tau_p)).abs() < 1e-12);
            assert_eq!(mixed.t, Trajectory::node_times(nodes, mixed.tau_a, mixed.tau_p));
            let own = crate::optim::solution::trajectory_to_iterate(&mixed).ignition_point(m);
            for (x, y) in mixed.ignition_point.iter().zip(own) {
                assert!((x - y).abs() <= 1e-9 * y.abs().max(1.0), "{x} against {y}");
            }
            let err = |r: Result<Trajectory, TrajectoryError>| field(r.unwrap_err());
            assert_eq!(err(Trajectory::blend(&[(&ta, 0.5), (&tb, 0.6)])), "blend");
            assert_eq!(err(Trajectory::blend(&[(&ta, 1.5), (&tb, -0.5)])), "blend");
            assert_eq!(err(Trajectory::blend(&[])), "blend");
            let coarse = iterate_to_trajectory(
                m,
                &guess::zero_control(m, 21, mission.dilation_guess, 4),
                mission.n_thrust(),
            );
            assert_eq!(err(Trajectory::blend(&[(&ta, 0.5), (&coarse, 0.5)])), "blend");
        });
    }

    /// A certificate crosses the wire (worker to server, server to
    /// bundle) as JSON; every float must come back bit for bit, or the
    /// trajectory `ignition verify` re-flies is not the one that was
    /// certified. The values cover every exponent, subnormals included.
    #[test]
    fn a_certificate_crosses_json_bit_for_bit() {
        let mission = Mission::new(&Scenario::bundled("kerbin-rtls").unwrap()).unwrap();
        let mut t = with_model!(&mission.vehicle, m => {
            let nodes = mission.certificate_shape().nodes;
            let it = guess::zero_control(m, nodes, mission.dilation_guess, 4);
            iterate_to_trajectory(m, &it, mission.n_thrust())
        });
        // SplitMix64: every bit pattern alike, so every exponent is drawn.
        let mut state = 0x9E37_79B9_7F4A_7C15_u64;
        let mut draw = || loop {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            let x = f64::from_bits(z ^ (z >> 31));
            if x.is_finite() {
                return x;
            }
        };
        for row in t.states.iter_mut().chain(&mut t.thrust).chain(&mut t.fins) {
            row.iter_mut().for_each(|v| *v = draw());
        }
        // Values of a trajectory's own scale, 17 significant digits.
        for (k, v) in t.x0.iter_mut().enumerate() {
            *v = (draw().abs().fract() - 0.5) * 10f64.powi(k as i32 - 3);
        }
        let floats = |t: &Trajectory| -> Vec<u64> {
            t.states
                .iter()
                .chain(&t.thrust)
                .chain(&t.fins)
                .flatten()
                .chain(&t.x0)
                .map(|v| v.to_bits())
                .collect()
        };
        let back: Trajectory = serde_json::from_str(&serde_json::to_string(&t).unwrap()).unwrap();
        let (sent, got) = (floats(&t), floats(&back));
        let changed = sent.iter().zip(&got).filter(|(a, b)| a != b).count();
        assert_eq!(changed, 0, "{changed} of {} floats changed", sent.len());
    }
}
