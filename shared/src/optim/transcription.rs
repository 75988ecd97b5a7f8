//! Decision-variable layout of the convex subproblem and the iterate it
//! linearizes about. Everything inside the subproblem is scaled: a physical
//! value is `scale * hat`.

use crate::model::{ignition_node, Dims, Model};
use crate::wire::Objective;

/// What one optimization asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Goal {
    /// P1 with this objective.
    Objective(Objective),
    /// P2: maximize mu with r(1/2) = origin + mu direction (soft).
    Ray {
        origin: [f64; 3],
        direction: [f64; 3],
    },
    /// Maximize direction . r(1/2).
    Support { direction: [f64; 3] },
}

/// A trajectory on the node grid in physical units.
#[derive(Debug, Clone, PartialEq)]
pub struct Iterate {
    pub x: Vec<Vec<f64>>,
    pub u: Vec<Vec<f64>>,
    /// (tau_a, tau_p), s.
    pub dilation: [f64; 2],
}

impl Iterate {
    pub fn nodes(&self) -> usize {
        self.x.len()
    }
    pub fn ignition_point<M: Model>(&self, model: &M) -> [f64; 3] {
        let k = ignition_node(self.nodes());
        model.position_indices().map(|i| self.x[k][i])
    }
    pub fn is_finite(&self) -> bool {
        self.x
            .iter()
            .chain(self.u.iter())
            .all(|r| r.iter().all(|v| v.is_finite()))
            && self.dilation.iter().all(|v| v.is_finite())
    }
}

/// Column indices of the subproblem's variables.
#[derive(Debug, Clone)]
pub struct Layout {
    pub dims: Dims,
    pub nodes: usize,
    pub x_scale: Vec<f64>,
    pub u_scale: Vec<f64>,
    pub dilation_scale: f64,
    /// Number of terminal conditions.
    pub n_terminal: usize,
    /// P2 has a 3-component point slack.
    pub has_point_slack: bool,
}

impl Layout {
    pub fn new<M: Model>(model: &M, nodes: usize, goal: &Goal) -> Self {
        Self {
            dims: model.dims(),
            nodes,
            x_scale: model.state_scale(),
            u_scale: model.control_scale(),
            dilation_scale: model.dilation_scale(),
            n_terminal: model.terminal_conditions().len(),
            has_point_slack: matches!(goal, Goal::Ray { .. }),
        }
    }
    pub fn segments(&self) -> usize {
        self.nodes - 1
    }
    fn node_width(&self) -> usize {
        self.dims.nx + self.dims.nu
    }
    pub fn x(&self, k: usize, i: usize) -> usize {
        k * self.node_width() + i
    }
    pub fn u(&self, k: usize, j: usize) -> usize {
        k * self.node_width() + self.dims.nx + j
    }
    pub fn dilation(&self, p: usize) -> usize {
        self.nodes * self.node_width() + p
    }
    /// Number of trajectory variables (x, u, dilations): the trust region's.
    pub fn n_trajectory(&self) -> usize {
        self.nodes * self.node_width() + 2
    }
    pub fn defect_slack(&self, k: usize, i: usize) -> usize {
        self.n_trajectory() + k * self.dims.nx + i
    }
    pub fn ctcs_end(&self, k: usize, j: usize) -> usize {
        self.n_trajectory() + self.segments() * self.dims.nx + k * self.dims.nc + j
    }
    pub fn terminal_slack(&self, i: usize) -> usize {
        self.n_trajectory() + self.segments() * (self.dims.nx + self.dims.nc) + i
    }
    pub fn point_slack(&self, i: usize) -> usize {
        self.terminal_slack(self.n_terminal) + i
    }
    pub fn n_vars(&self) -> usize {
        self.terminal_slack(self.n_terminal) + if self.has_point_slack { 3 } else { 0 }
    }

    /// Scaled trajectory vector of an iterate.
    pub fn pack(&self, it: &Iterate) -> Vec<f64> {
        let mut z = vec![0.0; self.n_trajectory()];
        for k in 0..self.nodes {
            for i in 0..self.dims.nx {
                z[self.x(k, i)] = it.x[k][i] / self.x_scale[i];
            }
            for j in 0..self.dims.nu {
                z[self.u(k, j)] = it.u[k][j] / self.u_scale[j];
            }
        }
        for p in 0..2 {
            z[self.dilation(p)] = it.dilation[p] / self.dilation_scale;
        }
        z
    }

    /// Iterate from a scaled solution vector.
    pub fn unpack(&self, z: &[f64]) -> Iterate {
        let x = (0..self.nodes)
            .map(|k| {
                (0..self.dims.nx)
                    .map(|i| z[self.x(k, i)] * self.x_scale[i])
                    .collect()
            })
            .collect();
        let u = (0..self.nodes)
            .map(|k| {
                (0..self.dims.nu)
                    .map(|j| z[self.u(k, j)] * self.u_scale[j])
                    .collect()
            })
            .collect();
        Iterate {
            x,
            u,
            dilation: [0, 1].map(|p| z[self.dilation(p)] * self.dilation_scale),
        }
    }
}
