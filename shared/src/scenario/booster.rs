//! The 5-DoF booster scenario: every parameter of spec sections 2 to 4.

use super::acceptance::Acceptance;
use super::error::ScenarioError;
use crate::aero_data::{AeroData, TableSource};
use crate::booster::{Booster, CtcsScales, Limits, Scales, Vehicle};
use crate::env::{Atmosphere, AtmosphereModel, Planet};
use crate::model::Phases;
use crate::optim::OptimizerSettings;
use crate::tables::TableError;
use crate::validation::Checker;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// Which atmosphere the booster flies through.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AtmosphereConfig {
    /// `"table"`: the vehicle tables' `aero_ref.csv`; `"isa"`: ISO 2533.
    pub model: AtmosphereModel,
}

impl Default for AtmosphereConfig {
    fn default() -> Self {
        Self {
            model: AtmosphereModel::Table,
        }
    }
}

/// A rule that derives the initial attitude from the initial state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AttitudeRule {
    /// Tail along the velocity: angle of attack zero at the start.
    Velocity,
}

/// The fixed initial state. Exactly one of `attitude_rad`, `attitude_deg`
/// and `attitude` gives the attitude.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoosterInitial {
    pub mass_kg: f64,
    pub position_m: [f64; 3],
    pub velocity_m_s: [f64; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attitude_rad: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attitude_deg: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attitude: Option<AttitudeRule>,
    #[serde(default)]
    pub rate_rad_s: [f64; 2],
}

impl BoosterInitial {
    /// (theta1, theta2), rad; `None` when the attitude is not given exactly
    /// once or the rule cannot apply (validation reports why).
    pub fn attitude_rad(&self) -> Option<[f64; 2]> {
        match (self.attitude_rad, self.attitude_deg, self.attitude) {
            (Some(a), None, None) => Some(a),
            (None, Some(d), None) => Some([d[0].to_radians(), d[1].to_radians()]),
            (None, None, Some(AttitudeRule::Velocity)) => attitude_along(self.velocity_m_s),
            _ => None,
        }
    }
}

/// Attitude whose tail direction t = -R(theta) e_z points along v. With
/// R e_z = (sin th2, -sin th1 cos th2, cos th1 cos th2) = -v^, cos th2 >= 0.
fn attitude_along(v: [f64; 3]) -> Option<[f64; 2]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if !(n > 0.0 && n.is_finite()) {
        return None;
    }
    let vh = [v[0] / n, v[1] / n, v[2] / n];
    let theta2 = (-vh[0]).clamp(-1.0, 1.0).asin();
    let theta1 = vh[1].atan2(-vh[2]);
    Some([theta1, theta2])
}

/// The terminal state: the pad at rest, upright, by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct BoosterTarget {
    pub position_m: [f64; 3],
    pub velocity_m_s: [f64; 3],
    pub attitude_rad: [f64; 2],
    pub rate_rad_s: [f64; 2],
}

/// Everything a booster run reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoosterScenario {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    pub planet: Planet,
    #[serde(default)]
    pub atmosphere: AtmosphereConfig,
    #[serde(default)]
    pub tables: TableSource,
    pub vehicle: Vehicle,
    #[serde(default)]
    pub limits: Limits,
    #[serde(default)]
    pub ctcs: CtcsScales,
    #[serde(default)]
    pub scaling: Scales,
    pub initial: BoosterInitial,
    #[serde(default)]
    pub target: BoosterTarget,
    #[serde(default)]
    pub phases: Phases,
    #[serde(default)]
    pub optimizer: OptimizerSettings,
    #[serde(default)]
    pub acceptance: Acceptance,
}

impl BoosterScenario {
    /// The spec's reference scenario, `configs/scenarios/kerbin-rtls.toml`.
    pub fn reference() -> Self {
        match super::Scenario::bundled("kerbin-rtls") {
            Some(super::Scenario::Booster(b)) => b,
            _ => unreachable!("the bundled kerbin-rtls scenario is a valid booster scenario"),
        }
    }

    /// The fixed initial state (m, r, v, theta, omega); `None` when the
    /// attitude is not given exactly once (validation rejects such files).
    pub fn x0(&self) -> Option<[f64; 11]> {
        let i = &self.initial;
        let th = i.attitude_rad()?;
        let r = i.position_m;
        let v = i.velocity_m_s;
        let w = i.rate_rad_s;
        Some([
            i.mass_kg, r[0], r[1], r[2], v[0], v[1], v[2], th[0], th[1], w[0], w[1],
        ])
    }

    /// The terminal target (r, v, theta, omega).
    pub fn target_state(&self) -> [f64; 10] {
        let t = &self.target;
        let (r, v, a, w) = (t.position_m, t.velocity_m_s, t.attitude_rad, t.rate_rad_s);
        [r[0], r[1], r[2], v[0], v[1], v[2], a[0], a[1], w[0], w[1]]
    }

