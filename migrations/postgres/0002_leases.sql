-- A running job belongs to the worker that claimed it (jobs.worker) until its
-- lease runs out: the worker renews it with every heartbeat, and a job whose
-- lease has expired goes back to the queue (or fails after its attempts).
ALTER TABLE jobs ADD COLUMN lease_expires_at_ms BIGINT;
