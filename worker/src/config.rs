//! Worker settings, layered: defaults, a TOML file (`configs/worker.toml`),
//! environment variables `IGNITION_WORKER__<KEY>`, then command-line
//! overrides. A key that does not exist is an error at every layer.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

pub const ENV_PREFIX: &str = "IGNITION_WORKER__";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorkerConfig {
    /// Base URL of the server, e.g. `http://10.0.0.5:8080`.
    pub server: String,
    /// The server's worker token.
    pub token: String,
    /// Tasks solved at once; 0 = one per CPU core.
    pub threads: u32,
    /// Name in the server's records; empty = host name and process id.
    pub worker_id: String,
    /// First retry delay after a failed request, ms (doubles each time).
    pub backoff_initial_ms: u64,
    /// Largest retry delay, ms.
    pub backoff_max_ms: u64,
    /// Heartbeat period of a running task, ms (at most a third of the lease).
    pub heartbeat_interval_ms: u64,
    /// How long one claim waits on the server for work, ms.
    pub claim_wait_ms: u64,
    /// Timeout of one request beyond the claim wait, ms.
    pub request_timeout_ms: u64,
    /// After SIGTERM, running tasks get this long before they are cancelled
    /// and their leases released, s.
    pub shutdown_grace_seconds: u64,
}

impl Default for WorkerConfig {
    fn default() -> Self {
        WorkerConfig {
            server: "http://127.0.0.1:8080".into(),
            token: String::new(),
            threads: 0,
            worker_id: String::new(),
            backoff_initial_ms: 200,
            backoff_max_ms: 10_000,
            heartbeat_interval_ms: 5_000,
            claim_wait_ms: 10_000,
            request_timeout_ms: 30_000,
            shutdown_grace_seconds: 60,
        }
    }
}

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

impl WorkerConfig {
    /// Defaults, then `file`, then `IGNITION_WORKER__*` variables, then
    /// `overrides` (key, value) pairs as the CLI passes them.
    pub fn load(file: Option<&Path>, overrides: &[(String, String)]) -> Result<Self, ConfigError> {
        let config: WorkerConfig = load_layered(file, ENV_PREFIX, std::env::vars(), overrides)?;
        config.validate()?;
        Ok(config)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |key: &str, value: &str, reason: &str| ConfigError::Invalid {
            origin: "settings".into(),
            key: key.into(),
            value: value.into(),
            reason: reason.into(),
        };
        if !(self.server.starts_with("http://") || self.server.starts_with("https://")) {
            return Err(bad("server", &self.server, "must be an http:// URL"));
        }
        if self.token.is_empty() {
            return Err(bad("token", "", "must be set to the server's worker_token"));
        }
        for (key, v) in [
            ("backoff_initial_ms", self.backoff_initial_ms),
            ("backoff_max_ms", self.backoff_max_ms),
            ("heartbeat_interval_ms", self.heartbeat_interval_ms),
            ("request_timeout_ms", self.request_timeout_ms),
        ] {
            if v == 0 {
                return Err(bad(key, "0", "must be at least 1"));
            }
        }
        if self.backoff_max_ms < self.backoff_initial_ms {
            return Err(bad(
                "backoff_max_ms",
                &self.backoff_max_ms.to_string(),
                "must be at least backoff_initial_ms",
            ));
        }
        Ok(())
    }

    /// Threads to run: the setting, or the number of CPU cores for 0.
    pub fn effective_threads(&self) -> u32 {
        if self.threads > 0 {
            self.threads
        } else {
            std::thread::available_parallelism().map_or(1, |n| n.get() as u32)
        }
    }

    /// The worker id: the setting, or `HOST-PID`.
    pub fn effective_worker_id(&self) -> String {
        if !self.worker_id.is_empty() {
            return self.worker_id.clone();
        }
        let host = std::env::var("HOSTNAME")
            .ok()
            .or_else(|| std::fs::read_to_string("/etc/hostname").ok())
            .map(|h| h.trim().to_string())
            .filter(|h| !h.is_empty())
            .unwrap_or_else(|| "worker".into());
        format!("{host}-{}", std::process::id())
    }

