//! Scenario files: every parameter of a run (planet, atmosphere, tables,
//! vehicle, limits, boundary conditions, phases, optimizer and acceptance
//! settings) in one TOML document, selected by its top-level `model` key.
//!
//! Loading never panics on bad input: syntax, unknown keys and wrong types
//! give [`ScenarioError::Parse`] with the position; out-of-range values give
//! [`ScenarioError::Invalid`] listing every bad field; broken tables give
//! [`ScenarioError::Table`].

mod acceptance;
mod booster;
mod error;
mod lander;

pub use acceptance::Acceptance;
pub use booster::{AtmosphereConfig, AttitudeRule, BoosterInitial, BoosterScenario, BoosterTarget};
pub use error::{FieldError, ScenarioError};
pub use lander::{LanderInitial, LanderScales, LanderScenario, LanderTarget};
// The layers below own these sections; a scenario embeds them.
pub use crate::model::Phases;
pub use crate::optim::{CtcsPenalty, OptimizerSettings};

use crate::validation::Checker;
use serde::{Deserialize, Serialize};
use std::path::Path;

const KERBIN_RTLS: &str = include_str!("../../../configs/scenarios/kerbin-rtls.toml");
const LANDER_3DOF: &str = include_str!("../../../configs/scenarios/lander-3dof.toml");

/// Names accepted by [`Scenario::bundled`].
pub const BUNDLED: [&str; 2] = ["kerbin-rtls", "lander-3dof"];

/// Value of the top-level `model` key of each kind.
pub const MODEL_BOOSTER: &str = "booster";
pub const MODEL_LANDER: &str = "lander3dof";

/// A validated scenario of either model.
// Unboxed: a program holds a handful of scenarios, and plain variants keep
// pattern matching simple for every caller.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "model")]
pub enum Scenario {
    #[serde(rename = "booster")]
    Booster(BoosterScenario),
    #[serde(rename = "lander3dof")]
    Lander(LanderScenario),
}

impl Scenario {
    /// Parses and validates TOML text. A relative `tables.dir` is resolved
    /// against `base_dir` (the scenario file's directory) when given.
    pub fn from_toml_str(text: &str, base_dir: Option<&Path>) -> Result<Self, ScenarioError> {
        let doc = toml::de::DeTable::parse(text).map_err(|e| toml_error(text, &e))?;
        let span = doc.span();
        let mut model = None;
        // The tag is taken off before the body is deserialized, so that the
        // body keeps its spans (serde's internally tagged enums buffer the
        // input and lose them) and its structs can deny unknown keys.
        let body: toml::de::DeTable = doc
            .into_inner()
            .into_iter()
            .filter_map(|(k, v)| {
                if k.get_ref().as_ref() == "model" {
                    model = Some(v);
                    None
                } else {
                    Some((k, v))
                }
            })
            .collect();
        let model = model.ok_or_else(|| missing_model(Some(1), Some(1)))?;
        let tag = model.get_ref().as_str().map(str::to_owned);
        let de = toml::de::Deserializer::from(toml::Spanned::new(span, body));
        let mut scenario = match tag.as_deref() {
            Some(MODEL_BOOSTER) => {
                Self::Booster(BoosterScenario::deserialize(de).map_err(|e| toml_error(text, &e))?)
            }
            Some(MODEL_LANDER) => {
                Self::Lander(LanderScenario::deserialize(de).map_err(|e| toml_error(text, &e))?)
            }
            _ => {
                let (line, column) = line_column(text, model.span().start);
                return Err(bad_model(
                    Some(line),
                    Some(column),
                    &format!("{:?}", model.get_ref()),
                ));
            }
        };
        scenario.resolve_paths(base_dir);
        scenario.validate_all()?;
        Ok(scenario)
    }

