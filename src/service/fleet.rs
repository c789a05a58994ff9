//! The service's side of a shared store: opening the configured backend, loading the models
//! again and again while a database is unreachable at start (the server is up but NOT_SERVING
//! meanwhile), and hot reload, where a replica takes in the model versions other replicas
//! commit.
//!
//! One thread per server (`keygrasp-store`) does it all, because every store call blocks:
//! first the load with backoff, then the listener's events. A notification names a model and
//! version; a (re)connection means notifications may have been missed; either way the
//! replica compares every stored version with the one it serves ([`Models::catch_up`]), so a
//! missed or duplicated notification changes nothing. No replica retrains on a
//! notification: the one that received the upload trained and committed the model. A class
//! notification (and every reconnection) compares the stored class definitions with the
//! served ones and, if they differ, reloads the registry ([`Models::reload_classes`]).
//!
//! The same thread starts the replica's session registry once the database is loaded: with
//! a directory store there is one replica and no registry.

use super::app::App;
use super::config::{redact_url, ServiceConfig, StoreSpec};
use super::errors::ServiceError;
use super::metrics;
use super::models::Models;
use crate::store::postgres::{HEARTBEAT, LEASE};
use crate::store::{
    LiveSessions, ModelStore, PgConfig, PgStore, SessionRegistry, StateStore, StoreEvent,
};
use std::sync::{mpsc, Arc, Weak};
use std::time::Duration;

/// First and longest wait between two loads of an unreachable store.
const LOAD_BACKOFF: (Duration, Duration) = (Duration::from_millis(250), Duration::from_secs(5));

/// An opened backend: the trait object the models use, and the database (if it is one)
/// whose notifications drive hot reload.
pub(crate) struct OpenedStore {
    pub state: Arc<dyn StateStore>,
    pub database: Option<Arc<PgStore>>,
}

/// Opens the configured backend.
pub(crate) fn open_store(config: &ServiceConfig) -> Result<OpenedStore, ServiceError> {
    let spec = config
        .store_spec()
        .map_err(|e| ServiceError::InvalidArgument(e.to_string()))?;
    match spec {
        StoreSpec::Dir(dir) => Ok(OpenedStore {
            state: Arc::new(ModelStore::open(&dir)?.with_outcomes_dir(&config.outcomes_dir)),
            database: None,
        }),
        StoreSpec::Postgres(url) => {
            let mut pg = PgConfig::from_url(&url)?;
            if let Some(file) = &config.store_password_file {
                pg = pg.with_password_file(file)?;
            }
            let started = std::time::Instant::now();
            let store = Arc::new(PgStore::open(pg)?);
            metrics::store_call("open", started.elapsed());
            tracing::info!(store = %store.location(), schema = store.schema_version().unwrap_or(0), "database store open");
            Ok(OpenedStore {
                state: store.clone(),
                database: Some(store),
            })
        }
    }
}

/// Opens the store and loads the models once.
pub(crate) fn load_models(
    config: &ServiceConfig,
) -> Result<(Models, Option<Arc<PgStore>>), ServiceError> {
    let opened = open_store(config)?;
    let models = Models::load_with_state(&config.models_dir, opened.state)?;
    Ok((models, opened.database))
}

/// Where the store is, for logs (never with a password).
pub(crate) fn store_label(config: &ServiceConfig) -> String {
    match config.store_spec() {
        Ok(StoreSpec::Dir(dir)) => format!("dir:{}", dir.display()),
        Ok(StoreSpec::Postgres(url)) => redact_url(&url),
        Err(e) => e.to_string(),
    }
}

/// Starts the store thread: loads the models until it succeeds if `loaded` is `None`, then
/// (for a database) listens and catches up for as long as the app lives.
pub(crate) fn start(app: &Arc<App>, loaded: Option<Option<Arc<PgStore>>>) {
    let weak = Arc::downgrade(app);
    let spawned = std::thread::Builder::new()
        .name("keygrasp-store".into())
        .spawn(move || {
            let database = match loaded {
                Some(database) => database,
                None => match load_until_ready(&weak) {
                    Some(database) => database,
                    None => return,
                },
            };
            if let Some(database) = database {
                if let Some(app) = weak.upgrade() {
                    install_registry(&app, &database);
                }
                follow(&weak, &database);
            }
        });
    if let Err(err) = spawned {
        tracing::error!(%err, "cannot start the store thread: no hot reload");
    }
}

