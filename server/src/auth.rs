//! Who is calling, and what they may do: API keys with roles, checked per
//! route at the access level the route table gives it.
//!
//! - Client keys (`read`, `submit`, `admin`) reach the job routes; a
//!   non-admin key sees only the jobs it made (another's job is 404, so
//!   ids cannot be probed). Worker credentials (the configured
//!   `worker_token`, or keys of role `worker`, several and revocable one
//!   at a time) reach only the work protocol and the scenarios it fetches.
//! - A key is `ign_` + its public id + `_` + a secret of 244 random bits
//!   (two v4 UUIDs), shown once and stored as its SHA-256. A fast digest
//!   is enough for a secret of that entropy; slow password hashes exist for
//!   guessable ones.
//! - A key found in the database is remembered for `key_cache_ms` (default
//!   1 s): looking it up on every request cost the queue a third of its
//!   throughput (BENCHMARKS.md, "Keys and TLS"). A revocation over the API
//!   takes effect at the next request; one written to the database by
//!   `ignition keys revoke` within `key_cache_ms` (0: at the next request,
//!   at that cost). Unknown tokens are never remembered, so they cannot
//!   fill the memory. A `HashMap` behind a mutex is enough for a team's
//!   handful of keys; a cache crate would add eviction policies nothing
//!   here needs.
//! - `auth = "none"` (the local demo) lets every caller reach every job;
//!   the server refuses it on an address other than loopback.

use crate::http::error::{ApiError, ApiResult};
use crate::http::ApiContext;
use crate::store::{now_ms, rfc3339};
use axum::extract::{Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use ignition_shared::bundle::sha256_hex;
use ignition_shared::config_layer::ExposeSecret;
use ignition_shared::protocol::{ApiKey, KeyCreated, KeyRole};
use serde::{Deserialize, Serialize};
use sqlx::SqliteConnection;

/// How clients authenticate (`auth` in the settings).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AuthMode {
    /// API keys (the default).
    #[default]
    Keys,
    /// No client authentication: loopback only, for the local demo.
    None,
}

/// What a route needs of its caller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Anyone (health, metrics, version, the API document).
    Public,
    /// A worker credential.
    Worker,
    /// A client key of at least this role.
    Client(KeyRole),
    /// A client key of at least `read`, or a worker credential.
    ClientOrWorker,
}

/// The authenticated caller, in the request's extensions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    /// The key's public id; `None` for `auth = "none"` and the configured
    /// worker token.
    pub key_id: Option<String>,
    /// `None` for `auth = "none"`: every job is reachable.
    pub role: Option<KeyRole>,
}

impl Caller {
    /// Reaches every job: an admin key, or no authentication.
    pub fn sees_all(&self) -> bool {
        self.role.is_none_or(|r| r == KeyRole::Admin)
    }

    /// The owner recorded on the jobs this caller makes.
    pub fn owner(&self) -> Option<&str> {
        self.key_id.as_deref()
    }

    /// Whether this caller may reach a job owned by `owner`.
    pub fn may_reach(&self, owner: Option<&str>) -> bool {
        self.sees_all() || (self.key_id.is_some() && owner == self.key_id.as_deref())
    }
}

/// Compares in time independent of where the strings differ.
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// A stored key that is not revoked.
#[derive(sqlx::FromRow, Clone)]
struct KeyRow {
    id: String,
    role: KeyRole,
}

/// Keys found recently, by the SHA-256 of their secret, with when they
/// were found (see the module doc).
pub struct KeyCache {
    ttl: std::time::Duration,
    found: std::sync::Mutex<std::collections::HashMap<String, (KeyRow, std::time::Instant)>>,
    /// Revocations through this server so far: a lookup that began before
    /// one does not keep what it read.
    revocations: std::sync::atomic::AtomicU64,
}

impl KeyCache {
    pub fn new(ttl_ms: u64) -> KeyCache {
        KeyCache {
            ttl: std::time::Duration::from_millis(ttl_ms),
            found: Default::default(),
            revocations: Default::default(),
        }
    }

    fn get(&self, digest: &str) -> Option<KeyRow> {
        let found = self.found.lock().expect("key cache lock");
        found
            .get(digest)
            .filter(|(_, at)| at.elapsed() < self.ttl)
            .map(|(key, _)| key.clone())
    }

