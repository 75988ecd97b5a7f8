//! The vehicle's aerodynamic and atmosphere tables: the Kerbin booster's are
//! embedded in the binary; a scenario may point at another vehicle's files with
//! the same columns.

use crate::tables::{Table1, Table2, Table3, TableError};
use std::path::Path;

const KERBIN_AERO_REF: &str = include_str!("../data/kerbin/aero_ref.csv");
const KERBIN_BODY_FIT: &str = include_str!("../data/kerbin/body_fit.csv");
const KERBIN_CONTROL_EFF: &str = include_str!("../data/kerbin/control_eff.csv");
const KERBIN_CONTROL_LIMS: &str = include_str!("../data/kerbin/control_lims.csv");

/// Column indices are fixed by the load order below.
pub mod col {
    pub const DENSITY: usize = 0;
    pub const TEMPERATURE: usize = 1;
    pub const LIFT: usize = 0;
    pub const DRAG: usize = 1;
    pub const TRQ: usize = 2;
    pub const FIN_LIN: usize = 0;
    pub const FIN_CONST: usize = 1;
    pub const FIN_SCALE: usize = 2;
    pub const UPPER1: usize = 0;
    pub const LOWER1: usize = 1;
    pub const UPPER2: usize = 2;
    pub const LOWER2: usize = 3;
}

/// All tables the booster model reads.
#[derive(Debug, Clone)]
pub struct AeroData {
    /// altitude (m) -> density (kg/m^3), temperature (K).
    pub atmosphere: Table1,
    /// (mach, aoa_net deg) -> C_L,mod, C_D, C_M,mod.
    pub body: Table2,
    /// mach -> induced-drag polar and lift scale of the fin plane used for both.
    pub fins: Table1,
    /// (mach, aoa1 deg, aoa2 deg) -> no-stall command bounds.
    pub fin_limits: Table3,
}

/// Where the tables come from.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableSource {
    /// Directory holding `aero_ref.csv`, `body_fit.csv`, `control_eff.csv`,
    /// `control_lims.csv`; absent means the embedded Kerbin booster tables.
    #[serde(default)]
    pub dir: Option<String>,
    /// Which fitted fin plane's polar serves both planes: 1 (default) or 2.
    #[serde(default = "default_fin_plane")]
    pub fin_plane: u8,
    /// The four tables' text in the scenario itself (a scenario sent over
    /// REST carries its vehicle this way); exclusive with `dir`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inline: Option<InlineTables>,
}

/// The text of the four table files, in a scenario.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InlineTables {
    pub aero_ref: String,
    pub body_fit: String,
    pub control_eff: String,
    pub control_lims: String,
}

impl InlineTables {
    /// (file name, text) of each table, in the order of [`kerbin_csv`].
    pub fn files(&self) -> [(&'static str, &str); 4] {
        [
            ("aero_ref.csv", &self.aero_ref),
            ("body_fit.csv", &self.body_fit),
            ("control_eff.csv", &self.control_eff),
            ("control_lims.csv", &self.control_lims),
        ]
    }

    /// The tables from (file name, text) pairs; every one of the four
    /// names is needed.
    pub fn from_files(files: &[(String, String)]) -> Result<InlineTables, TableError> {
        let get = |name: &str| {
            files
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, t)| t.clone())
                .ok_or_else(|| TableError::Invalid {
                    table: name.into(),
                    reason: "missing".into(),
                })
        };
        Ok(InlineTables {
            aero_ref: get("aero_ref.csv")?,
            body_fit: get("body_fit.csv")?,
            control_eff: get("control_eff.csv")?,
            control_lims: get("control_lims.csv")?,
        })
    }
}

fn default_fin_plane() -> u8 {
    1
}

// Not derived: a derived default would give fin_plane = 0, which `load` rejects.
impl Default for TableSource {
    fn default() -> Self {
        Self {
            dir: None,
            fin_plane: default_fin_plane(),
            inline: None,
        }
    }
}

