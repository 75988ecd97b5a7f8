//! When a reachability subproblem's solution is accepted as a certified
//! ignition point (spec section 5, step 3).

use crate::validation::Checker;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Acceptance {
    /// Largest allowed dynamics defect, in the transcription's scaled units.
    pub max_defect_scaled: f64,
    /// Largest allowed miss of the pad when the optimized controls are
    /// re-integrated from the initial state, m.
    pub landing_tolerance_m: f64,
    /// Relative tolerance of that verification integration.
    pub verify_rtol: f64,
    /// Largest relative violation, (value - limit) / |limit|, of a path
    /// constraint anywhere along the re-integrated flight. The SCP meets
    /// its path constraints to the reachability tolerance, not exactly:
    /// see BENCHMARKS.md ("Path constraints of accepted points") for the
    /// violations accepted points show.
    pub max_path_violation: f64,
}

impl Default for Acceptance {
    fn default() -> Self {
        Self {
            max_defect_scaled: 1e-3,
            landing_tolerance_m: 20.0,
            verify_rtol: 1e-9,
            max_path_violation: 0.05,
        }
    }
}

impl Acceptance {
    pub(crate) fn check(&self, c: &mut Checker) {
        c.positive("acceptance.max_defect_scaled", self.max_defect_scaled);
        c.positive("acceptance.landing_tolerance_m", self.landing_tolerance_m);
        c.open("acceptance.verify_rtol", self.verify_rtol, 0.0, 1.0, "");
        c.open(
            "acceptance.max_path_violation",
            self.max_path_violation,
            0.0,
            1.0,
            "",
        );
    }
}
