//! The 3-DoF point-mass lander scenario: the booster's two-phase structure
//! (a glide steered by a bounded divert acceleration, then powered descent)
//! with a problem small enough to solve exactly.

use super::acceptance::Acceptance;
use super::check::Checker;
use super::error::ScenarioError;
use super::optimizer::OptimizerSettings;
use super::phases::Phases;
// One definition of the boundary conditions and scales, shared with the
// model's parameters.
pub use crate::lander::{LanderInitial, LanderScales, LanderTarget};
use serde::{Deserialize, Serialize};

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
        if c.errors.is_empty() {
            Ok(())
        } else {
            Err(ScenarioError::Invalid(c.errors))
        }
    }

    pub(crate) fn check(&self, c: &mut Checker) {
        if self.name.trim().is_empty() {
            c.fail("name", &self.name, "must not be empty");
        }
        c.finite_all("gravity_m_s2", &self.gravity_m_s2);
        let dry_ok = c.positive("m_dry_kg", self.m_dry_kg);
        let wet_ok = c.positive("m_wet_kg", self.m_wet_kg);
        let masses_ok = dry_ok && wet_ok && self.m_wet_kg > self.m_dry_kg;
        if dry_ok && wet_ok && !masses_ok {
            c.fail(
                "m_wet_kg",
                self.m_wet_kg,
                &format!("must exceed m_dry_kg = {}", self.m_dry_kg),
            );
        }
        c.positive("isp_s", self.isp_s);
        let tmin_ok = c.positive("thrust_min_n", self.thrust_min_n);
        let tmax_ok = c.positive("thrust_max_n", self.thrust_max_n);
        if tmin_ok && tmax_ok && self.thrust_min_n >= self.thrust_max_n {
            c.fail(
                "thrust_min_n",
                self.thrust_min_n,
                &format!("must be below thrust_max_n = {}", self.thrust_max_n),
            );
        }
        c.positive("divert_accel_max_m_s2", self.divert_accel_max_m_s2);
        c.open("glideslope_deg", self.glideslope_deg, 0.0, 90.0, " deg");
        if let Some(p) = self.pointing_max_deg {
            c.open_closed("pointing_max_deg", p, 0.0, 180.0, " deg");
        }

        let i = &self.initial;
        if c.finite("initial.mass_kg", i.mass_kg) && masses_ok {
            c.closed(
                "initial.mass_kg",
                i.mass_kg,
                self.m_dry_kg,
                self.m_wet_kg,
                " kg (m_dry_kg to m_wet_kg)",
            );
        }
        if c.finite_all("initial.position_m", &i.position_m) && i.position_m[2] <= 0.0 {
            c.fail(
                "initial.position_m",
                i.position_m,
                "z must be positive: the initial state must be above the ground",
            );
        }
        c.finite_all("initial.velocity_m_s", &i.velocity_m_s);
        c.finite_all("target.position_m", &self.target.position_m);
        c.finite_all("target.velocity_m_s", &self.target.velocity_m_s);

        let s = &self.scaling;
        for (name, x) in [
            ("position_m", s.position_m),
            ("velocity_m_s", s.velocity_m_s),
            ("mass_kg", s.mass_kg),
            ("dilation_s", s.dilation_s),
        ] {
            c.positive(&format!("scaling.{name}"), x);
        }
        self.phases.check(c);
        self.optimizer.check(c);
        self.acceptance.check(c);
    }
}