    /// Loads the tables this scenario names.
    pub fn load_tables(&self) -> Result<AeroData, ScenarioError> {
        AeroData::load(&self.tables).map_err(|e| match (&self.tables.dir, e) {
            // Name the file with its directory: the bare name does not say
            // which vehicle's table is broken.
            (Some(dir), TableError::Invalid { table, reason }) if !table.contains(['/', '\\']) => {
                ScenarioError::Table(TableError::Invalid {
                    table: Path::new(dir).join(table).display().to_string(),
                    reason,
                })
            }
            (_, e) => ScenarioError::Table(e),
        })
    }

    /// The text of the four tables, by file name: the files in
    /// `tables.dir`, or the embedded Kerbin tables where it names none.
    pub fn table_texts(&self) -> Result<Vec<(String, String)>, ScenarioError> {
        let embedded = crate::aero_data::kerbin_csv();
        if let Some(t) = &self.tables.inline {
            return Ok(t
                .files()
                .iter()
                .map(|(n, t)| (n.to_string(), t.to_string()))
                .collect());
        }
        match &self.tables.dir {
            None => Ok(embedded
                .iter()
                .map(|(n, t)| (n.to_string(), t.to_string()))
                .collect()),
            Some(dir) => embedded
                .iter()
                .map(|(name, _)| {
                    let path = Path::new(dir).join(name);
                    std::fs::read_to_string(&path)
                        .map(|text| (name.to_string(), text))
                        .map_err(|e| {
                            ScenarioError::Table(TableError::Invalid {
                                table: path.display().to_string(),
                                reason: format!("cannot read: {e}"),
                            })
                        })
                })
                .collect(),
        }
    }

    /// This scenario with its tables carried inline (read from
    /// `tables.dir`, or the embedded ones), so that it travels whole.
    pub fn with_inline_tables(&self) -> Result<BoosterScenario, ScenarioError> {
        let files = self.table_texts()?;
        let mut copy = self.clone();
        copy.tables.inline =
            Some(crate::aero_data::InlineTables::from_files(&files).map_err(ScenarioError::Table)?);
        copy.tables.dir = None;
        Ok(copy)
    }

    /// Validates and assembles the model.
    pub fn build(&self) -> Result<Booster, ScenarioError> {
        self.validate()?;
        let data = self.load_tables()?;
        self.build_with(Arc::new(data))
    }

    /// Assembles the model with tables already loaded (shared between runs).
    pub fn build_with(&self, data: Arc<AeroData>) -> Result<Booster, ScenarioError> {
        self.validate()?;
        let x0 = self
            .x0()
            .expect("validation guarantees that the initial attitude is given once");
        Ok(Booster::new(
            self.planet.clone(),
            Atmosphere {
                model: self.atmosphere.model,
            },
            data,
            self.vehicle.clone(),
            self.limits.clone(),
            self.ctcs.clone(),
            x0,
            self.target_state(),
            self.phases.dilation_bounds_s(),
            self.scaling.clone(),
        ))
    }