    fn revocations(&self) -> u64 {
        self.revocations.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// Keeps `key`, read when [`Self::revocations`] was `seen`, unless a
    /// revocation came since.
    fn put(&self, digest: String, key: KeyRow, seen: u64) {
        if self.ttl.is_zero() {
            return;
        }
        let mut found = self.found.lock().expect("key cache lock");
        if self.revocations() != seen {
            return;
        }
        let ttl = self.ttl;
        found.retain(|_, (_, at)| at.elapsed() < ttl);
        found.insert(digest, (key, std::time::Instant::now()));
    }

    /// Forgets key `id` (revoked through this server).
    pub fn forget(&self, id: &str) {
        let mut found = self.found.lock().expect("key cache lock");
        self.revocations
            .fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        found.retain(|_, (key, _)| key.id != id);
    }
}

async fn lookup(ctx: &ApiContext, token: &str) -> ApiResult<Option<KeyRow>> {
    if !token.starts_with(KEY_PREFIX) {
        return Ok(None);
    }
    let digest = sha256_hex(token.as_bytes());
    if let Some(key) = ctx.key_cache.get(&digest) {
        return Ok(Some(key));
    }
    let seen = ctx.key_cache.revocations();
    let key: Option<KeyRow> = sqlx::query_as(
        "SELECT id, role FROM api_keys WHERE secret_sha256 = ? AND revoked_at IS NULL",
    )
    .bind(&digest)
    .fetch_optional(&ctx.store.reader)
    .await?;
    if let Some(key) = &key {
        ctx.key_cache.put(digest, key.clone(), seen);
    }
    Ok(key)
}

/// Who presents `token` to a route of `access`, or why not.
async fn caller(ctx: &ApiContext, access: Access, token: Option<&str>) -> ApiResult<Caller> {
    let worker_token = ctx.config.worker_token.expose_secret();
    let is_worker_token =
        |t: &str| !worker_token.is_empty() && same_secret(t.as_bytes(), worker_token.as_bytes());
    let anonymous = Caller {
        key_id: None,
        role: None,
    };
    let clients_open = ctx.config.auth == AuthMode::None;
    match access {
        Access::Public => return Ok(anonymous),
        Access::Client(_) | Access::ClientOrWorker if clients_open => return Ok(anonymous),
        _ => {}
    }
    let token = token.ok_or(ApiError::Unauthorized)?;
    if is_worker_token(token) {
        return match access {
            Access::Worker | Access::ClientOrWorker => Ok(Caller {
                key_id: None,
                role: Some(KeyRole::Worker),
            }),
            _ => Err(ApiError::Forbidden(
                "the worker token reaches the work protocol only".into(),
            )),
        };
    }
    let key = lookup(ctx, token).await?.ok_or(ApiError::Unauthorized)?;
    let allowed = match access {
        Access::Public => true,
        Access::Worker => key.role == KeyRole::Worker,
        Access::Client(needed) => key.role.allows(needed),
        Access::ClientOrWorker => true,
    };
    if !allowed {
        let needs = match access {
            Access::Worker => "a worker credential".to_string(),
            Access::Client(needed) => format!("a client key of role {needed} or above"),
            _ => unreachable!("allowed above"),
        };
        return Err(ApiError::Forbidden(format!(
            "key {} has role {}; this route needs {needs}",
            key.id, key.role
        )));
    }
    if key.role != KeyRole::Worker {
        if let Err(wait) = ctx.rate_limits.check_key(&key.id) {
            // The limiter's own clock: its instants are the ones `wait` knows.
            let now = governor::clock::Clock::now(ctx.rate_limits.clock());
            let wait = wait.wait_time_from(now);
            return Err(ApiError::TooMany {
                message: format!(
                    "key {} is over its rate limit of {} requests per second (burst {}); retry in {:.1} s",
                    key.id,
                    ctx.config.rate_limit_per_second,
                    ctx.config.rate_limit_burst,
                    wait.as_secs_f64()
                ),
                retry_after_s: wait.as_secs_f64().ceil() as u64,
            });
        }
    }
    Ok(Caller {
        key_id: Some(key.id),
        role: Some(key.role),
    })
}

/// Requests per second of each client key, by key id (the `governor`
/// crate's keyed token buckets).
pub type KeyRateLimiter = governor::DefaultKeyedRateLimiter<String>;

pub fn rate_limiter(config: &crate::config::ServerConfig) -> KeyRateLimiter {
    let per_second =
        std::num::NonZeroU32::new(config.rate_limit_per_second.max(1)).expect("at least 1");
    let burst = std::num::NonZeroU32::new(config.rate_limit_burst.max(1)).expect("at least 1");
    governor::RateLimiter::keyed(governor::Quota::per_second(per_second).allow_burst(burst))
}

/// The middleware of every route: finds the caller or answers 401/403.
pub async fn authorize(
    State((ctx, access)): State<(ApiContext, Access)>,
    mut request: Request,
    next: Next,
) -> Response {
    let token = request
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim)
        .map(str::to_string);
    match caller(&ctx, access, token.as_deref()).await {
        Ok(c) => {
            request.extensions_mut().insert(c);
            next.run(request).await
        }
        Err(e) => e.into_response(),
    }
}

