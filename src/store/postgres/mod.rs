//! The PostgreSQL backend of [`StateStore`](super::StateStore): the run-time state of a
//! fleet of replicas in one database (not in the paper, which has one process).
//!
//! Driver: `tokio-postgres` with a `deadpool-postgres` pool. Chosen over `sqlx` because it
//! needs no compile-time database or offline query cache, pulls in far less (no macros, no
//! TLS stack with default features off), and exposes the raw connection whose
//! `poll_message` delivers `NOTIFY` payloads, which hot reload listens to. deadpool over
//! bb8: it is the pool maintained beside tokio-postgres, and its timeouts make an
//! unreachable database fail a call quickly instead of hanging it.
//!
//! The [`StateStore`](super::StateStore) trait is synchronous (the registry trains on
//! blocking threads), so [`PgStore`] owns a small tokio runtime of its own: a call is spawned
//! there and the caller waits on a channel, which works from a blocking thread, from a plain
//! thread and (briefly, at start) from inside another runtime alike.
//!
//! Schema: the plain-SQL files of `migrations/postgres/`, numbered, applied at open in one
//! transaction under an advisory lock (replicas starting together apply them once) and
//! recorded in `keygrasp_schema_version`. 0001 holds the state, 0002 the session registry
//! (`registry`), 0003 the triggers that announce class changes and new outcomes.
//!
//! The password comes from the URL, `KEYGRASP_DB_PASSWORD` or the file named by
//! `KEYGRASP_DB_PASSWORD_FILE`; [`PgConfig::location`] and every log leave it out.

mod listen;
mod ops;
mod registry;

pub use listen::{StoreEvent, NOTIFY_CHANNEL};
pub use registry::{LiveSessions, Replica, SessionRegistry, HEARTBEAT, LEASE};

use super::StoreError;
use std::future::Future;
use std::str::FromStr;
use std::time::Duration;

/// How long opening a connection or waiting for a pooled one may take before the call fails
/// (the database is then taken to be unreachable).
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);

/// The migrations, in order: (version, name, SQL).
const MIGRATIONS: &[(i32, &str, &str)] = &[
    (
        1,
        "state",
        include_str!("../../../migrations/postgres/0001_state.sql"),
    ),
    (
        2,
        "sessions",
        include_str!("../../../migrations/postgres/0002_sessions.sql"),
    ),
    (
        3,
        "notify",
        include_str!("../../../migrations/postgres/0003_notify.sql"),
    ),
];

/// Arbitrary constant naming the advisory lock held while migrating.
const MIGRATION_LOCK: i64 = 0x6b67_7261_7370;

/// Connection settings of the database, password kept apart from everything printable.
#[derive(Clone)]
pub struct PgConfig {
    config: tokio_postgres::Config,
}

impl std::fmt::Debug for PgConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.location())
    }
}

impl PgConfig {
    /// Parses a `postgres://user@host:port/db` URL; the password, if not in the URL, is read
    /// from `KEYGRASP_DB_PASSWORD` or the file `KEYGRASP_DB_PASSWORD_FILE` names.
    pub fn from_url(url: &str) -> Result<PgConfig, StoreError> {
        let mut config =
            tokio_postgres::Config::from_str(url).map_err(|e| StoreError::Database {
                action: "parse the database URL",
                // The driver's message does not repeat the URL (and so no password).
                message: e.to_string(),
            })?;
        if config.get_password().is_none() {
            if let Some(password) = password_from_env()? {
                config.password(password);
            }
        }
        config.connect_timeout(CONNECT_TIMEOUT);
        config.application_name("keygrasp");
        Ok(PgConfig { config })
    }

    /// Takes the password from `path` (a mounted secret), overriding the others.
    pub fn with_password_file(mut self, path: &std::path::Path) -> Result<PgConfig, StoreError> {
        let text = std::fs::read_to_string(path).map_err(|source| StoreError::Io {
            path: path.to_path_buf(),
            action: "read the database password file",
            source,
        })?;
        self.config
            .password(text.trim_end_matches(['\n', '\r']).as_bytes());
        Ok(self)
    }

