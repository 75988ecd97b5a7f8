//! Layered settings, as the server and the worker load them: built-in
//! defaults, then a TOML file, then environment variables `<PREFIX><KEY>`
//! (key upper-cased), then command-line overrides. Every key of the
//! settings can be set at every layer; a key that does not exist is an error
//! at every layer, so a typo never goes unnoticed. Text from the environment
//! and the command line takes the type of the default it replaces.

use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A secret setting (a token): redacted in `Debug` output and so in logs,
/// zeroed when dropped (the `secrecy` crate). It loads from the layers like
/// any key, or from a file named by the matching `*_file` key
/// ([`read_secret_file`]), so that it need not be on a command line.
pub type Secret = secrecy::SecretString;

pub use secrecy::ExposeSecret;

/// serde `serialize_with` of a [`Secret`]: the layering serializes the
/// defaults (empty), and tests write settings files on purpose.
pub fn serialize_secret<S: serde::Serializer>(secret: &Secret, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(secret.expose_secret())
}

/// The secret in the file at `path` (surrounding whitespace trimmed), for
/// the setting `key` (a `*_file` key); `None` when `path` is empty.
pub fn read_secret_file(key: &str, path: &Path) -> Result<Option<Secret>, ConfigError> {
    if path.as_os_str().is_empty() {
        return Ok(None);
    }
    let invalid = |reason: String| ConfigError::Invalid {
        origin: "settings".into(),
        key: key.into(),
        value: path.display().to_string(),
        reason,
    };
    let text =
        std::fs::read_to_string(path).map_err(|e| invalid(format!("cannot read it: {e}")))?;
    let secret = text.trim();
    if secret.is_empty() {
        return Err(invalid("the file is empty".into()));
    }
    Ok(Some(Secret::from(secret)))
}

/// Why settings cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config file {path} is not valid TOML: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{origin}: unknown setting `{key}`")]
    UnknownKey { origin: String, key: String },
    #[error("{origin}: setting `{key}` = `{value}`: {reason}")]
    Invalid {
        origin: String,
        key: String,
        value: String,
        reason: String,
    },
}

/// Layers `file`, the variables of `env` whose names start with
/// `env_prefix`, and `overrides` (key, value) pairs as a command line gives
/// them (`-` in a key reads as `_`) over `T::default()`, in that order.
pub fn load_layered<T>(
    file: Option<&Path>,
    env_prefix: &str,
    env: impl Iterator<Item = (String, String)>,
    overrides: &[(String, String)],
) -> Result<T, ConfigError>
where
    T: Serialize + DeserializeOwned + Default,
{
    let internal = |origin: &str, reason: String| ConfigError::Invalid {
        origin: origin.into(),
        key: String::new(),
        value: String::new(),
        reason,
    };
    let defaults =
        toml::Table::try_from(T::default()).map_err(|e| internal("defaults", e.to_string()))?;
    let mut merged = defaults.clone();
    if let Some(path) = file {
        merge_file(&defaults, &mut merged, path)?;
    }
    let mut env_pairs: Vec<(String, String)> = env
        .filter_map(|(k, v)| {
            k.strip_prefix(env_prefix)
                .map(|key| (key.to_ascii_lowercase(), v))
        })
        .collect();
    // Sorted, so that which of two spellings wins never depends on the
    // order the process environment happens to list them in.
    env_pairs.sort();
    for (key, value) in env_pairs {
        let origin = format!(
            "environment variable {env_prefix}{}",
            key.to_ascii_uppercase()
        );
        set_typed(&defaults, &mut merged, &origin, &key, &value)?;
    }
    for (key, value) in overrides {
        set_typed(
            &defaults,
            &mut merged,
            "command line",
            &key.replace('-', "_"),
            value,
        )?;
    }
    toml::Value::Table(merged)
        .try_into()
        .map_err(|e: toml::de::Error| internal("settings", e.to_string()))
}

