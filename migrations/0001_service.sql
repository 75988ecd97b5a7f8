-- Reachability job service: every piece of state the server keeps.
-- Times are unix milliseconds.

CREATE TABLE scenarios (
    hash       TEXT PRIMARY KEY,          -- Scenario::content_hash()
    name       TEXT NOT NULL,
    document   TEXT NOT NULL,             -- the scenario as JSON
    created_at INTEGER NOT NULL
);

CREATE TABLE jobs (
    id            TEXT PRIMARY KEY,       -- uuid
    seq           INTEGER NOT NULL UNIQUE, -- creation order, for paging
    scenario_hash TEXT NOT NULL REFERENCES scenarios(hash),
    iterations    INTEGER NOT NULL,       -- tasks the job runs, the initial one included
    sampler       TEXT NOT NULL,
    seed          INTEGER NOT NULL,
    max_attempts  INTEGER NOT NULL,
    status        TEXT NOT NULL CHECK (status IN ('queued', 'running', 'done', 'failed', 'cancelled')),
    message       TEXT,
    tasks_created INTEGER NOT NULL DEFAULT 0,
    tasks_finished INTEGER NOT NULL DEFAULT 0, -- accepted + rejected + dead
    accepted      INTEGER NOT NULL DEFAULT 0,
    dead          INTEGER NOT NULL DEFAULT 0,
    volume        REAL NOT NULL DEFAULT 0,
    gap           REAL,
    created_at    INTEGER NOT NULL,
    started_at    INTEGER,
    finished_at   INTEGER,
    updated_at    INTEGER NOT NULL
);

CREATE TABLE tasks (
    id             INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id         TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
    seq            INTEGER NOT NULL,      -- index within the job
    spec           TEXT NOT NULL,         -- TaskSpec as JSON
    warm_point     INTEGER,               -- pid of the hull point it starts from
    state          TEXT NOT NULL CHECK (state IN ('queued', 'leased', 'done', 'dead', 'cancelled')),
    attempts       INTEGER NOT NULL DEFAULT 0, -- claims so far
    attempt_token  TEXT,                  -- token of the current (or last) claim
    worker_id      TEXT,
    leased_at      INTEGER,
    lease_deadline INTEGER,
    outcome        TEXT,
    message        TEXT,
    support_value  REAL,
    scp_iterations INTEGER,
    wall_s         REAL,
    created_at     INTEGER NOT NULL,
    finished_at    INTEGER,
    UNIQUE (job_id, seq)
);
CREATE INDEX tasks_by_state ON tasks (state, id);
CREATE INDEX tasks_by_job_state ON tasks (job_id, state);
CREATE INDEX tasks_by_lease ON tasks (lease_deadline) WHERE state = 'leased';

-- Accepted ignition points; a task yields at most one.
CREATE TABLE points (
    job_id     TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
    pid        INTEGER NOT NULL,          -- 0, 1, 2... within the job, in acceptance order
    task_id    INTEGER NOT NULL UNIQUE REFERENCES tasks(id) ON DELETE CASCADE,
    x          REAL NOT NULL,
    y          REAL NOT NULL,
    z          REAL NOT NULL,
    trajectory TEXT NOT NULL,             -- ignition-trajectory/1 JSON
    created_at INTEGER NOT NULL,
    PRIMARY KEY (job_id, pid)
);

-- Hull volume after each accepted point.
CREATE TABLE volume_history (
    job_id         TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
    pid            INTEGER NOT NULL,
    tasks_finished INTEGER NOT NULL,
    volume         REAL NOT NULL,
    gap            REAL,
    at             INTEGER NOT NULL,
    PRIMARY KEY (job_id, pid)
);