    /// `postgres://user@host:port/db`, never with the password.
    pub fn location(&self) -> String {
        let hosts: Vec<String> = self
            .config
            .get_hosts()
            .iter()
            .map(|h| match h {
                tokio_postgres::config::Host::Tcp(name) => name.clone(),
                #[cfg(unix)]
                tokio_postgres::config::Host::Unix(path) => path.display().to_string(),
            })
            .collect();
        let port = self.config.get_ports().first().copied().unwrap_or(5432);
        format!(
            "postgres://{}@{}:{}/{}",
            self.config.get_user().unwrap_or(""),
            hosts.join(","),
            port,
            self.config.get_dbname().unwrap_or("")
        )
    }

    pub(crate) fn driver(&self) -> &tokio_postgres::Config {
        &self.config
    }
}

fn password_from_env() -> Result<Option<Vec<u8>>, StoreError> {
    if let Ok(password) = std::env::var("KEYGRASP_DB_PASSWORD") {
        return Ok(Some(password.into_bytes()));
    }
    let Ok(file) = std::env::var("KEYGRASP_DB_PASSWORD_FILE") else {
        return Ok(None);
    };
    let text = std::fs::read_to_string(&file).map_err(|source| StoreError::Io {
        path: file.into(),
        action: "read the database password file",
        source,
    })?;
    // A trailing newline is the editor's, not the password's.
    Ok(Some(
        text.trim_end_matches(['\n', '\r']).as_bytes().to_vec(),
    ))
}

/// The state in PostgreSQL (see the module header).
pub struct PgStore {
    config: PgConfig,
    pool: deadpool_postgres::Pool,
    runtime: Option<tokio::runtime::Runtime>,
}

impl std::fmt::Debug for PgStore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PgStore({})", self.config.location())
    }
}

impl Drop for PgStore {
    fn drop(&mut self) {
        // A runtime dropped inside another one's context would panic; this never blocks.
        if let Some(runtime) = self.runtime.take() {
            runtime.shutdown_background();
        }
    }
}

