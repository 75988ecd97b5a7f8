//! What a lander scenario fixes: vehicle, limits, boundary conditions, phase
//! durations and transcription scales, with their validation.

use crate::model::Phases;
use crate::validation::{describe, Checker, FieldError};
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
/// The dilations are pinned at their guesses when `phases.fixed`; otherwise
/// the guesses start the optimization and `[tau_min_s, tau_max_s]` bounds
/// both.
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
    pub phases: Phases,
    pub scaling: LanderScales,
    /// CTCS scale of the inter-sample minimum-thrust constraint; 0 enforces
    /// the floor at the nodes only (the lossless-convexification problem).
    #[serde(default = "default_ctcs_scale")]
    pub thrust_min_ctcs_scale: f64,
}

fn default_ctcs_scale() -> f64 {
    super::CTCS_THRUST_MIN_SCALE
}

/// The lander parameters that cannot describe a physical, solvable
/// problem, every one of them.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid lander parameters: {}", describe(.errors))]
pub struct LanderParamsError {
    pub errors: Vec<FieldError>,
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
            phases: Phases {
                tau_a_guess_s: 40.0,
                tau_p_guess_s: 40.0,
                tau_min_s: 10.0,
                tau_max_s: 120.0,
                fixed: true,
                fixed_glide: false,
            },
            scaling: LanderScales {
                position_m: 1000.0,
                velocity_m_s: 100.0,
                mass_kg: 1000.0,
                dilation_s: 10.0,
            },
            thrust_min_ctcs_scale: super::CTCS_THRUST_MIN_SCALE,
        }
    }

    /// Checks every field; all problems at once, named by field (the lander
    /// scenario's keys).
    pub fn validate(&self) -> Result<(), LanderParamsError> {
        let mut c = Checker::default();
        c.finite_all("gravity_m_s2", &self.gravity_m_s2);
        let dry_ok = c.positive("m_dry_kg", self.m_dry_kg);
        let wet_ok = c.positive("m_wet_kg", self.m_wet_kg);
        let masses_ok =
            dry_ok && wet_ok && c.exceeds("m_wet_kg", self.m_wet_kg, "m_dry_kg", self.m_dry_kg);
        c.positive("isp_s", self.isp_s);
        // A zero floor is an engine that may shut down: the CTCS integrand
        // vanishes and the exact reference drops its floor constraint.
        let tmin_ok = c.non_negative("thrust_min_n", self.thrust_min_n);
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
            // The model states |T| cos(theta) <= T_z as the second-order cone
            // |T| <= T_z / cos(theta): beyond 90 deg the set is not convex,
            // and at 90 deg (the half-space T_z >= 0) the cone's factor
            // 1 / cos(theta) is unbounded.
            c.open("pointing_max_deg", p, 0.0, 90.0, " deg");
        }

        let i = &self.initial;
        // With no propellant left the powered descent cannot fly.
        if c.finite("initial.mass_kg", i.mass_kg)
            && masses_ok
            && !(i.mass_kg > self.m_dry_kg && i.mass_kg <= self.m_wet_kg)
        {
            c.fail(
                "initial.mass_kg",
                i.mass_kg,
                &format!(
                    "must lie in (m_dry_kg, m_wet_kg] = ({}, {}] kg",
                    self.m_dry_kg, self.m_wet_kg
                ),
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
        c.embed("phases", self.phases.validate());
        c.non_negative("thrust_min_ctcs_scale", self.thrust_min_ctcs_scale);
        c.finish().map_err(|errors| LanderParamsError { errors })
    }

    /// Mass flow per newton of thrust, 1 / (g0 Isp).
    pub fn mass_flow_per_newton(&self) -> f64 {
        1.0 / (crate::env::G0 * self.isp_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bad_fields(p: &LanderParams) -> Vec<String> {
        p.validate()
            .unwrap_err()
            .errors
            .into_iter()
            .map(|e| e.field)
            .collect()
    }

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
        assert_eq!(e.errors.len(), 1);
        assert_eq!(e.errors[0].field, "thrust_min_n");
        assert!(e.to_string().contains("40000"));

        let mut p = LanderParams::example();
        p.initial.mass_kg = 1400.0;
        assert_eq!(bad_fields(&p), ["initial.mass_kg"]);

        let mut p = LanderParams::example();
        p.initial.mass_kg = p.m_dry_kg;
        assert_eq!(bad_fields(&p), ["initial.mass_kg"]);

        for theta in [90.0, 95.0] {
            let mut p = LanderParams::example();
            p.pointing_max_deg = Some(theta);
            assert_eq!(bad_fields(&p), ["pointing_max_deg"]);
        }

        let mut p = LanderParams::example();
        p.phases.fixed = false;
        p.phases.tau_a_guess_s = 500.0;
        assert_eq!(bad_fields(&p), ["phases.tau_a_guess_s"]);

        let mut p = LanderParams::example();
        p.thrust_min_n = 0.0;
        p.validate().unwrap();

        // Every bad field at once.
        let mut p = LanderParams::example();
        p.gravity_m_s2[1] = f64::NAN;
        p.thrust_min_ctcs_scale = -1.0;
        p.scaling.mass_kg = 0.0;
        assert_eq!(
            bad_fields(&p),
            ["gravity_m_s2", "scaling.mass_kg", "thrust_min_ctcs_scale"]
        );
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
