//! What the transcription and the SCP need from a vehicle model. The booster
//! and the 3-DoF lander implement it; nothing in `optim` knows which it has.
//! Also the phase dilations ([`Phases`]) both models and their scenarios
//! read.

use crate::scalar::Real;
use crate::validation::{Checker, FieldError};
use smallvec::{smallvec, SmallVec};

/// The two phases of every trajectory: unpowered (tau < 1/2) and powered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Phase {
    Aero,
    Powered,
}

/// The two phase dilations tau_a, tau_p (spec section 4): each phase lasts
/// half of its dilation. Both models and their scenarios read this one set.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Phases {
    /// Initial guess of the aerodynamic-phase dilation tau_a, s.
    pub tau_a_guess_s: f64,
    /// Initial guess of the powered-phase dilation tau_p, s.
    pub tau_p_guess_s: f64,
    /// Lower bound of both dilations, s.
    pub tau_min_s: f64,
    /// Upper bound of both dilations, s.
    pub tau_max_s: f64,
    /// Pin both dilations at their guesses instead of optimizing them.
    pub fixed: bool,
    /// Pin only the glide dilation tau_a at its guess; tau_p stays free
    /// within the bounds (a fixed glide and a free-final-time powered
    /// descent). Implied for both by `fixed`.
    pub fixed_glide: bool,
}

impl Default for Phases {
    fn default() -> Self {
        Self {
            tau_a_guess_s: 40.0,
            tau_p_guess_s: 40.0,
            tau_min_s: 2.0,
            tau_max_s: 400.0,
            fixed: false,
            fixed_glide: false,
        }
    }
}

impl Phases {
    /// Bounds of (tau_a, tau_p), s, as the model reports them: a fixed
    /// dilation has equal bounds at its guess.
    pub fn dilation_bounds_s(&self) -> [(f64, f64); 2] {
        let free = (self.tau_min_s, self.tau_max_s);
        let glide = if self.fixed || self.fixed_glide {
            (self.tau_a_guess_s, self.tau_a_guess_s)
        } else {
            free
        };
        let powered = if self.fixed {
            (self.tau_p_guess_s, self.tau_p_guess_s)
        } else {
            free
        };
        [glide, powered]
    }

    /// Checks every field; all problems at once, named by field.
    pub fn validate(&self) -> Result<(), Vec<FieldError>> {
        let mut c = Checker::default();
        let lo_ok = c.positive("tau_min_s", self.tau_min_s);
        let hi_ok = c.finite("tau_max_s", self.tau_max_s);
        // Equal bounds would pin the dilations: that is `fixed`.
        if lo_ok && hi_ok && !c.exceeds("tau_max_s", self.tau_max_s, "tau_min_s", self.tau_min_s) {
            return c.finish();
        }
        // A guess on a bound is a valid start (the SCP clamps its reference
        // into the bounds). A fixed dilation is checked too: pinned outside
        // its own bounds, the file contradicts itself.
        for (k, v) in [
            ("tau_a_guess_s", self.tau_a_guess_s),
            ("tau_p_guess_s", self.tau_p_guess_s),
        ] {
            if c.finite(k, v) && lo_ok && hi_ok && !(v >= self.tau_min_s && v <= self.tau_max_s) {
                c.fail(
                    k,
                    v,
                    &format!(
                        "must lie in [tau_min_s, tau_max_s] = [{}, {}] s",
                        self.tau_min_s, self.tau_max_s
                    ),
                );
            }
        }
        c.finish()
    }
}

/// Sizes of a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    /// Physical state.
    pub nx: usize,
    /// Control.
    pub nu: usize,
    /// CTCS augmented states (one per continuous-time constraint).
    pub nc: usize,
}

/// A variable of one node's (x, u).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Var {
    X(usize),
    U(usize),
}

