-- The precedents each plan left (its whole plan and its parts, new or raised): the web page
-- links a plan to them. A precedent left by several plans has a row for each.
CREATE TABLE IF NOT EXISTS precedent_origins (
    plan_id       INTEGER NOT NULL REFERENCES plans(id) ON DELETE CASCADE,
    precedent_id  TEXT NOT NULL REFERENCES precedents(id) ON DELETE CASCADE,
    PRIMARY KEY (plan_id, precedent_id)
);
CREATE INDEX IF NOT EXISTS precedent_origins_by_precedent ON precedent_origins(precedent_id);
