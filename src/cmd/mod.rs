//! One module per subcommand.

pub mod demo;
pub mod fetch;
pub mod figures;
pub mod jobs;
pub mod keys;
pub mod progress;
pub mod reach;
pub mod report;
pub mod scenario;
pub mod service;
pub mod simulate;
pub mod solve;
pub mod verify;

use anyhow::{Context, Result};
use ignition_shared::scenario::Scenario;
use std::path::Path;

/// A scenario from a file path, or one of the bundled scenarios by name.
pub fn load_scenario(arg: &str) -> Result<Scenario> {
    let p = Path::new(arg);
    if p.exists() {
        return Scenario::load(p).with_context(|| format!("loading scenario {arg}"));
    }
    Scenario::bundled(arg).with_context(|| {
        format!(
            "no scenario file `{arg}` and no bundled scenario of that name (bundled: {})",
            ignition_shared::scenario::BUNDLED.join(", ")
        )
    })
}

/// Writes JSON to a file, creating its directory.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
