-- API keys: client keys with roles, and worker credentials. A key's
-- secret is stored only as its SHA-256; it is shown once, at creation.
CREATE TABLE api_keys (
    id            TEXT PRIMARY KEY,        -- public id, `key_` and 12 hex digits
    name          TEXT NOT NULL,
    role          TEXT NOT NULL CHECK (role IN ('read', 'submit', 'admin', 'worker')),
    secret_sha256 TEXT NOT NULL UNIQUE,    -- of the whole bearer token
    created_at    INTEGER NOT NULL,
    revoked_at    INTEGER
);

-- The key that made each job (NULL: made with auth = "none", or before keys).
ALTER TABLE jobs ADD COLUMN owner TEXT;
CREATE INDEX jobs_by_owner ON jobs (owner, seq);
