//! What a lander scenario fixes: vehicle, limits, boundary conditions, phase
//! durations and transcription scales, with their validation.

use serde::{Deserialize, Serialize};

/// Initial state of the lander (the aero phase starts here).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LanderInitial {
    pub mass_kg: f64,
    pub position_m: [f64; 3],
    pub velocity_m_s: [f64; 3],
}

/// Landing target (the final mass is free); the pad at rest by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LanderTarget {
    pub position_m: [f64; 3],
    pub velocity_m_s: [f64; 3],
}

/// Nondimensionalization of the transcription. The control scales follow from
/// the limits (divert acceleration bound, maximum thrust).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LanderScales {
    pub position_m: f64,
    pub velocity_m_s: f64,
    pub mass_kg: f64,
    pub dilation_s: f64,
}

impl Default for LanderScales {
    fn default() -> Self {
        Self {
            position_m: 1000.0,
            velocity_m_s: 100.0,
            mass_kg: 1000.0,
            dilation_s: 10.0,
        }
    }
}

/// Everything the lander's equations and constraints read.
///
/// `glideslope_deg` is the largest angle of the position (relative to the
/// target) from the vertical on the powered phase, `|r_xy| <= tan(gs) r_z`;
/// `pointing_max_deg` is the largest angle of the thrust from the vertical.
/// `tau_a_s`, `tau_p_s` are the dilations (each phase lasts half of its
/// dilation); they are pinned when `fixed_dilations`, otherwise they are the
/// initial guess and `[tau_min_s, tau_max_s]` bounds both.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LanderParams {
    pub gravity_m_s2: [f64; 3],
    pub m_wet_kg: f64,
    pub m_dry_kg: f64,
    pub isp_s: f64,
    pub thrust_min_n: f64,
    pub thrust_max_n: f64,
    pub divert_accel_max_m_s2: f64,
    pub glideslope_deg: f64,
    #[serde(default)]
    pub pointing_max_deg: Option<f64>,
    pub initial: LanderInitial,
    pub target: LanderTarget,
    pub tau_a_s: f64,
    pub tau_p_s: f64,
    pub fixed_dilations: bool,
    pub tau_min_s: f64,
    pub tau_max_s: f64,
    pub scales: LanderScales,
    /// CTCS scale of the inter-sample minimum-thrust constraint; 0 enforces
    /// the floor at the nodes only (the lossless-convexification problem).
    #[serde(default = "default_ctcs_scale")]
    pub thrust_min_ctcs_scale: f64,
}

fn default_ctcs_scale() -> f64 {
    super::CTCS_THRUST_MIN_SCALE
}

/// A lander parameter that cannot describe a physical, solvable problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("lander parameter `{field}` = {value}: {reason}")]
pub struct LanderParamsError {
    pub field: &'static str,
    pub value: String,
    pub reason: &'static str,
}

fn bad(
    field: &'static str,
    value: impl std::fmt::Debug,
    reason: &'static str,
) -> LanderParamsError {
    LanderParamsError {
        field,
        value: format!("{value:?}"),
        reason,
    }
}

fn finite3(field: &'static str, v: [f64; 3]) -> Result<(), LanderParamsError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(bad(field, v, "every component must be finite"))
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), LanderParamsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(field, v, "must be finite and positive"))
    }
}

impl LanderParams {
    /// A small Mars-lander-like problem (Earth gravity, 2 t wet) that is
    /// feasible with margin at tau_a = tau_p = 40 s from 1.5 km up; the
    /// minimum thrust is below and the maximum above the wet weight.
    pub fn example() -> Self {
        Self {
            gravity_m_s2: [0.0, 0.0, -9.81],
            m_wet_kg: 2000.0,
            m_dry_kg: 1500.0,
            isp_s: 225.0,
            thrust_min_n: 8_000.0,
            thrust_max_n: 36_000.0,
            divert_accel_max_m_s2: 12.0,
            glideslope_deg: 70.0,
            pointing_max_deg: None,
            initial: LanderInitial {
                mass_kg: 2000.0,
                position_m: [400.0, -300.0, 1500.0],
                velocity_m_s: [-10.0, 20.0, -60.0],
            },
            target: LanderTarget {
                position_m: [0.0; 3],
                velocity_m_s: [0.0; 3],
            },
            tau_a_s: 40.0,
            tau_p_s: 40.0,
            fixed_dilations: true,
            tau_min_s: 10.0,
            tau_max_s: 120.0,
            scales: LanderScales {
                position_m: 1000.0,
                velocity_m_s: 100.0,
                mass_kg: 1000.0,
                dilation_s: 10.0,
            },
            thrust_min_ctcs_scale: super::CTCS_THRUST_MIN_SCALE,
        }
    }