fn merge_file(
    defaults: &toml::Table,
    merged: &mut toml::Table,
    path: &Path,
) -> Result<(), ConfigError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    for (key, value) in table {
        let Some(default) = defaults.get(&key) else {
            return Err(ConfigError::UnknownKey { origin, key });
        };
        let value = match (default, value) {
            // `x = 2` where a number is expected means 2.0.
            (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
            (default, value)
                if std::mem::discriminant(default) != std::mem::discriminant(&value) =>
            {
                return Err(ConfigError::Invalid {
                    origin,
                    key,
                    value: value.to_string(),
                    reason: format!("expected a {}", default.type_str()),
                });
            }
            (_, value) => value,
        };
        merged.insert(key, value);
    }
    Ok(())
}

/// Sets `key` from text, typed like its default.
fn set_typed(
    defaults: &toml::Table,
    merged: &mut toml::Table,
    origin: &str,
    key: &str,
    value: &str,
) -> Result<(), ConfigError> {
    let Some(default) = defaults.get(key) else {
        return Err(ConfigError::UnknownKey {
            origin: origin.into(),
            key: key.into(),
        });
    };
    let invalid = |reason: String| ConfigError::Invalid {
        origin: origin.into(),
        key: key.into(),
        value: value.into(),
        reason,
    };
    let typed = match default {
        toml::Value::String(_) => toml::Value::String(value.into()),
        // Every integer setting is a count or a duration: never negative.
        toml::Value::Integer(_) => toml::Value::Integer(
            value
                .trim()
                .parse::<u64>()
                .map(|v| v.min(i64::MAX as u64) as i64)
                .map_err(|e| invalid(format!("expected a non-negative integer: {e}")))?,
        ),
        toml::Value::Float(_) => {
            let v: f64 = value
                .trim()
                .parse()
                .map_err(|e: std::num::ParseFloatError| {
                    invalid(format!("expected a number: {e}"))
                })?;
            if !v.is_finite() {
                return Err(invalid("expected a finite number".into()));
            }
            toml::Value::Float(v)
        }
        toml::Value::Boolean(_) => toml::Value::Boolean(match value.trim() {
            "true" | "1" | "yes" => true,
            "false" | "0" | "no" => false,
            _ => return Err(invalid("expected true or false".into())),
        }),
        other => {
            return Err(invalid(format!(
                "a {} cannot be set from text",
                other.type_str()
            )))
        }
    };
    merged.insert(key.into(), typed);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Settings {
        name: String,
        count: u32,
        ratio: f64,
        enabled: bool,
        tags: Vec<String>,
    }

    impl Default for Settings {
        fn default() -> Self {
            Settings {
                name: "default".into(),
                count: 3,
                ratio: 0.5,
                enabled: false,
                tags: vec!["a".into()],
            }
        }
    }

    const PREFIX: &str = "TEST_LAYER__";

    fn file(name: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "ignition-config-layer-{}-{name}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("settings.toml");
        std::fs::write(&path, text).unwrap();
        path
    }

    fn env(pairs: &[(&str, &str)]) -> impl Iterator<Item = (String, String)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect::<Vec<_>>()
            .into_iter()
    }

    fn load(
        path: Option<&Path>,
        vars: &[(&str, &str)],
        flags: &[(&str, &str)],
    ) -> Result<Settings, ConfigError> {
        let flags: Vec<(String, String)> = flags
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        load_layered(path, PREFIX, env(vars), &flags)
    }

    #[test]
    fn nothing_set_gives_the_defaults() {
        assert_eq!(load(None, &[], &[]).unwrap(), Settings::default());
    }

    #[test]
    fn later_layers_win_key_by_key() {
        let path = file("order", "name = \"file\"\ncount = 5\nratio = 0.25\n");
        let s = load(
            Some(&path),
            &[
                ("TEST_LAYER__COUNT", "7"),
                ("TEST_LAYER__NAME", "env"),
                ("UNRELATED", "x"),
            ],
            &[("name", "flag")],
        )
        .unwrap();
        assert_eq!(
            s,
            Settings {
                name: "flag".into(),
                count: 7,
                ratio: 0.25,
                enabled: false,
                tags: vec!["a".into()],
            }
        );
    }

    #[test]
    fn text_takes_the_type_of_the_default() {
        let s = load(
            None,
            &[
                ("TEST_LAYER__RATIO", " 1.5e-1 "),
                ("TEST_LAYER__ENABLED", "yes"),
            ],
            &[("count", "12")],
        )
        .unwrap();
        assert_eq!((s.ratio, s.enabled, s.count), (0.15, true, 12));
        let s = load(None, &[], &[("enabled", "0"), ("ratio", "2")]).unwrap();
        assert_eq!((s.enabled, s.ratio), (false, 2.0));
    }

    #[test]
    fn an_integer_in_the_file_reads_as_a_number() {
        let path = file("int-float", "ratio = 2\n");
        assert_eq!(load(Some(&path), &[], &[]).unwrap().ratio, 2.0);
    }

    #[test]
    fn dashes_in_command_line_keys_read_as_underscores() {
        #[derive(Debug, Default, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        struct Long {
            worker_token: String,
        }
        let flags = vec![("worker-token".to_string(), "t".to_string())];
        let s: Long = load_layered(None, PREFIX, std::iter::empty(), &flags).unwrap();
        assert_eq!(s.worker_token, "t");
    }

    #[test]
    fn unknown_keys_are_errors_at_every_layer() {
        let path = file("unknown", "cuont = 1\n");
        let cases = [
            load(Some(&path), &[], &[]),
            load(None, &[("TEST_LAYER__CUONT", "1")], &[]),
            load(None, &[], &[("cuont", "1")]),
        ];
        for e in cases {
            let e = e.unwrap_err();
            assert!(
                matches!(e, ConfigError::UnknownKey { ref key, .. } if key == "cuont"),
                "{e}"
            );
        }
    }

    #[test]
    fn mistyped_values_name_key_value_and_origin() {
        let path = file("mistyped", "count = \"ten\"\n");
        match load(Some(&path), &[], &[]).unwrap_err() {
            ConfigError::Invalid {
                origin, key, value, ..
            } => {
                assert_eq!(origin, path.display().to_string());
                assert_eq!((key.as_str(), value.as_str()), ("count", "\"ten\""));
            }
            e => panic!("{e}"),
        }
        match load(None, &[("TEST_LAYER__COUNT", "-3")], &[]).unwrap_err() {
            ConfigError::Invalid {
                origin, key, value, ..
            } => {
                assert_eq!(origin, "environment variable TEST_LAYER__COUNT");
                assert_eq!((key.as_str(), value.as_str()), ("count", "-3"));
            }
            e => panic!("{e}"),
        }
        for (key, value) in [("ratio", "fast"), ("ratio", "NaN"), ("enabled", "maybe")] {
            let e = load(None, &[], &[(key, value)]).unwrap_err();
            assert!(
                matches!(e, ConfigError::Invalid { ref origin, key: ref k, value: ref v, .. }
                    if origin == "command line" && k == key && v == value),
                "{e}"
            );
        }
        // A list cannot be written as text; the file can still set it.
        let e = load(None, &[], &[("tags", "b")]).unwrap_err();
        assert!(
            matches!(e, ConfigError::Invalid { ref key, .. } if key == "tags"),
            "{e}"
        );
        let path = file("list", "tags = [\"b\", \"c\"]\n");
        assert_eq!(load(Some(&path), &[], &[]).unwrap().tags, ["b", "c"]);
    }

    #[test]
    fn unreadable_and_malformed_files_are_errors() {
        let missing = std::env::temp_dir().join("ignition-config-layer-no-such-file.toml");
        assert!(matches!(
            load(Some(&missing), &[], &[]),
            Err(ConfigError::Read { .. })
        ));
        let path = file("malformed", "count = \n");
        assert!(matches!(
            load(Some(&path), &[], &[]),
            Err(ConfigError::Parse { .. })
        ));
    }
}
