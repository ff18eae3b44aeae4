-- Retrieval by the shape of a precedent's effects: the renaming-invariant key of its goal
-- atoms (engine::experience::goal_key). A task finds the precedents of its own goal shape
-- through this index instead of reading every precedent of its domain. Rows written before
-- this migration carry '' and are keyed by Store::open.
ALTER TABLE precedents ADD COLUMN goal_key TEXT NOT NULL DEFAULT '';
CREATE INDEX IF NOT EXISTS precedents_by_goal ON precedents(domain, goal_key, used DESC);
