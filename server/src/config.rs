//! Server settings, layered: built-in defaults, then a TOML file
//! (`configs/server.toml`), then environment variables
//! `IGNITION_SERVER__<KEY>` (key upper-cased), then command-line overrides.
//! Every key of the file can be set at every layer; a key that does not
//! exist is an error at every layer, so a typo never goes unnoticed.

pub use crate::auth::AuthMode;
pub use ignition_shared::config_layer::{load_layered, ConfigError};
use ignition_shared::config_layer::{read_secret_file, serialize_secret, ExposeSecret, Secret};
use ignition_shared::protocol::BuildInfo;
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// Prefix of the environment variables that override server settings.
pub const ENV_PREFIX: &str = "IGNITION_SERVER__";

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerConfig {
    /// Address the HTTP listener binds (port 0 picks a free port).
    pub bind: String,
    /// How clients authenticate: `keys` (API keys with roles, made with
    /// `ignition keys create`) or `none` (anyone on loopback reaches every
    /// job: the local demo; refused on any other address).
    pub auth: AuthMode,
    /// PEM certificate chain of HTTPS; with `tls_key_file`, the server
    /// speaks TLS only. Empty (with the key): plain HTTP, for loopback or
    /// behind a TLS-terminating proxy.
    pub tls_cert_file: PathBuf,
    /// PEM private key of `tls_cert_file` (PKCS#8, PKCS#1 or SEC1).
    pub tls_key_file: PathBuf,
    /// SQLite database file; created with its schema when missing.
    pub database: PathBuf,
    /// Bearer token workers must present on /v1/tasks routes (redacted in
    /// logs and `Debug`).
    #[serde(serialize_with = "serialize_secret")]
    pub worker_token: Secret,
    /// File holding the worker token (surrounding whitespace trimmed); when
    /// set, it replaces `worker_token`, so the secret need not be in the
    /// environment or on a command line.
    pub worker_token_file: PathBuf,
    /// Largest accepted request body, bytes; larger bodies get 413.
    pub body_limit_bytes: u64,
    /// How long a claimed task stays leased without a heartbeat, s.
    pub lease_seconds: u64,
    /// Claims of one task before it is declared dead (jobs may override).
    pub max_attempts: u32,
    /// Outstanding tasks per job = factor x capacity of connected workers.
    pub outstanding_factor: u32,
    /// A worker counts as connected this long after its last request, s.
    pub worker_timeout_seconds: u64,
    /// Period of the expired-lease sweeper, ms.
    pub sweep_interval_ms: u64,
    /// Longest a claim may wait for work before answering empty, ms.
    pub max_claim_wait_ms: u64,
    /// Read-only connections beside the single writer.
    pub reader_connections: u32,
    /// Largest `iterations` a job may ask for.
    pub max_iterations: u64,
    /// Per client key (admins exempt): queued and running jobs at once.
    pub quota_running_jobs: u64,
    /// Per client key (admins exempt): largest `iterations` of one job.
    pub quota_iterations_per_job: u64,
    /// Per client key (admins exempt): tasks its queued and running jobs
    /// have yet to finish, this submission included.
    pub quota_queued_iterations: u64,
    /// How long a key found in the database is trusted without looking it
    /// up again, ms: a revocation written by `ignition keys revoke` takes
    /// effect within it (one over the API at once). 0: look up every
    /// request.
    pub key_cache_ms: u64,
    /// Per client key: requests per second, sustained (429 beyond, with
    /// Retry-After).
    pub rate_limit_per_second: u32,
    /// Per client key: requests allowed in a burst above the rate.
    pub rate_limit_burst: u32,
    /// How often a watched job is read for its event streams, ms.
    pub event_interval_ms: u64,
    /// Largest page size of list endpoints.
    pub max_page_size: u64,
    /// This server's build (`GET /v1/version`; workers must match its work
    /// protocol and results model). Not configurable: the binary sets its
    /// commit.
    #[serde(skip)]
    pub build: BuildInfo,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            bind: "127.0.0.1:8080".into(),
            auth: AuthMode::Keys,
            tls_cert_file: PathBuf::new(),
            tls_key_file: PathBuf::new(),
            database: PathBuf::from("ignition.sqlite"),
            worker_token: Secret::default(),
            worker_token_file: PathBuf::new(),
            body_limit_bytes: 8 * 1024 * 1024,
            lease_seconds: 60,
            max_attempts: 3,
            outstanding_factor: 2,
            worker_timeout_seconds: 30,
            sweep_interval_ms: 1000,
            max_claim_wait_ms: 30_000,
            reader_connections: 4,
            max_iterations: 1_000_000,
            quota_running_jobs: 20,
            quota_iterations_per_job: 100_000,
            quota_queued_iterations: 1_000_000,
            key_cache_ms: 1000,
            rate_limit_per_second: 50,
            rate_limit_burst: 100,
            event_interval_ms: 500,
            max_page_size: 10_000,
            build: BuildInfo::library(),
        }
    }
}

