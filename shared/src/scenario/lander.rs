//! The 3-DoF point-mass lander scenario: the booster's two-phase structure
//! (a glide steered by a bounded divert acceleration, then powered descent)
//! with a problem small enough to solve exactly.

use super::acceptance::Acceptance;
use super::error::ScenarioError;
use crate::lander::LanderParams;
use crate::model::Phases;
use crate::optim::OptimizerSettings;
use crate::validation::Checker;
// One definition of the boundary conditions and scales, shared with the
// model's parameters.
pub use crate::lander::{LanderInitial, LanderScales, LanderTarget};
use serde::{Deserialize, Serialize};

/// The scenario file: the model's parameters ([`LanderParams`], which owns
/// their validation) under the same names at the top level, with the
/// scenario's own sections. The parameters are repeated here rather than
/// embedded with `#[serde(flatten)]` because serde cannot flatten and deny
/// unknown fields at once, and a misspelt key must stay an error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LanderScenario {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Constant gravitational acceleration, m/s^2 (z up).
    pub gravity_m_s2: [f64; 3],
    pub m_wet_kg: f64,
    pub m_dry_kg: f64,
    pub isp_s: f64,
    /// Thrust magnitude bounds of the powered phase, N.
    pub thrust_min_n: f64,
    pub thrust_max_n: f64,
    /// Bound on the divert acceleration of the glide (first) phase, m/s^2.
    pub divert_accel_max_m_s2: f64,
    /// Largest angle of the position from the vertical on the powered phase, deg.
    pub glideslope_deg: f64,
    /// Largest angle of the thrust from the vertical, deg; none = unbounded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pointing_max_deg: Option<f64>,
    pub initial: LanderInitial,
    #[serde(default)]
    pub target: LanderTarget,
    #[serde(default)]
    pub phases: Phases,
    #[serde(default)]
    pub optimizer: OptimizerSettings,
    #[serde(default)]
    pub acceptance: Acceptance,
    #[serde(default)]
    pub scaling: LanderScales,
    /// CTCS scale of the inter-sample minimum-thrust constraint (0: nodes only).
    #[serde(default = "default_thrust_min_ctcs_scale")]
    pub thrust_min_ctcs_scale: f64,
}

fn default_thrust_min_ctcs_scale() -> f64 {
    crate::lander::CTCS_THRUST_MIN_SCALE
}

impl LanderScenario {
    /// The bundled example, `configs/scenarios/lander-3dof.toml`.
    pub fn example() -> Self {
        match super::Scenario::bundled("lander-3dof") {
            Some(super::Scenario::Lander(l)) => l,
            _ => unreachable!("the bundled lander-3dof scenario is a valid lander scenario"),
        }
    }

    /// Checks every field; all problems at once.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let mut c = Checker::default();
        self.check(&mut c);
        c.finish().map_err(ScenarioError::Invalid)
    }

    /// The model's parameters: the same fields under the same names.
    pub fn params(&self) -> LanderParams {
        LanderParams {
            gravity_m_s2: self.gravity_m_s2,
            m_wet_kg: self.m_wet_kg,
            m_dry_kg: self.m_dry_kg,
            isp_s: self.isp_s,
            thrust_min_n: self.thrust_min_n,
            thrust_max_n: self.thrust_max_n,
            divert_accel_max_m_s2: self.divert_accel_max_m_s2,
            glideslope_deg: self.glideslope_deg,
            pointing_max_deg: self.pointing_max_deg,
            initial: self.initial.clone(),
            target: self.target.clone(),
            phases: self.phases.clone(),
            scaling: self.scaling.clone(),
            thrust_min_ctcs_scale: self.thrust_min_ctcs_scale,
        }
    }

    pub(crate) fn check(&self, c: &mut Checker) {
        if self.name.trim().is_empty() {
            c.fail("name", &self.name, "must not be empty");
        }
        // The model's parameters have the scenario's field names.
        c.embed("", self.params().validate().map_err(|e| e.errors));
        c.embed("optimizer", self.optimizer.validate());
        self.acceptance.check(c);
    }
}