/// Counts an outcome another replica stored (ours is already counted: `take_in` says so).
fn take_in_outcome(app: &App, database: &PgStore, id: &str) {
    let doc = match database.outcome(id) {
        Ok(Some(doc)) => doc,
        Ok(None) => return,
        Err(err) => {
            tracing::warn!(outcome_id = id, error = %err, "cannot read an announced outcome");
            return;
        }
    };
    match crate::outcomes::OutcomeRecord::from_doc(&doc).map(|r| app.take_in_outcome(r)) {
        Ok(Ok(true)) => tracing::debug!(outcome_id = id, "outcome taken in from the database"),
        Ok(Ok(false)) => {}
        Ok(Err(err)) => tracing::debug!(error = %err, "outcome not taken in"),
        Err(err) => {
            tracing::warn!(outcome_id = id, error = %err, "ignored a malformed stored outcome")
        }
    }
}

/// Counts every stored outcome this replica has not (a reconnection may have missed some).
fn catch_up_outcomes(app: &App, database: &PgStore) {
    let docs = match database.outcomes() {
        Ok(docs) => docs,
        Err(err) => {
            tracing::warn!(error = %err, "cannot catch up with the stored outcomes");
            return;
        }
    };
    let mut new = 0usize;
    for doc in docs {
        if let Ok(record) = crate::outcomes::OutcomeRecord::from_doc(&doc) {
            new += usize::from(matches!(app.take_in_outcome(record), Ok(true)));
        }
    }
    if new > 0 {
        tracing::info!(outcomes = new, "outcomes taken in from the database");
    }
}

/// Starts this replica's session registry (see `store::postgres::registry`): the live set
/// it writes at each heartbeat is the session table's ids.
fn install_registry(app: &Arc<App>, database: &Arc<PgStore>) {
    let replica = app.config.replica();
    let weak = Arc::downgrade(app);
    let live: LiveSessions = Box::new(move || {
        weak.upgrade()
            .map(|app| app.sessions.live_ids())
            .unwrap_or_default()
    });
    tracing::info!(replica = %replica.id, address = %replica.address, "session registry started");
    let registry = SessionRegistry::start(database.clone(), replica, live, HEARTBEAT, LEASE);
    app.set_registry(registry);
}

fn load_until_ready(weak: &Weak<App>) -> Option<Option<Arc<PgStore>>> {
    let mut wait = LOAD_BACKOFF.0;
    loop {
        std::thread::sleep(wait);
        let app = weak.upgrade()?;
        match load_models(&app.config) {
            Ok((models, database)) => {
                tracing::info!(store = %store_label(&app.config), "model store loaded");
                app.set_models(models);
                return Some(database);
            }
            Err(err) => {
                tracing::warn!(store = %store_label(&app.config), error = %err, retry_in_s = wait.as_secs_f64(), "model store still unavailable");
                app.set_load_error(err.to_string());
            }
        }
        wait = (wait * 2).min(LOAD_BACKOFF.1);
    }
}

fn follow(weak: &Weak<App>, database: &Arc<PgStore>) {
    let (tx, rx) = mpsc::channel();
    database.listen(tx);
    loop {
        let event = match rx.recv_timeout(Duration::from_secs(1)) {
            Ok(event) => event,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if weak.strong_count() == 0 {
                    return;
                }
                continue;
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => return,
        };
        let Some(app) = weak.upgrade() else { return };
        metrics::store_event(&event);
        let classes_may_differ = match &event {
            StoreEvent::Lost(why) => {
                app.set_store_online(false);
                tracing::warn!(error = %why, "lost the database; serving the last models read-only");
                continue;
            }
            StoreEvent::Connected => {
                app.set_store_online(true);
                tracing::info!("listening for model changes");
                true
            }
            StoreEvent::ClassChanged { .. } => true,
            StoreEvent::Changed { .. } => false,
            StoreEvent::OutcomeAdded { id } => {
                take_in_outcome(&app, database, id);
                continue;
            }
        };
        if matches!(event, StoreEvent::Connected) {
            // Outcomes stored while this replica was not listening.
            app.retry_learning();
            catch_up_outcomes(&app, database);
        }
        let Ok(models) = app.models() else { continue };
        let started = std::time::Instant::now();
        if classes_may_differ {
            match models.reload_classes() {
                Ok(changed) if changed.is_empty() => {}
                Ok(changed) => {
                    metrics::store_call("reload_classes", started.elapsed());
                    tracing::info!(classes = %changed.join(","), "class definitions reloaded from the database");
                    metrics::register_models(&models.model_versions());
                    continue;
                }
                Err(err) => tracing::warn!(error = %err, "cannot reload the class definitions"),
            }
        }
        match models.catch_up() {
            Ok(swapped) => {
                metrics::store_call("catch_up", started.elapsed());
                for (model, version) in swapped {
                    metrics::model_reloaded(&model);
                    tracing::info!(%model, version, "model reloaded from the database");
                }
            }
            Err(err) => tracing::warn!(error = %err, "cannot catch up with the database"),
        }
    }
}
