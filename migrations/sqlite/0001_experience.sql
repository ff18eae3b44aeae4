-- The experience base: tasks planned, their plans, and the precedents they left.
CREATE TABLE IF NOT EXISTS tasks (
    id          INTEGER PRIMARY KEY,
    kind        TEXT NOT NULL,
    domain      TEXT NOT NULL,
    problem     TEXT NOT NULL,
    created_at  TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);

CREATE TABLE IF NOT EXISTS plans (
    id           INTEGER PRIMARY KEY,
    task_id      INTEGER NOT NULL REFERENCES tasks(id) ON DELETE CASCADE,
    status       TEXT NOT NULL,
    length       INTEGER NOT NULL,
    planning_ms  REAL NOT NULL,
    reused       INTEGER NOT NULL,
    body         TEXT NOT NULL            -- the plan JSON (steps, explanations, stats)
);

-- A precedent is stored structurally: roles, conditions, effects and columns as JSON arrays
-- of role atoms, keyed by the domain's fingerprint.
CREATE TABLE IF NOT EXISTS precedents (
    id          TEXT PRIMARY KEY,         -- stable hash of its structure
    domain      TEXT NOT NULL,
    roles       TEXT NOT NULL,
    conditions  TEXT NOT NULL,
    effects     TEXT NOT NULL,
    columns     TEXT NOT NULL,
    saved       INTEGER NOT NULL DEFAULT 1,   -- times a plan produced it
    used        INTEGER NOT NULL DEFAULT 0,   -- times it was reused
    created_at  TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);

-- Retrieval index: the signs (predicates) a precedent's effects name.
CREATE TABLE IF NOT EXISTS precedent_keys (
    precedent_id TEXT NOT NULL REFERENCES precedents(id) ON DELETE CASCADE,
    domain       TEXT NOT NULL,
    key          TEXT NOT NULL,
    PRIMARY KEY (precedent_id, key)
);
CREATE INDEX IF NOT EXISTS precedent_keys_by_domain ON precedent_keys(domain, key);