/// An affine expression in one node's physical (unscaled) variables.
/// Its terms are stored inline up to three (almost every nodal row):
/// verification builds a node's rows at every sample of a flight, and a
/// heap allocation per row was a large part of its time (BENCHMARKS.md,
/// "A cheaper certification").
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Affine {
    pub terms: SmallVec<[(Var, f64); 3]>,
    pub constant: f64,
}

impl Affine {
    pub fn var(v: Var, coeff: f64) -> Self {
        Self {
            terms: smallvec![(v, coeff)],
            constant: 0.0,
        }
    }
    pub fn constant(c: f64) -> Self {
        Self {
            terms: SmallVec::new(),
            constant: c,
        }
    }
    pub fn plus(mut self, v: Var, coeff: f64) -> Self {
        self.terms.push((v, coeff));
        self
    }
    pub fn offset(mut self, c: f64) -> Self {
        self.constant += c;
        self
    }
    /// Value at (x, u).
    pub fn eval(&self, x: &[f64], u: &[f64]) -> f64 {
        self.constant + self.term_values(x, u).sum::<f64>()
    }
    /// |constant| + sum of |coefficient * variable| at (x, u).
    pub fn magnitude(&self, x: &[f64], u: &[f64]) -> f64 {
        self.constant.abs() + self.term_values(x, u).map(f64::abs).sum::<f64>()
    }
    fn term_values<'a>(&'a self, x: &'a [f64], u: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
        self.terms.iter().map(move |(v, c)| {
            c * match v {
                Var::X(i) => x[*i],
                Var::U(i) => u[*i],
            }
        })
    }
}

/// A convex constraint on one node. Its sparsity (the variables named, in
/// order) must not depend on the reference point, because the conic problem's
/// structure is built once; only coefficient values may change.
#[derive(Debug, Clone, PartialEq)]
pub enum NodalConstraint {
    /// expr >= 0
    NonNeg(&'static str, Affine),
    /// || v || <= t
    Soc(&'static str, Affine, Vec<Affine>),
}

impl NodalConstraint {
    pub fn name(&self) -> &'static str {
        match self {
            Self::NonNeg(n, _) | Self::Soc(n, _, _) => n,
        }
    }
    /// Size of the constraint's terms at (x, u) (|constant| plus each
    /// |coefficient * variable|; for a cone, of t and of every component):
    /// the scale a violation is measured against.
    pub fn magnitude(&self, x: &[f64], u: &[f64]) -> f64 {
        match self {
            Self::NonNeg(_, a) => a.magnitude(x, u),
            Self::Soc(_, t, v) => {
                t.magnitude(x, u) + v.iter().map(|a| a.magnitude(x, u)).sum::<f64>()
            }
        }
    }
    /// Violation at (x, u): positive when the constraint is broken.
    pub fn violation(&self, x: &[f64], u: &[f64]) -> f64 {
        match self {
            Self::NonNeg(_, a) => -a.eval(x, u),
            Self::Soc(_, t, v) => {
                let n = v.iter().map(|a| a.eval(x, u).powi(2)).sum::<f64>().sqrt();
                n - t.eval(x, u)
            }
        }
    }
}

/// A vehicle model for two-phase multiple-shooting SCP.
pub trait Model: Sync + Send {
    fn dims(&self) -> Dims;

    /// Physical-time rates: dx/dt and the CTCS integrands (physical time),
    /// for the phase the segment lies in.
    fn rates<S: Real>(&self, x: &[S], u: &[S], phase: Phase, dx: &mut [S], ctcs: &mut [S]);

    /// Typical magnitude of each state and control: the transcription works
    /// in x / scale.
    fn state_scale(&self) -> Vec<f64>;
    fn control_scale(&self) -> Vec<f64>;
    /// Typical magnitude of the dilations tau_a, tau_p, s.
    fn dilation_scale(&self) -> f64;

