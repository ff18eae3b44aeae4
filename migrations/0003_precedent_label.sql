-- Precedents of parts of plans (sub-plans) say what the part achieves; whole plans have ''.
ALTER TABLE precedents ADD COLUMN label TEXT NOT NULL DEFAULT '';
-- Parts are fetched by domain, most used first, apart from the (many more) whole plans.
CREATE INDEX IF NOT EXISTS precedents_parts ON precedents(domain, used DESC) WHERE label != '';