impl PgStore {
    /// Connects, checks the database answers, and applies the missing migrations. An
    /// unreachable database is a [`StoreError::Database`].
    pub fn open(config: PgConfig) -> Result<PgStore, StoreError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("keygrasp-pg")
            .enable_all()
            .build()
            .map_err(|e| StoreError::Database {
                action: "start the database runtime",
                message: e.to_string(),
            })?;
        let manager = deadpool_postgres::Manager::from_config(
            config.driver().clone(),
            tokio_postgres::NoTls,
            deadpool_postgres::ManagerConfig {
                recycling_method: deadpool_postgres::RecyclingMethod::Fast,
            },
        );
        let pool = {
            let _inside = runtime.enter();
            deadpool_postgres::Pool::builder(manager)
                .max_size(4)
                .runtime(deadpool_postgres::Runtime::Tokio1)
                .create_timeout(Some(CONNECT_TIMEOUT))
                .wait_timeout(Some(CONNECT_TIMEOUT))
                .recycle_timeout(Some(CONNECT_TIMEOUT))
                .build()
                .map_err(|e| StoreError::Database {
                    action: "build the connection pool",
                    message: e.to_string(),
                })?
        };
        let store = PgStore {
            config,
            pool,
            runtime: Some(runtime),
        };
        store.migrate()?;
        Ok(store)
    }

    /// [`PgStore::open`] on a URL.
    pub fn open_url(url: &str) -> Result<PgStore, StoreError> {
        Self::open(PgConfig::from_url(url)?)
    }

    /// The connection settings.
    pub fn config(&self) -> &PgConfig {
        &self.config
    }

    /// The schema version the database is at.
    pub fn schema_version(&self) -> Result<i32, StoreError> {
        let pool = self.pool.clone();
        self.block(async move {
            let client = get(&pool).await?;
            let row = client
                .query_one(
                    "SELECT coalesce(max(version), 0) FROM keygrasp_schema_version",
                    &[],
                )
                .await
                .map_err(db("read the schema version"))?;
            Ok(row.get::<_, i32>(0))
        })
    }

    /// Runs `future` on the store's runtime and waits for it.
    pub(crate) fn block<T: Send + 'static>(
        &self,
        future: impl Future<Output = Result<T, StoreError>> + Send + 'static,
    ) -> Result<T, StoreError> {
        let Some(runtime) = &self.runtime else {
            return Err(StoreError::Database {
                action: "run a statement",
                message: "the store is shut down".into(),
            });
        };
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        runtime.spawn(async move {
            let _ = tx.send(future.await);
        });
        rx.recv().unwrap_or_else(|_| {
            Err(StoreError::Database {
                action: "run a statement",
                message: "the database task ended without an answer".into(),
            })
        })
    }

    /// [`PgStore::block`], giving up after `wait` (the statement may still finish).
    pub(crate) fn block_within<T: Send + 'static>(
        &self,
        wait: std::time::Duration,
        future: impl Future<Output = Result<T, StoreError>> + Send + 'static,
    ) -> Result<T, StoreError> {
        let Some(runtime) = &self.runtime else {
            return Err(StoreError::Database {
                action: "run a statement",
                message: "the store is shut down".into(),
            });
        };
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        runtime.spawn(async move {
            let _ = tx.send(future.await);
        });
        rx.recv_timeout(wait).unwrap_or_else(|_| {
            Err(StoreError::Database {
                action: "run a statement",
                message: format!("no answer within {wait:?}"),
            })
        })
    }

    pub(crate) fn spawn(&self, future: impl Future<Output = ()> + Send + 'static) {
        if let Some(runtime) = &self.runtime {
            runtime.spawn(future);
        }
    }

    pub(crate) fn pool(&self) -> deadpool_postgres::Pool {
        self.pool.clone()
    }

    fn migrate(&self) -> Result<(), StoreError> {
        let pool = self.pool.clone();
        self.block(async move {
            let mut client = get(&pool).await?;
            let tx = client
                .transaction()
                .await
                .map_err(db("begin the migration"))?;
            tx.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])
                .await
                .map_err(db("lock the schema"))?;
            tx.batch_execute(
                "CREATE TABLE IF NOT EXISTS keygrasp_schema_version (
                    version integer PRIMARY KEY,
                    name text NOT NULL,
                    applied_at timestamptz NOT NULL DEFAULT now())",
            )
            .await
            .map_err(db("create the schema version table"))?;
            let row = tx
                .query_one(
                    "SELECT coalesce(max(version), 0) FROM keygrasp_schema_version",
                    &[],
                )
                .await
                .map_err(db("read the schema version"))?;
            let current: i32 = row.get(0);
            for (version, name, sql) in MIGRATIONS.iter().filter(|(v, _, _)| *v > current) {
                tx.batch_execute(sql)
                    .await
                    .map_err(db("apply a migration"))?;
                tx.execute(
                    "INSERT INTO keygrasp_schema_version (version, name) VALUES ($1, $2)",
                    &[version, name],
                )
                .await
                .map_err(db("record a migration"))?;
                tracing::info!(version, name, "database migration applied");
            }
            tx.commit().await.map_err(db("commit the migration"))?;
            Ok(())
        })
    }
}

/// A pooled connection, or UNAVAILABLE-style [`StoreError::Database`].
pub(crate) async fn get(
    pool: &deadpool_postgres::Pool,
) -> Result<deadpool_postgres::Object, StoreError> {
    pool.get().await.map_err(|e| StoreError::Database {
        action: "connect",
        message: e.to_string(),
    })
}

/// Maps a driver error to [`StoreError::Database`] saying what was being done.
pub(crate) fn db(action: &'static str) -> impl Fn(tokio_postgres::Error) -> StoreError {
    move |e| StoreError::Database {
        action,
        message: match e.as_db_error() {
            Some(d) => format!("{}: {}", d.code().code(), d.message()),
            None => e.to_string(),
        },
    }
}