    /// Whether control `j` is a decision at `node` (of `nodes`); an inactive
    /// control is fixed at zero.
    fn control_active(&self, j: usize, node: usize, nodes: usize) -> bool;

    /// Convex constraints at `node`, possibly linearized about (x_ref, u_ref).
    fn nodal_constraints(
        &self,
        node: usize,
        nodes: usize,
        x_ref: &[f64],
        u_ref: &[f64],
    ) -> Vec<NodalConstraint>;

    /// The nodal constraints at `node` as verification checks them at a
    /// sample (x, u): only their values at (x, u) are read, so a model may
    /// build them without the linearization [`Model::nodal_constraints`]
    /// computes for the subproblem (the booster's fin box, whose gradient
    /// takes a dual-number evaluation per row set; verification checks
    /// 2,000 samples a flight). Their values at (x, u) must be those of
    /// `nodal_constraints(node, nodes, x, u)`.
    fn nodal_constraints_at(
        &self,
        node: usize,
        nodes: usize,
        x: &[f64],
        u: &[f64],
    ) -> Vec<NodalConstraint> {
        self.nodal_constraints(node, nodes, x, u)
    }

    /// Fixed initial state.
    fn initial_state(&self) -> Vec<f64>;
    /// Terminal conditions (state index, value), enforced softly (exact L1).
    fn terminal_conditions(&self) -> Vec<(usize, f64)>;
    /// Index of the mass in the state (fuel = m(0) - m(1)).
    fn mass_index(&self) -> usize;
    /// Indices of the position in the state (the ignition point is r(1/2)).
    fn position_indices(&self) -> [usize; 3];
    /// Indices of the velocity in the state.
    fn velocity_indices(&self) -> [usize; 3];
    /// Bounds on (tau_a, tau_p), s.
    fn dilation_bounds(&self) -> [(f64, f64); 2];
    /// Names of the CTCS constraints, in augmented-state order.
    fn ctcs_names(&self) -> Vec<&'static str>;

    /// Whether the nodal constraint `name` is held between nodes at state
    /// `x` when a flight is re-integrated. Verification samples every nodal
    /// constraint densely; a model exempts one where it is not meaningful
    /// (the booster's glideslope cone at the pad, where the cone's apex makes
    /// a centimetre read as a large relative violation).
    fn nodal_checked_at(&self, _name: &str, _x: &[f64]) -> bool {
        true
    }

    /// Path quantities worth reporting along a flight, each as (name, value,
    /// limit, kind) in physical units: verification samples them densely.
    fn path_values(&self, _x: &[f64], _u: &[f64], _phase: Phase) -> Vec<PathValue> {
        Vec::new()
    }
}

/// Whether a path value must stay below or above its limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Bound {
    Upper,
    Lower,
}

/// One reported path quantity at one instant.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PathValue {
    pub name: &'static str,
    pub unit: &'static str,
    pub value: f64,
    pub limit: f64,
    pub bound: Bound,
}

impl PathValue {
    /// One model's reading of a quantity against its limit.
    pub fn new(
        name: &'static str,
        unit: &'static str,
        value: f64,
        limit: f64,
        bound: Bound,
    ) -> Self {
        Self {
            name,
            unit,
            value,
            limit,
            bound,
        }
    }

    /// Violation as a fraction of the limit (<= 0 when satisfied).
    pub fn relative_violation(&self) -> f64 {
        let excess = match self.bound {
            Bound::Upper => self.value - self.limit,
            Bound::Lower => self.limit - self.value,
        };
        excess / self.limit.abs().max(1e-12)
    }
}

/// The phase of segment `k` of `nodes - 1`.
pub fn segment_phase(k: usize, nodes: usize) -> Phase {
    if 2 * k < nodes - 1 {
        Phase::Aero
    } else {
        Phase::Powered
    }
}

/// Node index of tau = 1/2 (the ignition node).
pub fn ignition_node(nodes: usize) -> usize {
    (nodes - 1) / 2
}
