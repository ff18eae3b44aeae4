-- Texts kept once, named by their SHA-256: identical posts share one copy of their task, of
-- the request as posted and of the plan; rows point at them. A plan's stats (its timings,
-- different on every run) stay in its row. Rows written before keep their texts inline until
-- the store moves them (at open, in batches).
CREATE TABLE IF NOT EXISTS contents (
    hash  BLOB PRIMARY KEY,
    text  TEXT NOT NULL
);
-- The plan JSON without its `stats`, and the stats JSON.
ALTER TABLE plans ADD COLUMN body_hash BLOB;
ALTER TABLE plans ADD COLUMN stats TEXT;
-- The task as it was posted.
ALTER TABLE plans ADD COLUMN request_hash BLOB;
ALTER TABLE tasks ADD COLUMN domain_hash BLOB;
ALTER TABLE tasks ADD COLUMN problem_hash BLOB;
-- One task row per distinct task: the plans of identical posts share it.
CREATE UNIQUE INDEX IF NOT EXISTS tasks_by_content ON tasks(kind, domain_hash, problem_hash)
    WHERE domain_hash IS NOT NULL;
-- A task's plans: deleting a task (or asking whether it still has plans) reads them by it.
CREATE INDEX IF NOT EXISTS plans_by_task ON plans(task_id);
