//! A scenario turned into a model ready to optimize: the one place that knows
//! which vehicle models exist. `with_model!` runs generic code on whichever
//! model the scenario built.

use crate::booster::Booster;
use crate::lander::{Lander, LanderParams};
use crate::optim::ScpSettings;
use crate::scenario::{Acceptance, OptimizerSettings, Scenario, ScenarioError};
use crate::scenario::{FieldError, LanderScenario};

/// The vehicle model of a scenario.
#[derive(Debug, Clone)]
pub enum Vehicle {
    Booster(Box<Booster>),
    Lander(Box<Lander>),
}

/// Runs `$body` with `$m` bound to the concrete model.
#[macro_export]
macro_rules! with_model {
    ($vehicle:expr, $m:ident => $body:expr) => {
        match $vehicle {
            $crate::mission::Vehicle::Booster($m) => {
                let $m: &$crate::booster::Booster = &**$m;
                $body
            }
            $crate::mission::Vehicle::Lander($m) => {
                let $m: &$crate::lander::Lander = &**$m;
                $body
            }
        }
    };
}

/// Scenario, model and settings.
#[derive(Debug, Clone)]
pub struct Mission {
    pub scenario: Scenario,
    pub vehicle: Vehicle,
    pub settings: ScpSettings,
    /// The scenario's optimizer section (reachability tolerances included).
    pub optimizer: OptimizerSettings,
    pub acceptance: Acceptance,
    /// Initial dilation guesses, s.
    pub dilation_guess: [f64; 2],
}

impl Mission {
    pub fn new(scenario: &Scenario) -> Result<Self, ScenarioError> {
        scenario.validate()?;
        let vehicle = match scenario {
            Scenario::Booster(b) => Vehicle::Booster(Box::new(b.build()?)),
            Scenario::Lander(l) => Vehicle::Lander(Box::new(lander_model(l)?)),
        };
        let ph = scenario.phases();
        Ok(Self {
            scenario: scenario.clone(),
            vehicle,
            settings: scenario.optimizer().clone(),
            optimizer: scenario.optimizer().clone(),
            acceptance: scenario.acceptance().clone(),
            dilation_guess: [ph.tau_a_guess_s, ph.tau_p_guess_s],
        })
    }

    /// How many leading controls the trajectory file calls `thrust`.
    pub fn n_thrust(&self) -> usize {
        match self.vehicle {
            Vehicle::Booster(_) => 3,
            Vehicle::Lander(_) => 6,
        }
    }
}

/// Builds the lander model from its scenario section.
pub fn lander_model(s: &LanderScenario) -> Result<Lander, ScenarioError> {
    let params = LanderParams {
        gravity_m_s2: s.gravity_m_s2,
        m_wet_kg: s.m_wet_kg,
        m_dry_kg: s.m_dry_kg,
        isp_s: s.isp_s,
        thrust_min_n: s.thrust_min_n,
        thrust_max_n: s.thrust_max_n,
        divert_accel_max_m_s2: s.divert_accel_max_m_s2,
        glideslope_deg: s.glideslope_deg,
        pointing_max_deg: s.pointing_max_deg,
        initial: s.initial.clone(),
        target: s.target.clone(),
        tau_a_s: s.phases.tau_a_guess_s,
        tau_p_s: s.phases.tau_p_guess_s,
        fixed_dilations: s.phases.fixed,
        tau_min_s: s.phases.tau_min_s,
        tau_max_s: s.phases.tau_max_s,
        scales: s.scaling.clone(),
        thrust_min_ctcs_scale: s.thrust_min_ctcs_scale,
    };
    Lander::new(params).map_err(|e| {
        ScenarioError::Invalid(vec![FieldError {
            field: e.field.to_string(),
            value: e.value.clone(),
            reason: e.reason.to_string(),
        }])
    })
}
