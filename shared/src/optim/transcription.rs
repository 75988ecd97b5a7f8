//! Decision-variable layout of the convex subproblem and the iterate it
//! linearizes about. Everything inside the subproblem is scaled: a physical
//! value is `scale * hat`.

use super::goal::Goal;
use super::settings::OptimizerSettings;
use crate::model::{ignition_node, Dims, Model};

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

/// Column indices of the subproblem's variables: per node the scaled state
/// and control, the two scaled dilations, then (not in the trust region) the
/// split virtual controls nu = nu+ - nu- of every dynamics defect component
/// (absent from the zero-virtual-control form, see
/// [`Layout::without_virtual_controls`]), the linearized CTCS end values,
/// the split terminal slacks (soft terminal conditions only) and the split
/// off-ray slacks (ray goal only).
#[derive(Debug, Clone)]
pub struct Layout {
    pub dims: Dims,
    pub nodes: usize,
    pub x_scale: Vec<f64>,
    pub u_scale: Vec<f64>,
    pub dilation_scale: f64,
    /// Number of terminal conditions.
    pub n_terminal: usize,
    /// Terminal conditions are an L1 penalty (slack variables) rather than
    /// exact rows.
    pub soft_terminal: bool,
    /// P2 has a 3-component point slack.
    pub has_point_slack: bool,
    /// The dynamics rows carry virtual controls (the penalized form).
    pub has_virtual_controls: bool,
    /// Units of the penalty slacks.
    pub slack_units: SlackUnits,
}

/// Every penalty slack (virtual control, CTCS end value, terminal and
/// off-ray slack) is stored in units of its price: the column holds
/// `price * slack`, its cost coefficient is 1 and its coefficients in the
/// rows are divided by the price. It is the same problem; Clarabel's
/// equilibration (bounded to a factor 1e4) left the prices of 1000 and 100
/// on 1,120 columns out of range, and a booster min-fuel solve needed about
/// 40 interior-point iterations per subproblem instead of about 20 (1,979
/// over 44 subproblems against 1,010 over 45).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlackUnits {
    pub defect: f64,
    pub ctcs: f64,
    pub terminal: f64,
    pub point: f64,
}

impl SlackUnits {
    fn new(s: &OptimizerSettings) -> Self {
        // A free slack (price 0) keeps its own unit.
        let unit = |price: f64| if price > 0.0 { price } else { 1.0 };
        Self {
            defect: unit(s.w_defect),
            ctcs: unit(s.w_ctcs),
            terminal: unit(s.w_terminal),
            point: unit(s.w_point),
        }
    }
}

impl Layout {
    pub fn new<M: Model>(
        model: &M,
        nodes: usize,
        goal: &Goal,
        settings: &OptimizerSettings,
    ) -> Self {
        Self {
            dims: model.dims(),
            nodes,
            x_scale: model.state_scale(),
            u_scale: model.control_scale(),
            dilation_scale: model.dilation_scale(),
            n_terminal: model.terminal_conditions().len(),
            soft_terminal: settings.soft_terminal,
            has_point_slack: matches!(goal, Goal::Ray { .. }),
            has_virtual_controls: true,
            slack_units: SlackUnits::new(settings),
        }
    }
    /// The same columns without the virtual controls: the subproblem with
    /// exact linearized dynamics.
    pub fn without_virtual_controls(&self) -> Self {
        Self {
            has_virtual_controls: false,
            ..self.clone()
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
    /// (nu+, nu-) of defect component `i` of segment `k`.
    pub fn virtual_control(&self, k: usize, i: usize) -> (usize, usize) {
        debug_assert!(self.has_virtual_controls);
        let c = self.n_trajectory() + 2 * (k * self.dims.nx + i);
        (c, c + 1)
    }
    fn n_virtual_controls(&self) -> usize {
        if self.has_virtual_controls {
            2 * self.segments() * self.dims.nx
        } else {
            0
        }
    }
    pub fn ctcs_end(&self, k: usize, j: usize) -> usize {
        self.n_trajectory() + self.n_virtual_controls() + k * self.dims.nc + j
    }
    fn after_ctcs(&self) -> usize {
        self.n_trajectory() + self.n_virtual_controls() + self.segments() * self.dims.nc
    }
    /// (t+, t-) of terminal condition `i`; only with `soft_terminal`.
    pub fn terminal_slack(&self, i: usize) -> (usize, usize) {
        debug_assert!(self.soft_terminal);
        let c = self.after_ctcs() + 2 * i;
        (c, c + 1)
    }
    fn after_terminal(&self) -> usize {
        self.after_ctcs()
            + if self.soft_terminal {
                2 * self.n_terminal
            } else {
                0
            }
    }
    /// (p+, p-) of off-ray component `a`; only for the ray goal.
    pub fn point_slack(&self, a: usize) -> (usize, usize) {
        debug_assert!(self.has_point_slack);
        let c = self.after_terminal() + 2 * a;
        (c, c + 1)
    }
    pub fn n_vars(&self) -> usize {
        self.after_terminal() + if self.has_point_slack { 6 } else { 0 }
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
