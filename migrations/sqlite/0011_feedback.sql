-- How a plan went when it was carried out (POST /api/plans/{id}/feedback, `hiermap
-- feedback`): the report as given, and one interaction per agent and action it concerns.
-- Later plans of the same domain read the interactions to assign roles.
CREATE TABLE IF NOT EXISTS feedback (
    id          INTEGER PRIMARY KEY,
    plan_id     INTEGER NOT NULL REFERENCES plans(id) ON DELETE CASCADE,
    outcome     TEXT NOT NULL CHECK (outcome IN ('success', 'failure')),
    step        INTEGER,
    agent       TEXT,
    note        TEXT,
    created_at  TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS feedback_by_plan ON feedback(plan_id);

CREATE TABLE IF NOT EXISTS interactions (
    id           INTEGER PRIMARY KEY,
    feedback_id  INTEGER NOT NULL REFERENCES feedback(id) ON DELETE CASCADE,
    -- The plan's domain name: plans of that domain share what agents did.
    domain       TEXT NOT NULL,
    agent        TEXT NOT NULL,
    action       TEXT NOT NULL,
    -- The step as it was done, without its agent ("stack c b").
    what         TEXT NOT NULL,
    success      INTEGER NOT NULL CHECK (success IN (0, 1))
);
CREATE INDEX IF NOT EXISTS interactions_by_domain ON interactions(domain, id);