    /// Reads, parses and validates a scenario file; a relative `tables.dir`
    /// is taken relative to the file's directory.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, path.parent())
    }

    /// Parses and validates an inline JSON scenario (same keys as the TOML
    /// file). A relative `tables.dir` stays relative to the working directory.
    pub fn from_json_value(value: &serde_json::Value) -> Result<Self, ScenarioError> {
        let Some(obj) = value.as_object() else {
            return Err(ScenarioError::Parse {
                line: None,
                column: None,
                key: None,
                message: "a scenario must be a JSON object".into(),
            });
        };
        let mut body = obj.clone();
        let model = body
            .remove("model")
            .ok_or_else(|| missing_model(None, None))?;
        let json_err = |e: serde_json::Error| ScenarioError::Parse {
            line: None,
            column: None,
            key: None,
            message: e.to_string(),
        };
        let body = serde_json::Value::Object(body);
        let scenario = match model.as_str() {
            Some(MODEL_BOOSTER) => Self::Booster(serde_json::from_value(body).map_err(json_err)?),
            Some(MODEL_LANDER) => Self::Lander(serde_json::from_value(body).map_err(json_err)?),
            _ => return Err(bad_model(None, None, &model.to_string())),
        };
        scenario.validate_all()?;
        Ok(scenario)
    }

    /// A scenario shipped with the program (see [`BUNDLED`]).
    pub fn bundled(name: &str) -> Option<Self> {
        let text = match name {
            "kerbin-rtls" => KERBIN_RTLS,
            "lander-3dof" => LANDER_3DOF,
            _ => return None,
        };
        // The bundled files are tested; a failure here is a build defect.
        Some(Self::from_toml_str(text, None).expect("bundled scenario files are valid"))
    }

    /// The text of a bundled scenario file.
    pub fn bundled_text(name: &str) -> Option<&'static str> {
        match name {
            "kerbin-rtls" => Some(KERBIN_RTLS),
            "lander-3dof" => Some(LANDER_3DOF),
            _ => None,
        }
    }

    /// The scenario as a TOML document that [`Scenario::from_toml_str`]
    /// reads back to an equal scenario.
    pub fn to_toml_string(&self) -> String {
        // Every field is a number, string, bool, array or table, all of which
        // TOML represents; the serializer has nothing to refuse.
        toml::to_string_pretty(self).expect("scenarios serialize to TOML")
    }

    /// The scenario as JSON (the shape [`Scenario::from_json_value`] reads).
    pub fn to_json_value(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("scenarios serialize to JSON")
    }

    /// A stable content hash: FNV-1a (128 bit) of the canonical JSON form
    /// (object keys sorted, numbers in shortest round-trip form), as 32 hex
    /// digits. Equal scenarios hash equally whatever their file's layout;
    /// the name and description count. External tables enter by path, not
    /// by content.
    pub fn content_hash(&self) -> String {
        let mut canonical = String::new();
        write_canonical(&self.to_json_value(), &mut canonical);
        format!("{:032x}", fnv1a_128(canonical.as_bytes()))
    }

    pub fn name(&self) -> &str {
        match self {
            Self::Booster(b) => &b.name,
            Self::Lander(l) => &l.name,
        }
    }

    pub fn description(&self) -> Option<&str> {
        match self {
            Self::Booster(b) => b.description.as_deref(),
            Self::Lander(l) => l.description.as_deref(),
        }
    }

    /// The `model` key: [`MODEL_BOOSTER`] or [`MODEL_LANDER`].
    pub fn model(&self) -> &'static str {
        match self {
            Self::Booster(_) => MODEL_BOOSTER,
            Self::Lander(_) => MODEL_LANDER,
        }
    }

    pub fn optimizer(&self) -> &OptimizerSettings {
        match self {
            Self::Booster(b) => &b.optimizer,
            Self::Lander(l) => &l.optimizer,
        }
    }

    pub fn phases(&self) -> &Phases {
        match self {
            Self::Booster(b) => &b.phases,
            Self::Lander(l) => &l.phases,
        }
    }

    pub fn acceptance(&self) -> &Acceptance {
        match self {
            Self::Booster(b) => &b.acceptance,
            Self::Lander(l) => &l.acceptance,
        }
    }

    /// Checks every field (not the tables); all problems at once.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let mut c = Checker::default();
        match self {
            Self::Booster(b) => b.check(&mut c),
            Self::Lander(l) => l.check(&mut c),
        }
        c.finish().map_err(ScenarioError::Invalid)
    }

    /// Fields, then the external tables if any (the embedded ones are
    /// known to be valid).
    fn validate_all(&self) -> Result<(), ScenarioError> {
        self.validate()?;
        if let Self::Booster(b) = self {
            if b.tables.dir.is_some() || b.tables.inline.is_some() {
                b.load_tables()?;
            }
        }
        Ok(())
    }

    fn resolve_paths(&mut self, base: Option<&Path>) {
        if let Self::Booster(b) = self {
            b.resolve_paths(base);
        }
    }
}

