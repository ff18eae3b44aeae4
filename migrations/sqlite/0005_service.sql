-- Plans as the server keeps them: a row from the moment a task is posted (status queued),
-- finished in place (solved, unsolvable, timeout, cancelled, failed, interrupted).
ALTER TABLE plans ADD COLUMN name TEXT NOT NULL DEFAULT '';
-- pddl, spatial or multi-agent.
ALTER TABLE plans ADD COLUMN kind TEXT NOT NULL DEFAULT '';
ALTER TABLE plans ADD COLUMN created_at TEXT NOT NULL DEFAULT '';
ALTER TABLE plans ADD COLUMN finished_at TEXT;
-- The task as it was posted (JSON: domain, problem, name, options), shown with the plan.
ALTER TABLE plans ADD COLUMN request TEXT NOT NULL DEFAULT '';
-- Why a plan failed or was interrupted.
ALTER TABLE plans ADD COLUMN error TEXT;
-- The server instance planning it, while unfinished (see instances).
ALTER TABLE plans ADD COLUMN owner TEXT;
UPDATE plans SET created_at = (SELECT t.created_at FROM tasks t WHERE t.id = plans.task_id),
                 kind = (SELECT t.kind FROM tasks t WHERE t.id = plans.task_id),
                 finished_at = (SELECT t.created_at FROM tasks t WHERE t.id = plans.task_id);
CREATE INDEX IF NOT EXISTS plans_by_status ON plans(status, id);
CREATE INDEX IF NOT EXISTS plans_unfinished ON plans(owner) WHERE finished_at IS NULL;
-- Server instances sharing the file, each seen within the last few seconds while it runs: a
-- starting server marks interrupted the unfinished plans of instances no longer seen.
CREATE TABLE IF NOT EXISTS instances (
    id       TEXT PRIMARY KEY,
    pid      INTEGER NOT NULL,
    seen_at  REAL NOT NULL            -- unix seconds
);