    /// Delay before retry number `failures` (1-based), doubling and capped.
    pub fn backoff(&self, failures: u32) -> Duration {
        let factor = 1u64 << failures.saturating_sub(1).min(20);
        Duration::from_millis(
            self.backoff_initial_ms
                .saturating_mul(factor)
                .min(self.backoff_max_ms),
        )
    }

    pub fn server_url(&self, path: &str) -> String {
        format!("{}{path}", self.server.trim_end_matches('/'))
    }
}

/// Layers `file`, the variables of `env` starting with `env_prefix` and
/// `overrides` over `T::default()`; text values take the type of the
/// default they replace.
pub fn load_layered<T>(
    file: Option<&Path>,
    env_prefix: &str,
    env: impl Iterator<Item = (String, String)>,
    overrides: &[(String, String)],
) -> Result<T, ConfigError>
where
    T: Serialize + DeserializeOwned + Default,
{
    let internal = |reason: String| ConfigError::Invalid {
        origin: "settings".into(),
        key: String::new(),
        value: String::new(),
        reason,
    };
    let defaults = toml::Table::try_from(T::default()).map_err(|e| internal(e.to_string()))?;
    let mut merged = defaults.clone();
    if let Some(path) = file {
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
            if std::mem::discriminant(default) != std::mem::discriminant(&value) {
                return Err(ConfigError::Invalid {
                    origin,
                    key,
                    value: value.to_string(),
                    reason: format!("expected a {}", default.type_str()),
                });
            }
            merged.insert(key, value);
        }
    }
    let mut env_pairs: Vec<(String, String)> = env
        .filter_map(|(k, v)| {
            k.strip_prefix(env_prefix)
                .map(|key| (key.to_ascii_lowercase(), v))
        })
        .collect();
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
        .map_err(|e: toml::de::Error| internal(e.to_string()))
}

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

    #[test]
    fn layers_apply_in_order_and_typos_fail() {
        let dir =
            std::env::temp_dir().join(format!("ignition-worker-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("worker.toml");
        std::fs::write(&path, "threads = 3\ntoken = \"file\"\n").unwrap();
        let env = vec![("IGNITION_WORKER__THREADS".to_string(), "5".to_string())];
        let overrides = vec![("token".to_string(), "flag".to_string())];
        let c: WorkerConfig =
            load_layered(Some(&path), ENV_PREFIX, env.into_iter(), &overrides).unwrap();
        assert_eq!((c.threads, c.token.as_str()), (5, "flag"));
        let e = load_layered::<WorkerConfig>(
            None,
            ENV_PREFIX,
            std::iter::empty(),
            &[("thread".into(), "2".into())],
        )
        .unwrap_err();
        assert!(
            matches!(e, ConfigError::UnknownKey { ref key, .. } if key == "thread"),
            "{e}"
        );
        let e = load_layered::<WorkerConfig>(
            None,
            ENV_PREFIX,
            std::iter::empty(),
            &[("threads".into(), "x".into())],
        )
        .unwrap_err();
        assert!(
            matches!(e, ConfigError::Invalid { ref key, .. } if key == "threads"),
            "{e}"
        );
    }

    #[test]
    fn backoff_doubles_up_to_the_cap() {
        let c = WorkerConfig {
            backoff_initial_ms: 100,
            backoff_max_ms: 1000,
            ..WorkerConfig::default()
        };
        let delays: Vec<u64> = (1..=6).map(|n| c.backoff(n).as_millis() as u64).collect();
        assert_eq!(delays, [100, 200, 400, 800, 1000, 1000]);
        assert_eq!(c.backoff(200).as_millis(), 1000);
    }

    #[test]
    fn shipped_config_file_loads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/worker.toml");
        let c: WorkerConfig =
            load_layered(Some(&path), ENV_PREFIX, std::iter::empty(), &[]).unwrap();
        c.validate().unwrap();
    }
}
