//! Bodies of the key routes (admin keys only): create, list, revoke.

use super::state::KeyRole;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Body of `POST /v1/keys`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateKey {
    /// Who or what the key is for (1 to 200 characters).
    pub name: String,
    pub role: KeyRole,
}

/// A key as listed: never its secret.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ApiKey {
    /// The key's public id (`key_...`), which jobs record as their owner.
    pub id: String,
    pub name: String,
    pub role: KeyRole,
    #[schema(format = DateTime)]
    pub created_at: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(format = DateTime)]
    pub revoked_at: Option<String>,
}

/// Answer to a key's creation: the only time its secret is shown.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct KeyCreated {
    /// The bearer token: `Authorization: Bearer KEY`. Stored hashed; it
    /// cannot be shown again.
    pub key: String,
    #[serde(flatten)]
    pub info: ApiKey,
}

/// Every key, newest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct KeyList {
    pub items: Vec<ApiKey>,
}
