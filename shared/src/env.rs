//! Environment: rotating spherical planet and atmospheres.

use crate::aero_data::{col, AeroData};
use crate::scalar::*;

/// Gas constant of dry air, J/(kg K), and the ratio of specific heats.
pub const R_AIR: f64 = 287.053;
pub const GAMMA_AIR: f64 = 1.4;
/// Standard gravity (ISO 2533, and the rocket equation's g0), m/s^2.
pub const G0: f64 = 9.80665;

/// A spherical planet rotating about the axis through its centre, with the
/// frame fixed to the planet at the pad (x north, y = z x x, z up).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Planet {
    /// Gravitational parameter, m^3/s^2.
    pub mu_m3_s2: f64,
    /// Radius, m.
    pub radius_m: f64,
    /// Sidereal rotation period, s.
    pub rotation_period_s: f64,
    /// Geodetic latitude of the pad, deg.
    pub pad_latitude_deg: f64,
    /// Include the rotating-frame (Coriolis and centrifugal) terms.
    #[serde(default = "yes")]
    pub rotating: bool,
}

fn yes() -> bool {
    true
}

impl Planet {
    pub fn kerbin() -> Self {
        Self {
            mu_m3_s2: 3.5316e12,
            radius_m: 600_000.0,
            rotation_period_s: 21_549.425,
            pad_latitude_deg: -0.1025,
            rotating: true,
        }
    }

    /// Spin vector in the pad frame, rad/s.
    pub fn spin(&self) -> [f64; 3] {
        if !self.rotating {
            return [0.0; 3];
        }
        let w = 2.0 * std::f64::consts::PI / self.rotation_period_s;
        let phi = self.pad_latitude_deg.to_radians();
        [w * phi.cos(), 0.0, w * phi.sin()]
    }

    /// Position relative to the planet's centre.
    #[inline]
    pub fn from_centre<S: Real>(&self, r: V3<S>) -> V3<S> {
        [r[0], r[1], r[2] + self.radius_m]
    }

    /// Spherical altitude above the surface, m.
    #[inline]
    pub fn altitude<S: Real>(&self, r: V3<S>) -> S {
        norm(self.from_centre(r)) - self.radius_m
    }

    /// Gravity plus the rotating-frame accelerations at (r, v), m/s^2.
    #[inline]
    pub fn acceleration<S: Real>(&self, r: V3<S>, v: V3<S>) -> V3<S> {
        let rc = self.from_centre(r);
        let d2 = dot(rc, rc);
        let d = d2.sqrt();
        let g = scale(S::cst(-self.mu_m3_s2) / (d2 * d), rc);
        if !self.rotating {
            return g;
        }
        let w: V3<S> = v3c(self.spin());
        let coriolis = scale(S::cst(-2.0), cross(w, v));
        let centrifugal = scale(S::cst(-1.0), cross(w, cross(w, rc)));
        add(g, add(coriolis, centrifugal))
    }

    /// Specific mechanical energy in the inertial sense for a non-rotating
    /// planet: kinetic plus gravitational potential, J/kg.
    pub fn specific_energy(&self, r: [f64; 3], v: [f64; 3]) -> f64 {
        let rc = self.from_centre(r);
        0.5 * dot(v, v) - self.mu_m3_s2 / norm(rc)
    }
}

/// Which atmosphere model a scenario flies in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AtmosphereModel {
    /// The vehicle's `aero_ref.csv` table (Kerbin's atmosphere by default).
    Table,
    /// ISO 2533 standard atmosphere.
    Isa,
}

/// Air state at an altitude.
#[derive(Debug, Clone, Copy)]
pub struct Air<S> {
    pub density: S,
    pub temperature: S,
    pub speed_of_sound: S,
}

/// ISO 2533 layers up to 32 km geopotential: base altitude H_b (m), base
/// temperature T_b (K), lapse rate L (K/m), base pressure p_b (Pa).
const ISA_LAYERS: [(f64, f64, f64, f64); 3] = [
    (0.0, 288.15, -0.0065, 101_325.0),
    (11_000.0, 216.65, 0.0, 22_632.06),
    (20_000.0, 216.65, 0.001, 5_474.889),
];
/// Earth radius used by ISO 2533 for geopotential altitude, m.
pub const ISA_R0: f64 = 6_356_766.0;
/// Specific gas constant of ISO 2533, J/(kg K).
const ISA_R: f64 = 287.052_87;

/// ISO 2533 temperature (K), pressure (Pa) and density (kg/m^3) at geometric
/// altitude h (m); clamped to [0, 32 km].
pub fn isa<S: Real>(h: S) -> (S, S, S) {
    let h = if h.val() < 0.0 {
        S::cst(0.0)
    } else if h.val() > 32_000.0 {
        S::cst(32_000.0)
    } else {
        h
    };
    let geo = h * ISA_R0 / (h + ISA_R0);
    let hv = geo.val();
    let &(hb, tb, lapse, pb) = ISA_LAYERS
        .iter()
        .rev()
        .find(|l| hv >= l.0)
        .unwrap_or(&ISA_LAYERS[0]);
    let dh = geo - hb;
    let t = dh * lapse + tb;
    let p = if lapse == 0.0 {
        (dh * (-G0 / (ISA_R * tb))).exp() * pb
    } else {
        (t / tb).powf(-G0 / (lapse * ISA_R)) * pb
    };
    let rho = p / (t * ISA_R);
    (t, p, rho)
}

/// The atmosphere a vehicle flies through.
#[derive(Debug, Clone)]
pub struct Atmosphere {
    pub model: AtmosphereModel,
}

impl Atmosphere {
    #[inline]
    pub fn air<S: Real>(&self, data: &AeroData, h: S) -> Air<S> {
        let (density, temperature) = match self.model {
            AtmosphereModel::Table => {
                let [d, t] = data
                    .atmosphere
                    .interp([h], [col::DENSITY, col::TEMPERATURE]);
                (d, t)
            }
            AtmosphereModel::Isa => {
                let (t, _, d) = isa(h);
                (d, t)
            }
        };
        Air {
            density,
            temperature,
            speed_of_sound: (temperature * (GAMMA_AIR * R_AIR)).sqrt(),
        }
    }
}
