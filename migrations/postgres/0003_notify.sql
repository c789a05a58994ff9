-- Changes made by other writers are announced on the models channel (delivered on commit,
-- like every NOTIFY), so every replica takes them in without a restart:
-- * a class definition added, changed or removed, by `keygrasp store import` or by an
--   operator's own SQL: 'class:<name>', on which replicas reload their class set. A trigger
--   rather than a NOTIFY in the service's write, so edits made outside keygrasp are heard;
-- * an outcome stored by a replica: 'outcome:<id>', on which the others count it and, if it
--   is not synthetic, calibrate with it.
CREATE FUNCTION keygrasp_notify_class() RETURNS trigger AS $$
BEGIN
    PERFORM pg_notify('keygrasp_models',
        'class:' || CASE WHEN TG_OP = 'DELETE' THEN OLD.name ELSE NEW.name END);
    RETURN NULL;
END;
$$ LANGUAGE plpgsql;

CREATE TRIGGER classes_notify
    AFTER INSERT OR UPDATE OR DELETE ON classes
    FOR EACH ROW EXECUTE FUNCTION keygrasp_notify_class();

CREATE FUNCTION keygrasp_notify_outcome() RETURNS trigger AS $$
BEGIN
    PERFORM pg_notify('keygrasp_models', 'outcome:' || NEW.id);
    RETURN NULL;
END;
$$ LANGUAGE plpgsql;

CREATE TRIGGER outcomes_notify
    AFTER INSERT ON outcomes
    FOR EACH ROW EXECUTE FUNCTION keygrasp_notify_outcome();