impl ServerConfig {
    /// Defaults, then `file`, then `IGNITION_SERVER__*` variables, then
    /// `overrides` (key, value) pairs as the CLI passes them.
    pub fn load(file: Option<&Path>, overrides: &[(String, String)]) -> Result<Self, ConfigError> {
        let mut config: ServerConfig = load_layered(file, ENV_PREFIX, std::env::vars(), overrides)?;
        config.read_token_file()?;
        config.validate()?;
        Ok(config)
    }

    /// If `worker_token_file` is set, reads the token from it (trimmed).
    pub fn read_token_file(&mut self) -> Result<(), ConfigError> {
        if let Some(token) = read_secret_file("worker_token_file", &self.worker_token_file)? {
            self.worker_token = token;
        }
        Ok(())
    }

    pub fn bind_addr(&self) -> Result<SocketAddr, ConfigError> {
        self.bind
            .parse()
            .map_err(|e: std::net::AddrParseError| ConfigError::Invalid {
                origin: "settings".into(),
                key: "bind".into(),
                value: self.bind.clone(),
                reason: e.to_string(),
            })
    }

    /// True when a TLS certificate and key are set.
    pub fn tls_enabled(&self) -> bool {
        !self.tls_cert_file.as_os_str().is_empty()
    }

    /// `https` with TLS, else `http`.
    pub fn scheme(&self) -> &'static str {
        if self.tls_enabled() {
            "https"
        } else {
            "http"
        }
    }

    /// Checks the values no type can express.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |key: &str, value: String, reason: &str| ConfigError::Invalid {
            origin: "settings".into(),
            key: key.into(),
            value,
            reason: reason.into(),
        };
        let addr = self.bind_addr()?;
        if self.auth == AuthMode::None && !addr.ip().is_loopback() {
            return Err(bad(
                "auth",
                "none".into(),
                &format!(
                    "is for the local demo only: with bind = {} anyone who can reach the server reaches every job; use auth = \"keys\" (ignition keys create), or bind to 127.0.0.1",
                    self.bind
                ),
            ));
        }
        match (
            self.tls_cert_file.as_os_str().is_empty(),
            self.tls_key_file.as_os_str().is_empty(),
        ) {
            (true, false) => {
                return Err(bad(
                    "tls_cert_file",
                    String::new(),
                    "must be set with tls_key_file: HTTPS needs the certificate and its key",
                ))
            }
            (false, true) => {
                return Err(bad(
                    "tls_key_file",
                    String::new(),
                    "must be set with tls_cert_file: HTTPS needs the certificate and its key",
                ))
            }
            _ => {}
        }
        if self.worker_token.expose_secret().is_empty() {
            return Err(bad(
                "worker_token",
                String::new(),
                "must be set: workers authenticate with it",
            ));
        }
        let positive = [
            ("body_limit_bytes", self.body_limit_bytes),
            ("lease_seconds", self.lease_seconds),
            ("max_attempts", self.max_attempts as u64),
            ("outstanding_factor", self.outstanding_factor as u64),
            ("worker_timeout_seconds", self.worker_timeout_seconds),
            ("sweep_interval_ms", self.sweep_interval_ms),
            ("reader_connections", self.reader_connections as u64),
            ("max_iterations", self.max_iterations),
            ("quota_running_jobs", self.quota_running_jobs),
            ("quota_iterations_per_job", self.quota_iterations_per_job),
            ("quota_queued_iterations", self.quota_queued_iterations),
            ("rate_limit_per_second", self.rate_limit_per_second as u64),
            ("rate_limit_burst", self.rate_limit_burst as u64),
            ("max_page_size", self.max_page_size),
            ("event_interval_ms", self.event_interval_ms),
        ];
        for (key, v) in positive {
            if v == 0 {
                return Err(bad(key, "0".into(), "must be at least 1"));
            }
        }
        if self.database.as_os_str().is_empty() {
            return Err(bad("database", String::new(), "must name a file"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_file(name: &str, text: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("ignition-config-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("server.toml");
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn layers_apply_in_order_file_env_overrides() {
        let path = temp_file(
            "order",
            "lease_seconds = 10\nmax_attempts = 5\nworker_token = \"file\"\n",
        );
        let env = vec![
            ("IGNITION_SERVER__MAX_ATTEMPTS".to_string(), "7".to_string()),
            (
                "IGNITION_SERVER__WORKER_TOKEN".to_string(),
                "env".to_string(),
            ),
            ("UNRELATED".to_string(), "x".to_string()),
        ];
        let overrides = vec![("worker-token".to_string(), "flag".to_string())];
        let c: ServerConfig =
            load_layered(Some(&path), ENV_PREFIX, env.into_iter(), &overrides).unwrap();
        assert_eq!(c.lease_seconds, 10);
        assert_eq!(c.max_attempts, 7);
        assert_eq!(c.worker_token.expose_secret(), "flag");
        assert_eq!(c.body_limit_bytes, ServerConfig::default().body_limit_bytes);
    }

    #[test]
    fn unknown_and_mistyped_keys_are_errors() {
        let path = temp_file("unknown", "lease_secs = 10\n");
        let e = load_layered::<ServerConfig>(Some(&path), ENV_PREFIX, std::iter::empty(), &[])
            .unwrap_err();
        assert!(
            matches!(e, ConfigError::UnknownKey { ref key, .. } if key == "lease_secs"),
            "{e}"
        );
        let path = temp_file("mistyped", "lease_seconds = \"ten\"\n");
        let e = load_layered::<ServerConfig>(Some(&path), ENV_PREFIX, std::iter::empty(), &[])
            .unwrap_err();
        assert!(
            matches!(e, ConfigError::Invalid { ref key, .. } if key == "lease_seconds"),
            "{e}"
        );
        let env = vec![(
            "IGNITION_SERVER__LEASE_SECONDS".to_string(),
            "-3".to_string(),
        )];
        let e = load_layered::<ServerConfig>(None, ENV_PREFIX, env.into_iter(), &[]).unwrap_err();
        assert!(
            matches!(e, ConfigError::Invalid { ref value, .. } if value == "-3"),
            "{e}"
        );
    }

    #[test]
    fn validation_requires_token_and_positive_values() {
        let mut c = ServerConfig::default();
        assert!(c.validate().is_err(), "an empty token must be refused");
        c.worker_token = "t".into();
        c.validate().unwrap();
        let shown = format!("{c:?}");
        assert!(!shown.contains("worker_token: \"t\""), "{shown}");
        c.lease_seconds = 0;
        assert!(
            matches!(c.validate(), Err(ConfigError::Invalid { ref key, .. }) if key == "lease_seconds")
        );
    }

    #[test]
    fn tls_needs_the_certificate_and_its_key_together() {
        let base = ServerConfig {
            worker_token: "t".into(),
            ..ServerConfig::default()
        };
        assert_eq!(base.scheme(), "http");
        let only_cert = ServerConfig {
            tls_cert_file: "server.crt".into(),
            ..base.clone()
        };
        assert!(
            matches!(only_cert.validate(), Err(ConfigError::Invalid { ref key, .. }) if key == "tls_key_file")
        );
        let only_key = ServerConfig {
            tls_key_file: "server.key".into(),
            ..base.clone()
        };
        assert!(
            matches!(only_key.validate(), Err(ConfigError::Invalid { ref key, .. }) if key == "tls_cert_file")
        );
        let both = ServerConfig {
            tls_key_file: "server.key".into(),
            ..only_cert
        };
        both.validate().unwrap();
        assert_eq!(both.scheme(), "https");
    }

    #[test]
    fn the_worker_token_comes_from_its_file_and_never_shows() {
        let dir = temp_file("token-file", "").parent().unwrap().to_path_buf();
        let secret = dir.join("worker-token");
        std::fs::write(&secret, "  s3cret-from-file\n").unwrap();
        let overrides = vec![
            ("worker-token".to_string(), "from-flag".to_string()),
            (
                "worker-token-file".to_string(),
                secret.display().to_string(),
            ),
        ];
        let mut c: ServerConfig =
            load_layered(None, ENV_PREFIX, std::iter::empty(), &overrides).unwrap();
        c.read_token_file().unwrap();
        assert_eq!(c.worker_token.expose_secret(), "s3cret-from-file");
        let shown = format!("{c:?}");
        assert!(!shown.contains("s3cret"), "the token shows: {shown}");
        std::fs::write(&secret, "\n").unwrap();
        let e = c.read_token_file().unwrap_err();
        assert!(
            matches!(e, ConfigError::Invalid { ref key, .. } if key == "worker_token_file"),
            "{e}"
        );
    }

    #[test]
    fn no_authentication_is_refused_off_loopback() {
        let mut c = ServerConfig {
            worker_token: "t".into(),
            auth: AuthMode::None,
            ..ServerConfig::default()
        };
        c.validate().unwrap();
        c.bind = "[::1]:0".into();
        c.validate().unwrap();
        c.bind = "0.0.0.0:8080".into();
        let e = c.validate().unwrap_err();
        assert!(
            matches!(e, ConfigError::Invalid { ref key, .. } if key == "auth"),
            "{e}"
        );
        assert!(e.to_string().contains("local demo only"), "{e}");
        c.auth = AuthMode::Keys;
        c.validate().unwrap();
    }

    #[test]
    fn shipped_config_file_loads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/server.toml");
        let c: ServerConfig =
            load_layered(Some(&path), ENV_PREFIX, std::iter::empty(), &[]).unwrap();
        assert_eq!(c.lease_seconds, ServerConfig::default().lease_seconds);
    }
}
