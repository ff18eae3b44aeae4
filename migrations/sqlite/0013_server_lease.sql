-- Each server instance's lease: how long its last heartbeat (seen_at) holds. A live server
-- renews it every quarter of it and marks interrupted the unfinished plans of instances
-- whose lease expired (NULL: rows of servers from before leases, judged by the caller's).
ALTER TABLE instances ADD COLUMN lease_s REAL;
