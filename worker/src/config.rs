//! Worker settings, layered: defaults, a TOML file (`configs/worker.toml`),
//! environment variables `IGNITION_WORKER__<KEY>`, then command-line
//! overrides. A key that does not exist is an error at every layer.

pub use ignition_shared::config_layer::{load_layered, ConfigError};
use ignition_shared::config_layer::{read_secret_file, serialize_secret, ExposeSecret, Secret};
use ignition_shared::protocol::BuildInfo;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

pub const ENV_PREFIX: &str = "IGNITION_WORKER__";

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorkerConfig {
    /// Base URL of the server, e.g. `http://10.0.0.5:8080`.
    pub server: String,
    /// The server's worker token (redacted in logs and `Debug`).
    #[serde(serialize_with = "serialize_secret")]
    pub token: Secret,
    /// File holding the token (surrounding whitespace trimmed); when set, it
    /// replaces `token`, so the secret need not be on a command line.
    pub token_file: PathBuf,
    /// PEM file of the private CA that signed the server's certificate; the
    /// worker then trusts that CA alone. Empty: the system's roots. Only
    /// with an https:// server.
    pub ca_file: PathBuf,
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
    /// Stop by itself (as on SIGTERM) after this long without a task, s;
    /// 0 = never. For batch schedulers, so that workers give their
    /// allocation back once the queue is empty.
    pub idle_exit_seconds: u64,
    /// This worker's build, sent with each claim and result. Not
    /// configurable: the binary sets its commit.
    #[serde(skip)]
    pub build: BuildInfo,
}

impl Default for WorkerConfig {
    fn default() -> Self {
        WorkerConfig {
            server: "http://127.0.0.1:8080".into(),
            token: Secret::default(),
            token_file: PathBuf::new(),
            ca_file: PathBuf::new(),
            threads: 0,
            worker_id: String::new(),
            backoff_initial_ms: 200,
            backoff_max_ms: 10_000,
            heartbeat_interval_ms: 5_000,
            claim_wait_ms: 10_000,
            request_timeout_ms: 30_000,
            shutdown_grace_seconds: 60,
            idle_exit_seconds: 0,
            build: BuildInfo::library(),
        }
    }
}

impl WorkerConfig {
    /// Defaults, then `file`, then `IGNITION_WORKER__*` variables, then
    /// `overrides` (key, value) pairs as the CLI passes them.
    pub fn load(file: Option<&Path>, overrides: &[(String, String)]) -> Result<Self, ConfigError> {
        let mut config: WorkerConfig = load_layered(file, ENV_PREFIX, std::env::vars(), overrides)?;
        config.read_token_file()?;
        config.validate()?;
        Ok(config)
    }

    /// If `token_file` is set, reads the token from it (trimmed) into `token`.
    pub fn read_token_file(&mut self) -> Result<(), ConfigError> {
        if let Some(token) = read_secret_file("token_file", &self.token_file)? {
            self.token = token;
        }
        Ok(())
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |key: &str, value: &str, reason: &str| ConfigError::Invalid {
            origin: "settings".into(),
            key: key.into(),
            value: value.into(),
            reason: reason.into(),
        };
        if !(self.server.starts_with("http://") || self.server.starts_with("https://")) {
            return Err(bad(
                "server",
                &self.server,
                "must be an http:// or https:// URL",
            ));
        }
        if !self.ca_file.as_os_str().is_empty() && !self.server.starts_with("https://") {
            return Err(bad(
                "ca_file",
                &self.ca_file.display().to_string(),
                "is only used to verify an https:// server; server is not one",
            ));
        }
        if self.token.expose_secret().is_empty() {
            return Err(bad(
                "token",
                "",
                "must be set to the server's worker_token (or token_file to a file holding it)",
            ));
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
        assert_eq!((c.threads, c.token.expose_secret()), (5, "flag"));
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
    fn token_file_replaces_the_token_trimmed() {
        let dir =
            std::env::temp_dir().join(format!("ignition-worker-token-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("token");
        std::fs::write(&path, "  s3cret\n").unwrap();
        let overrides = vec![
            ("token".to_string(), "from-flag".to_string()),
            ("token-file".to_string(), path.display().to_string()),
        ];
        let mut c: WorkerConfig =
            load_layered(None, ENV_PREFIX, std::iter::empty(), &overrides).unwrap();
        c.read_token_file().unwrap();
        assert_eq!(c.token.expose_secret(), "s3cret");
        let shown = format!("{c:?}");
        assert!(!shown.contains("s3cret"), "the token shows: {shown}");
        c.validate().unwrap();

        let env = vec![("IGNITION_WORKER__TOKEN".to_string(), "from-env".to_string())];
        let mut c: WorkerConfig = load_layered(None, ENV_PREFIX, env.into_iter(), &[]).unwrap();
        c.read_token_file().unwrap();
        assert_eq!(
            c.token.expose_secret(),
            "from-env",
            "without a token file the token stays"
        );

        std::fs::write(&path, "\n \n").unwrap();
        let mut c = WorkerConfig {
            token_file: path.clone(),
            ..WorkerConfig::default()
        };
        let e = c.read_token_file().unwrap_err();
        assert!(
            matches!(e, ConfigError::Invalid { ref key, .. } if key == "token_file"),
            "{e}"
        );
        let mut c = WorkerConfig {
            token_file: dir.join("missing"),
            ..WorkerConfig::default()
        };
        assert!(c.read_token_file().is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_ca_file_needs_an_https_server() {
        let c = WorkerConfig {
            token: "t".into(),
            ca_file: "ca.pem".into(),
            ..WorkerConfig::default()
        };
        assert!(
            matches!(c.validate(), Err(ConfigError::Invalid { ref key, .. }) if key == "ca_file")
        );
        let https = WorkerConfig {
            server: "https://ignition.example:8443".into(),
            ..c
        };
        https.validate().unwrap();
        let ftp = WorkerConfig {
            server: "ftp://ignition.example".into(),
            ca_file: Default::default(),
            ..https
        };
        assert!(
            matches!(ftp.validate(), Err(ConfigError::Invalid { ref key, .. }) if key == "server")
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
