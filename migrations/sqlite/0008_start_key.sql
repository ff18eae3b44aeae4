-- Retrieval by the start situation as well as by the goal: the renaming-invariant key of a
-- precedent's conditions (Precedent::start_key). Many precedents share a goal shape (every
-- spatial task that ends at a point does); a task is offered those whose conditions have
-- the shape of its own start first, before the most used of its goal shape, so that a task
-- like one solved before finds that one however popular the others are. Rows written before
-- this migration carry '' and are keyed by Store::open.
ALTER TABLE precedents ADD COLUMN start_key TEXT NOT NULL DEFAULT '';
CREATE INDEX IF NOT EXISTS precedents_by_start ON precedents(domain, goal_key, start_key) WHERE label = '';
