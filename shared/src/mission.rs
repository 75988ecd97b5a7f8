//! A scenario turned into a model ready to optimize: the one place that knows
//! which vehicle models exist. `with_model!` runs generic code on whichever
//! model the scenario built.

use crate::booster::Booster;
use crate::lander::Lander;
use crate::model::Model;
use crate::optim::{OptimizerSettings, ScpSettings};
use crate::scenario::{Acceptance, LanderScenario, Scenario, ScenarioError};
use crate::trajectory::{CertificateShape, TrajectoryShape};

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

    /// The shape of this model's trajectory files.
    pub fn trajectory_shape(&self) -> TrajectoryShape {
        let d = with_model!(&self.vehicle, m => m.dims());
        TrajectoryShape {
            nx: d.nx,
            n_thrust: self.n_thrust(),
            n_fins: d.nu - self.n_thrust(),
        }
    }

    /// The shape of this scenario's certificates (and warm starts).
    pub fn certificate_shape(&self) -> CertificateShape {
        CertificateShape {
            trajectory: self.trajectory_shape(),
            nodes: self.settings.nodes,
        }
    }
}

/// Builds the lander model from its scenario section.
pub fn lander_model(s: &LanderScenario) -> Result<Lander, ScenarioError> {
    Lander::new(s.params()).map_err(|e| ScenarioError::Invalid(e.errors))
}
