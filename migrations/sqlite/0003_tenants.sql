-- Every job belongs to the tenant that submitted it (jobs stored before
-- tenants existed belong to 'anonymous', the tenant of a service without
-- tokens). A submission may carry an Idempotency-Key: one job per tenant and
-- key, with the digest of the request that created it.
ALTER TABLE jobs ADD COLUMN tenant TEXT NOT NULL DEFAULT 'anonymous';
ALTER TABLE jobs ADD COLUMN idempotency_key TEXT;
ALTER TABLE jobs ADD COLUMN request_hash TEXT;

-- A tenant's job list, and its queued jobs (the per-tenant queue limit).
CREATE INDEX jobs_tenant_seq ON jobs (tenant, seq);
CREATE INDEX jobs_tenant_status_seq ON jobs (tenant, status, seq);
CREATE UNIQUE INDEX jobs_idempotency ON jobs (tenant, idempotency_key)
    WHERE idempotency_key IS NOT NULL;