    /// Checks every field (not the tables); all problems at once.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let mut c = Checker::default();
        self.check(&mut c);
        c.finish().map_err(ScenarioError::Invalid)
    }

    /// Relative table directories are taken relative to `base`.
    pub(crate) fn resolve_paths(&mut self, base: Option<&Path>) {
        if let (Some(dir), Some(base)) = (&self.tables.dir, base) {
            if Path::new(dir).is_relative() {
                self.tables.dir = Some(base.join(dir).display().to_string());
            }
        }
    }

    pub(crate) fn check(&self, c: &mut Checker) {
        if self.name.trim().is_empty() {
            c.fail("name", &self.name, "must not be empty");
        }
        let p = &self.planet;
        c.positive("planet.mu_m3_s2", p.mu_m3_s2);
        let radius_ok = c.positive("planet.radius_m", p.radius_m);
        c.positive("planet.rotation_period_s", p.rotation_period_s);
        c.closed(
            "planet.pad_latitude_deg",
            p.pad_latitude_deg,
            -90.0,
            90.0,
            " deg",
        );

        if !matches!(self.tables.fin_plane, 1 | 2) {
            c.fail("tables.fin_plane", self.tables.fin_plane, "must be 1 or 2");
        }
        if let Some(dir) = &self.tables.dir {
            if dir.trim().is_empty() {
                c.fail(
                    "tables.dir",
                    dir,
                    "must name a directory (omit it for the embedded tables)",
                );
            }
            if self.tables.inline.is_some() {
                c.fail(
                    "tables.dir",
                    dir,
                    "give the tables once: a directory or tables.inline, not both",
                );
            }
        }

        let v = &self.vehicle;
        let dry_ok = c.positive("vehicle.m_dry_kg", v.m_dry_kg);
        let wet_ok = c.positive("vehicle.m_wet_kg", v.m_wet_kg);
        if dry_ok && wet_ok {
            c.exceeds("vehicle.m_wet_kg", v.m_wet_kg, "m_dry_kg", v.m_dry_kg);
        }
        c.positive_all("vehicle.j_dry_kgm2", &v.j_dry_kgm2);
        c.positive_all("vehicle.j_wet_kgm2", &v.j_wet_kgm2);
        c.positive("vehicle.isp_s", v.isp_s);
        c.positive("vehicle.thrust_max_n", v.thrust_max_n);
        c.finite_all("vehicle.r_engine_m", &v.r_engine_m);
        c.finite_all("vehicle.r_fin_m", &v.r_fin_m);
        c.open(
            "vehicle.gimbal_max_deg",
            v.gimbal_max_deg,
            0.0,
            90.0,
            " deg",
        );
        c.positive("vehicle.omega_max_deg_s", v.omega_max_deg_s);
        c.non_negative("vehicle.c_damp_per_s", v.c_damp_per_s);

        let l = &self.limits;
        c.open("limits.glideslope_deg", l.glideslope_deg, 0.0, 90.0, " deg");
        c.open_closed("limits.alpha_max_deg", l.alpha_max_deg, 0.0, 180.0, " deg");
        c.positive("limits.v_small_m_s", l.v_small_m_s);
        c.positive("limits.q_max_pa", l.q_max_pa);
        c.positive("limits.q_alpha_max_pa_deg", l.q_alpha_max_pa_deg);
        let tmax_ok = c.open_closed("limits.throttle_max", l.throttle_max, 0.0, 1.0, "");
        if tmax_ok {
            c.closed(
                "limits.throttle_min",
                l.throttle_min,
                0.0,
                l.throttle_max,
                " (0 to throttle_max)",
            );
        } else {
            c.closed("limits.throttle_min", l.throttle_min, 0.0, 1.0, "");
        }
        c.positive("limits.fin_travel_max", l.fin_travel_max);
        c.non_negative("limits.fin_box_min_speed_m_s", l.fin_box_min_speed_m_s);
        c.non_negative("limits.glideslope_min_range_m", l.glideslope_min_range_m);

        let k = &self.ctcs;
        for (name, s) in [
            ("throttle_min", k.throttle_min),
            ("alpha", k.alpha),
            ("omega", k.omega),
            ("q", k.q),
            ("q_alpha", k.q_alpha),
            ("fin_box", k.fin_box),
        ] {
            c.non_negative(&format!("ctcs.{name}"), s);
        }

        let s = &self.scaling;
        for (name, x) in [
            ("position_m", s.position_m),
            ("velocity_m_s", s.velocity_m_s),
            ("mass_kg", s.mass_kg),
            ("angle_rad", s.angle_rad),
            ("rate_rad_s", s.rate_rad_s),
            ("dilation_s", s.dilation_s),
        ] {
            c.positive(&format!("scaling.{name}"), x);
        }

        let i = &self.initial;
        if c.finite("initial.mass_kg", i.mass_kg) && dry_ok && wet_ok && v.m_wet_kg > v.m_dry_kg {
            c.closed(
                "initial.mass_kg",
                i.mass_kg,
                v.m_dry_kg,
                v.m_wet_kg,
                " kg (m_dry_kg to m_wet_kg)",
            );
        }
        if c.finite_all("initial.position_m", &i.position_m) && radius_ok {
            let h = p.altitude(i.position_m);
            if h <= 0.0 {
                c.fail(
                    "initial.position_m",
                    i.position_m,
                    &format!("altitude {h} m: the initial state must be above the ground"),
                );
            }
        }
        let v_ok = c.finite_all("initial.velocity_m_s", &i.velocity_m_s);
        match (i.attitude_rad, i.attitude_deg, i.attitude) {
            (Some(a), None, None) => {
                c.finite_all("initial.attitude_rad", &a);
            }
            (None, Some(d), None) => {
                c.finite_all("initial.attitude_deg", &d);
            }
            (None, None, Some(rule)) => {
                if v_ok && attitude_along(i.velocity_m_s).is_none() {
                    c.fail(
                        "initial.attitude",
                        rule,
                        "`velocity` needs a nonzero initial velocity",
                    );
                }
            }
            (None, None, None) => c.fail(
                "initial.attitude_rad",
                "missing",
                "give the initial attitude as attitude_rad, attitude_deg or attitude = \"velocity\"",
            ),
            _ => c.fail(
                "initial.attitude_rad",
                "given more than once",
                "give exactly one of attitude_rad, attitude_deg and attitude",
            ),
        }
        c.finite_all("initial.rate_rad_s", &i.rate_rad_s);

        let t = &self.target;
        c.finite_all("target.position_m", &t.position_m);
        c.finite_all("target.velocity_m_s", &t.velocity_m_s);
        c.finite_all("target.attitude_rad", &t.attitude_rad);
        c.finite_all("target.rate_rad_s", &t.rate_rad_s);

        c.embed("phases", self.phases.validate());
        c.embed("optimizer", self.optimizer.validate());
        self.acceptance.check(c);
    }
}
