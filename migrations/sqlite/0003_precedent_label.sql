-- Precedents of parts of plans (sub-plans) say what the part achieves; whole plans have ''.
ALTER TABLE precedents ADD COLUMN label TEXT NOT NULL DEFAULT '';
-- Parts are fetched by domain, most used first, apart from the (many more) whole plans.
CREATE INDEX IF NOT EXISTS precedents_parts ON precedents(domain, used DESC) WHERE label != '';
-- The goal-shape lookup reads rows in the order it returns them (no sort of every precedent
-- of a shape, which would read each one's structure).
DROP INDEX IF EXISTS precedents_by_goal;
CREATE INDEX IF NOT EXISTS precedents_by_goal_order ON precedents(domain, goal_key, used DESC, saved DESC, id);
-- A whole plan's explanation in role terms (engine::experience::Words as JSON), '' if none.
ALTER TABLE precedents ADD COLUMN words TEXT NOT NULL DEFAULT '';
