-- Plan ids are never given again once a plan is deleted (AUTOINCREMENT): an id the API handed
-- out (a Location, a cursor, a finishing plan's row) names that plan or nothing.
CREATE TABLE plans_new (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    task_id      INTEGER NOT NULL REFERENCES tasks(id) ON DELETE CASCADE,
    status       TEXT NOT NULL,
    length       INTEGER NOT NULL,
    planning_ms  REAL NOT NULL,
    reused       INTEGER NOT NULL,
    body         TEXT NOT NULL,
    name         TEXT NOT NULL DEFAULT '',
    kind         TEXT NOT NULL DEFAULT '',
    created_at   TEXT NOT NULL DEFAULT '',
    finished_at  TEXT,
    request      TEXT NOT NULL DEFAULT '',
    error        TEXT,
    owner        TEXT
);
INSERT INTO plans_new (id, task_id, status, length, planning_ms, reused, body, name, kind, created_at,
                       finished_at, request, error, owner)
    SELECT id, task_id, status, length, planning_ms, reused, body, name, kind, created_at,
           finished_at, request, error, owner FROM plans;
DROP TABLE plans;
ALTER TABLE plans_new RENAME TO plans;
CREATE INDEX IF NOT EXISTS plans_by_status ON plans(status, id);
CREATE INDEX IF NOT EXISTS plans_unfinished ON plans(owner) WHERE finished_at IS NULL;