const KEY_PREFIX: &str = "ign_";

/// A new key: its public id and the whole bearer token.
fn new_key() -> (String, String) {
    let id = format!("key_{}", &uuid::Uuid::new_v4().simple().to_string()[..12]);
    let secret = format!(
        "{}{}",
        uuid::Uuid::new_v4().simple(),
        uuid::Uuid::new_v4().simple()
    );
    let key = format!("{KEY_PREFIX}{id}_{secret}");
    (id, key)
}

/// Why a key cannot be made.
pub fn check_name(name: &str) -> Result<(), ApiError> {
    let n = name.trim().chars().count();
    if n == 0 || n > 200 {
        return Err(ApiError::invalid(
            "name",
            name,
            "must be 1 to 200 characters",
        ));
    }
    Ok(())
}

#[derive(sqlx::FromRow)]
struct StoredKey {
    id: String,
    name: String,
    role: KeyRole,
    created_at: i64,
    revoked_at: Option<i64>,
}

impl From<StoredKey> for ApiKey {
    fn from(k: StoredKey) -> ApiKey {
        ApiKey {
            id: k.id,
            name: k.name,
            role: k.role,
            created_at: rfc3339(k.created_at),
            revoked_at: k.revoked_at.map(rfc3339),
        }
    }
}

/// Creates a key of `role` named `name`; the answer holds its secret.
pub async fn create_key(
    conn: &mut SqliteConnection,
    name: &str,
    role: KeyRole,
) -> ApiResult<KeyCreated> {
    check_name(name)?;
    let (id, key) = new_key();
    let now = now_ms();
    sqlx::query(
        "INSERT INTO api_keys (id, name, role, secret_sha256, created_at) VALUES (?, ?, ?, ?, ?)",
    )
    .bind(&id)
    .bind(name.trim())
    .bind(role)
    .bind(sha256_hex(key.as_bytes()))
    .bind(now)
    .execute(&mut *conn)
    .await?;
    Ok(KeyCreated {
        key,
        info: ApiKey {
            id,
            name: name.trim().to_string(),
            role,
            created_at: rfc3339(now),
            revoked_at: None,
        },
    })
}

/// Every key, newest first, without secrets.
pub async fn list_keys(conn: &mut SqliteConnection) -> ApiResult<Vec<ApiKey>> {
    let rows: Vec<StoredKey> = sqlx::query_as(
        "SELECT id, name, role, created_at, revoked_at FROM api_keys ORDER BY created_at DESC, id",
    )
    .fetch_all(&mut *conn)
    .await?;
    Ok(rows.into_iter().map(ApiKey::from).collect())
}

/// Revokes key `id` (a repeat is a no-op); 404 for an unknown id.
pub async fn revoke_key(conn: &mut SqliteConnection, id: &str) -> ApiResult<ApiKey> {
    sqlx::query("UPDATE api_keys SET revoked_at = ? WHERE id = ? AND revoked_at IS NULL")
        .bind(now_ms())
        .bind(id)
        .execute(&mut *conn)
        .await?;
    let row: StoredKey =
        sqlx::query_as("SELECT id, name, role, created_at, revoked_at FROM api_keys WHERE id = ?")
            .bind(id)
            .fetch_optional(&mut *conn)
            .await?
            .ok_or_else(|| ApiError::NotFound(format!("key {id}")))?;
    Ok(row.into())
}
