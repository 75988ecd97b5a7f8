//! A certificate's flight as charts want it: the controls re-integrated
//! from the scenario's initial state (as [`crate::verify`] does), sampled
//! a few times per segment, with the path quantities the model reports
//! ([`Model::path_values`]) against their limits at every sample.

use crate::mission::Mission;
use crate::model::{Bound, Model, Phase};
use crate::optim::solution::trajectory_to_iterate;
use crate::protocol::{FlightProfile, ProfileChannel};
use crate::trajectory::Trajectory;
use crate::verify::{tolerance, verify, VerifyError};
use crate::with_model;

/// Samples per segment: smooth charts at a few hundred points, a small
/// fraction of a full verification's cost.
const SAMPLES_PER_SEGMENT: usize = 6;

/// Why a certificate cannot be flown.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// It is not a trajectory of this mission's model.
    #[error("the certificate does not fit the scenario: {0}")]
    Unfit(#[from] crate::trajectory::TrajectoryError),
    #[error(transparent)]
    Verify(#[from] VerifyError),
}

/// Flies `trajectory` with `mission`'s model.
pub fn flight_profile(
    mission: &Mission,
    trajectory: &Trajectory,
) -> Result<FlightProfile, ProfileError> {
    trajectory.validate(&mission.trajectory_shape())?;
    let iterate = trajectory_to_iterate(trajectory);
    Ok(with_model!(&mission.vehicle, m => profile_of(m, mission, &iterate))?)
}

fn profile_of<M: Model>(
    model: &M,
    mission: &Mission,
    iterate: &crate::optim::transcription::Iterate,
) -> Result<FlightProfile, VerifyError> {
    let tol = tolerance(mission.acceptance.verify_rtol);
    let (verification, samples) = verify(model, iterate, SAMPLES_PER_SEGMENT, tol)?;
    let pos = model.position_indices();
    let vel = model.velocity_indices();
    let mut channels: Vec<ProfileChannel> = Vec::new();
    for (k, s) in samples.iter().enumerate() {
        for v in model.path_values(&s.x, &s.u, s.phase) {
            let at = match channels.iter().position(|c| c.name == v.name) {
                Some(i) => i,
                None => {
                    channels.push(ProfileChannel {
                        name: v.name.to_string(),
                        unit: v.unit.to_string(),
                        limit: v.limit,
                        bound: match v.bound {
                            Bound::Upper => "upper",
                            Bound::Lower => "lower",
                        }
                        .to_string(),
                        values: vec![None; samples.len()],
                    });
                    channels.len() - 1
                }
            };
            channels[at].values[k] = v.value.is_finite().then_some(v.value);
        }
    }
    Ok(FlightProfile {
        model: mission.scenario.model().to_string(),
        t: samples.iter().map(|s| s.t).collect(),
        phase: samples
            .iter()
            .map(|s| match s.phase {
                Phase::Aero => "aero",
                Phase::Powered => "powered",
            })
            .map(str::to_string)
            .collect(),
        position: samples.iter().map(|s| pos.map(|i| s.x[i])).collect(),
        speed: samples
            .iter()
            .map(|s| vel.iter().map(|&i| s.x[i] * s.x[i]).sum::<f64>().sqrt())
            .collect(),
        channels,
        landing_miss_m: verification.landing_miss_m,
    })
}