    /// Checks every field; the first bad one is reported.
    pub fn validate(&self) -> Result<(), LanderParamsError> {
        finite3("gravity_m_s2", self.gravity_m_s2)?;
        positive("m_dry_kg", self.m_dry_kg)?;
        if !(self.m_wet_kg.is_finite() && self.m_wet_kg > self.m_dry_kg) {
            return Err(bad(
                "m_wet_kg",
                self.m_wet_kg,
                "must be finite and above m_dry_kg",
            ));
        }
        let m0 = self.initial.mass_kg;
        if !(m0.is_finite() && m0 > self.m_dry_kg && m0 <= self.m_wet_kg) {
            return Err(bad(
                "initial.mass_kg",
                m0,
                "must lie in (m_dry_kg, m_wet_kg]",
            ));
        }
        positive("isp_s", self.isp_s)?;
        positive("thrust_max_n", self.thrust_max_n)?;
        if !(self.thrust_min_n.is_finite()
            && self.thrust_min_n >= 0.0
            && self.thrust_min_n < self.thrust_max_n)
        {
            return Err(bad(
                "thrust_min_n",
                self.thrust_min_n,
                "must lie in [0, thrust_max_n)",
            ));
        }
        positive("divert_accel_max_m_s2", self.divert_accel_max_m_s2)?;
        if !(self.thrust_min_ctcs_scale.is_finite() && self.thrust_min_ctcs_scale >= 0.0) {
            return Err(bad(
                "thrust_min_ctcs_scale",
                self.thrust_min_ctcs_scale,
                "must be finite and non-negative",
            ));
        }
        if !(self.glideslope_deg > 0.0 && self.glideslope_deg < 90.0) {
            return Err(bad(
                "glideslope_deg",
                self.glideslope_deg,
                "must lie in (0, 90) degrees from the vertical",
            ));
        }
        if let Some(p) = self.pointing_max_deg {
            // Beyond 90 degrees the pointing set is not a second-order cone.
            if !(p > 0.0 && p < 90.0) {
                return Err(bad(
                    "pointing_max_deg",
                    p,
                    "must lie in (0, 90) degrees from the vertical",
                ));
            }
        }
        finite3("initial.position_m", self.initial.position_m)?;
        finite3("initial.velocity_m_s", self.initial.velocity_m_s)?;
        finite3("target.position_m", self.target.position_m)?;
        finite3("target.velocity_m_s", self.target.velocity_m_s)?;
        positive("tau_a_s", self.tau_a_s)?;
        positive("tau_p_s", self.tau_p_s)?;
        if !self.fixed_dilations {
            positive("tau_min_s", self.tau_min_s)?;
            if !(self.tau_max_s.is_finite() && self.tau_max_s >= self.tau_min_s) {
                return Err(bad(
                    "tau_max_s",
                    self.tau_max_s,
                    "must be finite and >= tau_min_s",
                ));
            }
            for (field, v) in [("tau_a_s", self.tau_a_s), ("tau_p_s", self.tau_p_s)] {
                if v < self.tau_min_s || v > self.tau_max_s {
                    return Err(bad(
                        field,
                        v,
                        "initial guess must lie in [tau_min_s, tau_max_s]",
                    ));
                }
            }
        }
        positive("scales.position_m", self.scales.position_m)?;
        positive("scales.velocity_m_s", self.scales.velocity_m_s)?;
        positive("scales.mass_kg", self.scales.mass_kg)?;
        positive("scales.dilation_s", self.scales.dilation_s)?;
        Ok(())
    }

    /// Mass flow per newton of thrust, 1 / (g0 Isp).
    pub fn mass_flow_per_newton(&self) -> f64 {
        1.0 / (crate::env::G0 * self.isp_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn example_is_valid_and_weight_between_thrust_bounds() {
        let p = LanderParams::example();
        p.validate().unwrap();
        let weight = p.m_wet_kg * 9.81;
        assert!(p.thrust_min_n < weight && weight < p.thrust_max_n);
    }

    #[test]
    fn bad_fields_are_named() {
        let mut p = LanderParams::example();
        p.thrust_min_n = 4.0e4;
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "thrust_min_n");
        assert!(e.to_string().contains("40000"));

        let mut p = LanderParams::example();
        p.initial.mass_kg = 1400.0;
        assert_eq!(p.validate().unwrap_err().field, "initial.mass_kg");

        let mut p = LanderParams::example();
        p.pointing_max_deg = Some(95.0);
        assert_eq!(p.validate().unwrap_err().field, "pointing_max_deg");

        let mut p = LanderParams::example();
        p.fixed_dilations = false;
        p.tau_a_s = 500.0;
        assert_eq!(p.validate().unwrap_err().field, "tau_a_s");

        let mut p = LanderParams::example();
        p.gravity_m_s2[1] = f64::NAN;
        assert_eq!(p.validate().unwrap_err().field, "gravity_m_s2");
    }

    #[test]
    fn toml_round_trip_and_unknown_fields_rejected() {
        let p = LanderParams::example();
        let s = toml::to_string(&p).unwrap();
        let back: LanderParams = toml::from_str(&s).unwrap();
        assert_eq!(back, p);
        let broken = s.replace("isp_s", "isp_seconds");
        assert!(toml::from_str::<LanderParams>(&broken).is_err());
    }
}
