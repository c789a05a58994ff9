-- keygrasp run-time state. Documents are stored as the JSON text the directory store writes,
-- byte for byte, so a refit can tell an unchanged model from a new one and export gives
-- back the files that were imported.
CREATE TABLE classes (
    name text PRIMARY KEY,
    body text NOT NULL
);

CREATE TABLE exemplars (
    class text NOT NULL,
    task text NOT NULL,
    id text NOT NULL,
    body text NOT NULL,
    PRIMARY KEY (class, task, id)
);

CREATE TABLE task_models (
    class text NOT NULL,
    task text NOT NULL,
    version bigint NOT NULL CHECK (version >= 0),
    body text NOT NULL,
    committed_at timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (class, task)
);

CREATE TABLE outcomes (
    id text PRIMARY KEY,
    reported_unix_s double precision NOT NULL,
    body text NOT NULL
);
CREATE INDEX outcomes_by_time ON outcomes (reported_unix_s);
