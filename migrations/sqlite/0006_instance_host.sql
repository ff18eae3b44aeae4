-- Where a server instance runs (boot and process namespace): a starting server on the same
-- host sees at once that an instance whose process is gone is dead, without waiting for its
-- heartbeat to go stale.
ALTER TABLE instances ADD COLUMN host TEXT;
