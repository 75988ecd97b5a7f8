use std::path::PathBuf;

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The data handed in is inconsistent (mismatched lengths, bad indices,
    /// a path that is not a PNG file).
    #[error("invalid plot input `{field}` = {value}: {reason}")]
    InvalidInput {
        field: String,
        value: String,
        reason: String,
    },
    /// The embedded font did not parse; only possible if the asset is corrupt.
    #[error("the embedded DejaVu Sans font could not be parsed")]
    Font,
    /// Drawing or encoding failed, e.g. the output folder does not exist.
    #[error("could not draw `{}`: {message}", path.display())]
    Render { path: PathBuf, message: String },
}

impl PlotError {
    pub(crate) fn invalid(
        field: impl Into<String>,
        value: impl ToString,
        reason: impl Into<String>,
    ) -> Self {
        Self::InvalidInput {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}