/// Embedding a scenario in a larger JSON/TOML document validates it; use
/// [`Scenario::from_json_value`] to get the typed error.
impl<'de> Deserialize<'de> for Scenario {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let value = serde_json::Value::deserialize(d)?;
        Self::from_json_value(&value).map_err(serde::de::Error::custom)
    }
}

fn missing_model(line: Option<usize>, column: Option<usize>) -> ScenarioError {
    ScenarioError::Parse {
        line,
        column,
        key: Some("model".into()),
        message: format!("missing key `model` (\"{MODEL_BOOSTER}\" or \"{MODEL_LANDER}\")"),
    }
}

fn bad_model(line: Option<usize>, column: Option<usize>, got: &str) -> ScenarioError {
    ScenarioError::Parse {
        line,
        column,
        key: Some("model".into()),
        message: format!("unknown model {got}: expected \"{MODEL_BOOSTER}\" or \"{MODEL_LANDER}\""),
    }
}

/// 1-based line and column (in characters) of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

/// The dotted key at a byte offset: the enclosing `[table]` header joined
/// with the key on that line (toml's error keeps its key path private).
fn key_path_at(text: &str, offset: usize) -> Option<String> {
    let offset = offset.min(text.len());
    let before = text.get(..offset)?;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[line_start..]
        .find('\n')
        .map_or(text.len(), |i| line_start + i);
    let line = text[line_start..line_end].trim();
    let header = |l: &str| -> Option<String> {
        let l = l.trim();
        if l.starts_with('[') {
            let inner = l.trim_start_matches('[');
            let end = inner.find(']')?;
            Some(inner[..end].trim().to_string())
        } else {
            None
        }
    };
    if let Some(h) = header(line) {
        return Some(h);
    }
    let table = text[..line_start].lines().rev().find_map(header);
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim().trim_matches(|c| c == '"' || c == '\'').to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('#'));
    match (table, key) {
        (Some(t), Some(k)) => Some(format!("{t}.{k}")),
        (None, Some(k)) => Some(k),
        (Some(t), None) => Some(t),
        (None, None) => None,
    }
}

fn toml_error(text: &str, e: &toml::de::Error) -> ScenarioError {
    let (line, column, key) = match e.span() {
        Some(span) => {
            let (l, c) = line_column(text, span.start);
            (Some(l), Some(c), key_path_at(text, span.start))
        }
        None => (None, None, None),
    };
    ScenarioError::Parse {
        line,
        column,
        key,
        message: e.message().trim().to_string(),
    }
}

fn write_canonical(v: &serde_json::Value, out: &mut String) {
    use serde_json::Value;
    match v {
        Value::Object(map) => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            out.push('{');
            for (i, k) in keys.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&Value::String(k.clone()).to_string());
                out.push(':');
                write_canonical(&map[k], out);
            }
            out.push('}');
        }
        Value::Array(items) => {
            out.push('[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_canonical(item, out);
            }
            out.push(']');
        }
        other => out.push_str(&other.to_string()),
    }
}

fn fnv1a_128(bytes: &[u8]) -> u128 {
    const OFFSET: u128 = 0x6c62272e07bb014262b821756295c58d;
    const PRIME: u128 = 0x0000000001000000000000000000013b;
    bytes
        .iter()
        .fold(OFFSET, |h, &b| (h ^ b as u128).wrapping_mul(PRIME))
}
