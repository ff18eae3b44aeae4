-- The experience base in PostgreSQL: the schema SQLite's migrations (migrations/sqlite/)
-- arrive at, in one step, without the columns those keep for rows from before contents.
-- Times are text in UTC, ISO 8601 with milliseconds, as SQLite's rows and the API have them.

-- Texts kept once, named by their SHA-256 (a task's domain and problem, the request as
-- posted, a plan's JSON without its stats).
CREATE TABLE contents (
    hash  BYTEA PRIMARY KEY,
    text  TEXT NOT NULL
);

-- One row per distinct task: the plans of identical posts share it.
CREATE TABLE tasks (
    id            BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    kind          TEXT NOT NULL,
    domain_hash   BYTEA NOT NULL REFERENCES contents(hash),
    problem_hash  BYTEA NOT NULL REFERENCES contents(hash),
    created_at    TEXT NOT NULL DEFAULT to_char(now() AT TIME ZONE 'UTC', 'YYYY-MM-DD"T"HH24:MI:SS.MS"Z"'),
    UNIQUE (kind, domain_hash, problem_hash)
);

-- A plan from the moment its task is posted (status queued), finished in place. Ids come from
-- one sequence, so they are unique across every server of the database and never given again.
CREATE TABLE plans (
    id            BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    task_id       BIGINT NOT NULL REFERENCES tasks(id) ON DELETE CASCADE,
    status        TEXT NOT NULL,
    length        BIGINT NOT NULL,
    planning_ms   DOUBLE PRECISION NOT NULL,
    reused        BOOLEAN NOT NULL,
    name          TEXT NOT NULL DEFAULT '',
    kind          TEXT NOT NULL DEFAULT '',
    created_at    TEXT NOT NULL,
    finished_at   TEXT,
    error         TEXT,
    -- The server instance planning it, while unfinished (see instances).
    owner         TEXT,
    body_hash     BYTEA REFERENCES contents(hash),
    stats         TEXT,
    request_hash  BYTEA REFERENCES contents(hash)
);
CREATE INDEX plans_by_status ON plans(status, id);
CREATE INDEX plans_unfinished ON plans(owner) WHERE finished_at IS NULL;
CREATE INDEX plans_by_task ON plans(task_id);

-- A precedent, stored structurally: roles, conditions, effects and columns as JSON arrays of
-- role atoms, keyed by the domain's fingerprint; counters raised in SQL.
-- Ids, domains, labels and key sets compare by their bytes ("C"), as in SQLite: pages and
-- ties are in the same order on both backends, whatever the database's locale.
CREATE TABLE precedents (
    id          TEXT COLLATE "C" PRIMARY KEY,
    domain      TEXT COLLATE "C" NOT NULL,
    roles       TEXT NOT NULL,
    conditions  TEXT NOT NULL,
    effects     TEXT NOT NULL,
    columns     TEXT NOT NULL,
    saved       BIGINT NOT NULL DEFAULT 1,
    used        BIGINT NOT NULL DEFAULT 0,
    created_at  TEXT NOT NULL DEFAULT to_char(now() AT TIME ZONE 'UTC', 'YYYY-MM-DD"T"HH24:MI:SS.MS"Z"'),
    goal_key    TEXT NOT NULL DEFAULT '',
    label       TEXT COLLATE "C" NOT NULL DEFAULT '',
    words       TEXT NOT NULL DEFAULT '',
    keyset      TEXT COLLATE "C" NOT NULL DEFAULT '[]',
    start_key   TEXT NOT NULL DEFAULT ''
)
-- Counters change often and are indexed (retrieval reads the most used first): every change
-- is a new row version, so dead versions are vacuumed after a fixed number, not a fraction.
WITH (autovacuum_vacuum_scale_factor = 0, autovacuum_vacuum_threshold = 1000);
-- Retrieval: whole plans by goal shape, most used first; by start shape; parts by key set.
CREATE INDEX precedents_by_goal_order ON precedents(domain, goal_key, used DESC, saved DESC, id);
CREATE INDEX precedents_by_start ON precedents(domain, goal_key, start_key) WHERE label = '';
CREATE INDEX precedents_parts_by_keyset ON precedents(domain, keyset, used DESC, saved DESC, id)
    WHERE label != '';

-- Retrieval index: the signs (predicates) a precedent's effects name.
CREATE TABLE precedent_keys (
    precedent_id  TEXT COLLATE "C" NOT NULL REFERENCES precedents(id) ON DELETE CASCADE,
    domain        TEXT COLLATE "C" NOT NULL,
    key           TEXT NOT NULL,
    PRIMARY KEY (precedent_id, key)
);
CREATE INDEX precedent_keys_by_domain ON precedent_keys(domain, key);

-- The key sets of a domain's parts.
CREATE TABLE part_keysets (
    domain  TEXT COLLATE "C" NOT NULL,
    keyset  TEXT COLLATE "C" NOT NULL,
    PRIMARY KEY (domain, keyset)
);

-- The precedents each plan left (its whole plan and its parts, new or raised).
CREATE TABLE precedent_origins (
    plan_id       BIGINT NOT NULL REFERENCES plans(id) ON DELETE CASCADE,
    precedent_id  TEXT COLLATE "C" NOT NULL REFERENCES precedents(id) ON DELETE CASCADE,
    PRIMARY KEY (plan_id, precedent_id)
);
CREATE INDEX precedent_origins_by_precedent ON precedent_origins(precedent_id);

-- How a plan went when it was carried out, and one interaction per agent and action.
CREATE TABLE feedback (
    id          BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    plan_id     BIGINT NOT NULL REFERENCES plans(id) ON DELETE CASCADE,
    outcome     TEXT NOT NULL CHECK (outcome IN ('success', 'failure')),
    step        BIGINT,
    agent       TEXT,
    note        TEXT,
    created_at  TEXT NOT NULL
);
CREATE INDEX feedback_by_plan ON feedback(plan_id);

CREATE TABLE interactions (
    id           BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    feedback_id  BIGINT NOT NULL REFERENCES feedback(id) ON DELETE CASCADE,
    domain       TEXT NOT NULL,
    agent        TEXT NOT NULL,
    action       TEXT NOT NULL,
    what         TEXT NOT NULL,
    success      BOOLEAN NOT NULL
);
CREATE INDEX interactions_by_domain ON interactions(domain, id);

-- Server instances sharing the database, each with a lease (seconds from its last heartbeat,
-- in unix seconds) renewed while it runs: a live server marks interrupted the unfinished
-- plans of instances whose lease expired.
CREATE TABLE instances (
    id       TEXT PRIMARY KEY,
    pid      BIGINT NOT NULL,
    seen_at  DOUBLE PRECISION NOT NULL,
    host     TEXT,
    lease_s  DOUBLE PRECISION
);
