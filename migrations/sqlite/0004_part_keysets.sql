-- Parts of plans are retrieved by the set of predicates their effects name (a part is offered
-- when that set is within the goal's predicates). Each precedent carries its set as a JSON
-- array of its sorted distinct keys (the rows of precedent_keys), and each domain the sets
-- its parts have: retrieval reads the domain's few sets, keeps those within the goal's, and
-- for each reads the most used parts of that set from an index, instead of testing every
-- part of the domain.
ALTER TABLE precedents ADD COLUMN keyset TEXT NOT NULL DEFAULT '[]';
UPDATE precedents SET keyset = (SELECT json_group_array(key ORDER BY key) FROM precedent_keys k
                                WHERE k.precedent_id = precedents.id);
CREATE INDEX IF NOT EXISTS precedents_parts_by_keyset
    ON precedents(domain, keyset, used DESC, saved DESC, id) WHERE label != '';
-- The key sets of a domain's parts (a set whose parts are all deleted may stay: it matches none).
CREATE TABLE IF NOT EXISTS part_keysets (
    domain  TEXT NOT NULL,
    keyset  TEXT NOT NULL,
    PRIMARY KEY (domain, keyset)
) WITHOUT ROWID;
INSERT OR IGNORE INTO part_keysets (domain, keyset)
    SELECT DISTINCT domain, keyset FROM precedents WHERE label != '';
-- Replaced by precedents_parts_by_keyset.
DROP INDEX IF EXISTS precedents_parts;