impl AeroData {
    /// The embedded Kerbin booster tables.
    pub fn kerbin() -> Self {
        Self::parse(
            KERBIN_AERO_REF,
            KERBIN_BODY_FIT,
            KERBIN_CONTROL_EFF,
            KERBIN_CONTROL_LIMS,
            1,
        )
        .expect("embedded Kerbin tables are valid")
    }

    /// Loads per `source`.
    pub fn load(source: &TableSource) -> Result<Self, TableError> {
        if source.fin_plane != 1 && source.fin_plane != 2 {
            return Err(TableError::Invalid {
                table: "control_eff.csv".into(),
                reason: format!("fin_plane = {} but must be 1 or 2", source.fin_plane),
            });
        }
        if let Some(t) = &source.inline {
            return Self::parse(
                &t.aero_ref,
                &t.body_fit,
                &t.control_eff,
                &t.control_lims,
                source.fin_plane,
            );
        }
        match &source.dir {
            None => Self::parse(
                KERBIN_AERO_REF,
                KERBIN_BODY_FIT,
                KERBIN_CONTROL_EFF,
                KERBIN_CONTROL_LIMS,
                source.fin_plane,
            ),
            Some(dir) => {
                let read = |f: &str| -> Result<String, TableError> {
                    let p = Path::new(dir).join(f);
                    std::fs::read_to_string(&p).map_err(|e| TableError::Invalid {
                        table: p.display().to_string(),
                        reason: format!("cannot read: {e}"),
                    })
                };
                Self::parse(
                    &read("aero_ref.csv")?,
                    &read("body_fit.csv")?,
                    &read("control_eff.csv")?,
                    &read("control_lims.csv")?,
                    source.fin_plane,
                )
            }
        }
    }

    /// Parses the four tables from their CSV text.
    pub fn parse(
        aero_ref: &str,
        body_fit: &str,
        control_eff: &str,
        control_lims: &str,
        fin_plane: u8,
    ) -> Result<Self, TableError> {
        let atmosphere = Table1::from_csv(
            "aero_ref.csv",
            aero_ref,
            ["z"],
            &["density_kgm3", "temperature"],
            &[],
        )?;
        let body = Table2::from_csv(
            "body_fit.csv",
            body_fit,
            ["mach", "aoa_net"],
            &["lift", "drag", "trq"],
            &[],
        )?;
        let p = if fin_plane == 2 { "cl2" } else { "cl1" };
        let fins = Table1::from_csv(
            "control_eff.csv",
            control_eff,
            ["mach"],
            &[
                &format!("{p}_lin"),
                &format!("{p}_const"),
                &format!("{p}_scale"),
            ],
            &[],
        )?;
        let fin_limits = Table3::from_csv(
            "control_lims.csv",
            control_lims,
            ["mach", "aoa1", "aoa2"],
            &["upper_lim1", "lower_lim1", "upper_lim2", "lower_lim2"],
            &[],
        )?;
        let rho0 = atmosphere.values[col::DENSITY][0];
        if rho0.is_nan() || rho0 <= 0.0 {
            return Err(TableError::Invalid {
                table: "aero_ref.csv".into(),
                reason: format!("density at the lowest altitude is {rho0}, must be positive"),
            });
        }
        Ok(Self {
            atmosphere,
            body,
            fins,
            fin_limits,
        })
    }

    /// Reference density: the table's density at its lowest altitude.
    pub fn rho_ref(&self) -> f64 {
        self.atmosphere.values[col::DENSITY][0]
    }
}

/// Raw text of the embedded tables (for tests and for writing them out).
pub fn kerbin_csv() -> [(&'static str, &'static str); 4] {
    [
        ("aero_ref.csv", KERBIN_AERO_REF),
        ("body_fit.csv", KERBIN_BODY_FIT),
        ("control_eff.csv", KERBIN_CONTROL_EFF),
        ("control_lims.csv", KERBIN_CONTROL_LIMS),
    ]
}
