-- The session registry: which replica holds each open session, so a replica asked about a
-- session it does not hold can name the one that does. Sessions themselves stay in the
-- owner's memory (a fused pSDF is megabytes); a row is only the pointer to them.
-- A row lives while its owner renews it: the owner removes it on close, on idle expiry and
-- on graceful shutdown; a crashed owner stops renewing and its rows lapse at expires_at.
CREATE TABLE sessions (
    id text PRIMARY KEY,
    owner text NOT NULL,
    address text NOT NULL,
    created_at timestamptz NOT NULL DEFAULT now(),
    last_seen timestamptz NOT NULL DEFAULT now(),
    expires_at timestamptz NOT NULL
);
CREATE INDEX sessions_by_owner ON sessions (owner);
CREATE INDEX sessions_by_expiry ON sessions (expires_at);
