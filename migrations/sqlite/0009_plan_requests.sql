-- A posted request (often tens of kilobytes: a spatial domain and its map) in a table of its
-- own: SQLite rewrites a whole row on every update, and a plan's row is updated when it
-- finishes (status, body), which would copy its request again each time.
CREATE TABLE IF NOT EXISTS plan_requests (
    plan_id  INTEGER PRIMARY KEY REFERENCES plans(id) ON DELETE CASCADE,
    request  TEXT NOT NULL
);
INSERT OR IGNORE INTO plan_requests (plan_id, request) SELECT id, request FROM plans WHERE request != '';
UPDATE plans SET request = '' WHERE request != '';
