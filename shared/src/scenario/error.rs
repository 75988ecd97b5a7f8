//! What can be wrong with a scenario.

use crate::tables::TableError;
use crate::validation::describe;
pub use crate::validation::FieldError;

/// Why a scenario could not be loaded or built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file `{path}`: {message}")]
    Io { path: String, message: String },
    /// TOML/JSON syntax, an unknown or missing key, or a value of the wrong
    /// type. `line` and `column` are 1-based and absent when the source has
    /// no positions (a JSON value); `key` is the dotted key path when known.
    #[error("{}", parse_display(.line, .column, .key, .message))]
    Parse {
        line: Option<usize>,
        column: Option<usize>,
        key: Option<String>,
        message: String,
    },
    /// Well-formed, but these fields are out of range (all of them at once).
    #[error("invalid scenario: {}", describe(.0))]
    Invalid(Vec<FieldError>),
    /// The aerodynamic or atmosphere tables could not be loaded.
    #[error("scenario tables: {0}")]
    Table(#[from] TableError),
}

fn parse_display(
    line: &Option<usize>,
    column: &Option<usize>,
    key: &Option<String>,
    message: &str,
) -> String {
    let mut s = String::new();
    if let Some(l) = line {
        s += &format!("line {l}");
        if let Some(c) = column {
            s += &format!(", column {c}");
        }
        s += ": ";
    }
    if let Some(k) = key {
        s += &format!("key `{k}`: ");
    }
    s + message
}

impl ScenarioError {
    /// The field errors of an `Invalid` error (empty for the other kinds).
    pub fn field_errors(&self) -> &[FieldError] {
        match self {
            Self::Invalid(v) => v,
            _ => &[],
        }
    }
}
