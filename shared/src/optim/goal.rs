//! What one optimization asks for: the physical objective of P1, or the
//! reachability problems P2 (a ray) and its support variant.

use serde::{Deserialize, Serialize};

/// What an optimization minimizes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum Objective {
    /// m(0) - m(1).
    MinFuel,
    /// (tau_a + tau_p) / 2.
    MinTime,
    /// fuel_weight * fuel (kg) + time_weight * flight time (s).
    Weighted { fuel_weight: f64, time_weight: f64 },
}

impl Objective {
    /// The same objective times `weight`.
    pub fn weighted_by(self, weight: f64) -> Self {
        let (fuel_weight, time_weight) = match self {
            Objective::MinFuel => (1.0, 0.0),
            Objective::MinTime => (0.0, 1.0),
            Objective::Weighted {
                fuel_weight,
                time_weight,
            } => (fuel_weight, time_weight),
        };
        Objective::Weighted {
            fuel_weight: weight * fuel_weight,
            time_weight: weight * time_weight,
        }
    }
}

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
