//! Booster parameters: mass properties, propulsion, geometry and limits.

use serde::{Deserialize, Serialize};

/// The vehicle of the paper's Table (vehicle parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vehicle {
    /// Dry mass, kg.
    pub m_dry_kg: f64,
    /// Wet (full) mass, kg.
    pub m_wet_kg: f64,
    /// Principal inertia when dry, kg m^2 (body x, y, z).
    pub j_dry_kgm2: [f64; 3],
    /// Principal inertia when wet, kg m^2.
    pub j_wet_kgm2: [f64; 3],
    /// Specific impulse, s.
    pub isp_s: f64,
    /// Maximum thrust, N.
    pub thrust_max_n: f64,
    /// Engine position in the body frame, m.
    pub r_engine_m: [f64; 3],
    /// Fin centre of pressure in the body frame, m.
    pub r_fin_m: [f64; 3],
    /// Gimbal limit, deg.
    pub gimbal_max_deg: f64,
    /// Angular rate limit, deg/s.
    pub omega_max_deg_s: f64,
    /// Rotational damping, 1/s.
    pub c_damp_per_s: f64,
    /// Body and fin aerodynamics on (off only for verification runs).
    #[serde(default = "yes")]
    pub aerodynamics: bool,
}

fn yes() -> bool {
    true
}

impl Vehicle {
    pub fn kerbin_booster() -> Self {
        Self {
            m_dry_kg: 10_088.0,
            m_wet_kg: 19_516.0,
            j_dry_kgm2: [4.4e5, 4.4e5, 0.040e5],
            j_wet_kgm2: [5.6e5, 5.6e5, 0.053e5],
            isp_s: 300.0,
            thrust_max_n: 936_000.0,
            r_engine_m: [0.0, 0.0, -4.1],
            r_fin_m: [0.0, 0.0, 9.2],
            gimbal_max_deg: 10.5,
            omega_max_deg_s: 15.0,
            c_damp_per_s: 10.0,
            aerodynamics: true,
        }
    }
}

/// Path-constraint limits of spec section 4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Glideslope half-angle from vertical, deg (powered nodes).
    pub glideslope_deg: f64,
    /// Angle-of-attack limit, deg, applied as tanh(|v|/v_small) alpha <= alpha_max.
    pub alpha_max_deg: f64,
    /// Speed below which the alpha limit fades out, m/s.
    pub v_small_m_s: f64,
    /// Dynamic-pressure limit, Pa.
    pub q_max_pa: f64,
    /// q-alpha limit, Pa deg.
    pub q_alpha_max_pa_deg: f64,
    /// Minimum throttle (fraction of maximum thrust) once lit.
    pub throttle_min: f64,
    /// Maximum throttle.
    pub throttle_max: f64,
    /// Fin travel limit on the normalized commands.
    pub fin_travel_max: f64,
    /// Speed below which the fin no-stall box is not enforced, m/s.
    pub fin_box_min_speed_m_s: f64,
    /// Distance from the pad inside which a re-integrated flight's
    /// glideslope angle is not reported, m. At the cone's apex the angle is
    /// undefined: a flight that touches down 3 m beside the pad is at 90
    /// deg, which is a landing miss (held to the acceptance's landing
    /// tolerance), not a glideslope violation. The optimizer imposes the
    /// cone at the nodes regardless.
    #[serde(default = "default_glideslope_min_range_m")]
    pub glideslope_min_range_m: f64,
}

fn default_glideslope_min_range_m() -> f64 {
    20.0
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            glideslope_deg: 60.0,
            alpha_max_deg: 25.0,
            v_small_m_s: 100.0,
            q_max_pa: 8.0e4,
            q_alpha_max_pa_deg: 1.0e6,
            throttle_min: 0.5,
            throttle_max: 1.0,
            fin_travel_max: 1.0,
            fin_box_min_speed_m_s: 1.0,
            glideslope_min_range_m: default_glideslope_min_range_m(),
        }
    }
}

/// CTCS scales S_j: each augmented state integrates (S_j max(0, g_j))^2, so a
/// scale turns its constraint's units into an O(1) violation measure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CtcsScales {
    /// Minimum throttle (g in throttle fraction).
    pub throttle_min: f64,
    /// Angle of attack (g in deg).
    pub alpha: f64,
    /// Angular rate (g in deg/s).
    pub omega: f64,
    /// Dynamic pressure (g in Pa).
    pub q: f64,
    /// q-alpha (g in Pa deg).
    pub q_alpha: f64,
    /// Fin no-stall box (g in normalized command).
    pub fin_box: f64,
}

impl Default for CtcsScales {
    fn default() -> Self {
        Self {
            throttle_min: 20.0,
            alpha: 1.0,
            omega: 0.1,
            q: 5e-4,
            q_alpha: 1e-6,
            fin_box: 10.0,
        }
    }
}
