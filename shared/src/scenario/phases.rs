//! The two phase dilations tau_a, tau_p (spec section 4): each phase lasts
//! half of its dilation.

use super::check::Checker;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
}

impl Default for Phases {
    fn default() -> Self {
        Self {
            tau_a_guess_s: 40.0,
            tau_p_guess_s: 40.0,
            tau_min_s: 2.0,
            tau_max_s: 400.0,
            fixed: false,
        }
    }
}

impl Phases {
    /// Bounds of (tau_a, tau_p), s, as the model reports them: a fixed
    /// dilation has equal bounds at its guess.
    pub fn dilation_bounds_s(&self) -> [(f64, f64); 2] {
        if self.fixed {
            [
                (self.tau_a_guess_s, self.tau_a_guess_s),
                (self.tau_p_guess_s, self.tau_p_guess_s),
            ]
        } else {
            [(self.tau_min_s, self.tau_max_s); 2]
        }
    }

    pub(crate) fn check(&self, c: &mut Checker) {
        let lo_ok = c.positive("phases.tau_min_s", self.tau_min_s);
        let hi_ok = c.finite("phases.tau_max_s", self.tau_max_s);
        if lo_ok && hi_ok && self.tau_max_s <= self.tau_min_s {
            c.fail(
                "phases.tau_max_s",
                self.tau_max_s,
                &format!("must exceed tau_min_s = {}", self.tau_min_s),
            );
            return;
        }
        for (k, v) in [
            ("tau_a_guess_s", self.tau_a_guess_s),
            ("tau_p_guess_s", self.tau_p_guess_s),
        ] {
            let field = format!("phases.{k}");
            if c.finite(&field, v) && lo_ok && hi_ok && !(v > self.tau_min_s && v < self.tau_max_s)
            {
                c.fail(
                    &field,
                    v,
                    &format!(
                        "must lie strictly between tau_min_s = {} and tau_max_s = {} s",
                        self.tau_min_s, self.tau_max_s
                    ),
                );
            }
        }
    }
}
