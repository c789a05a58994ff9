//! The model store: class definitions, exemplars and fitted task models as JSON files under
//! `models/`. The paper keeps its exemplars and GMMs in memory; a service that retrains at
//! run time needs them on disk, safely. [`StateStore`] puts the run-time part of it behind
//! one trait with two backends: this directory (the default) and PostgreSQL ([`postgres`]),
//! for a fleet of replicas sharing one state.
//!
//! Layout (relative to the store root): `classes/<class>.json`,
//! `exemplars/<class>/<task>/<id>.json`, `task_models/<class>/<task>.json`,
//! `robots/panda.urdf`, `grippers/<name>.json`.
//!
//! Two guarantees:
//! - **Atomic writes** ([`write_atomic`]): the bytes go to a temporary file in the target's own
//!   directory, are fsynced, renamed over the target and the directory is fsynced. A crash at
//!   any point leaves either the old file or the new one, never a torn one; a failed write
//!   leaves the old file untouched and removes its temporary file. A writer killed between
//!   the two leaves a hidden temporary file (`.<name>.tmp-<host>-<pid>-<n>`), which
//!   [`ModelStore::remove_stale_temp_files`] removes at the next start.
//! - **No escape**: every relative path handed to [`ModelStore`] must be made of plain
//!   components whose names pass [`validate_name`] (`[a-z0-9_-]{1,64}`, plus a short lowercase
//!   extension on the last one), so a client-chosen class, task or id cannot reach outside the
//!   root (`..`, `/`, absolute paths, hidden files are all refused).

mod atomic;
mod backend;
mod copy;
mod dir_backend;
mod model_store;
pub mod postgres;
mod stale;

pub use atomic::write_atomic;
pub use backend::{
    exemplar_dir, model_path, model_version_of, ExemplarChange, ExemplarDoc, ModelDoc,
    ModelVersions, OutcomeDoc, StateStore,
};
pub use copy::{copy_state, CopyReport};
pub use model_store::{class_path, ModelStore, CLASSES_DIR};
pub use postgres::{
    LiveSessions, PgConfig, PgStore, Replica, SessionRegistry, StoreEvent, NOTIFY_CHANNEL,
};
pub use stale::STALE_AFTER;

use std::path::PathBuf;

/// Longest name accepted by [`validate_name`].
pub const MAX_NAME_LEN: usize = crate::names::MAX_NAME_LEN;

/// Why a store operation failed. Every variant that concerns a file names it.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// A name used as a file or directory name breaks the `[a-z0-9_-]{1,64}` rule.
    #[error("invalid name {name:?}: {why}")]
    BadName {
        /// The rejected name.
        name: String,
        /// What is wrong with it.
        why: String,
    },
    /// A relative path given to the store is not a plain path inside it.
    #[error("invalid store path {path:?}: {why}")]
    BadPath {
        /// The rejected path.
        path: PathBuf,
        /// What is wrong with it.
        why: String,
    },
    /// The file (or the store root) does not exist.
    #[error("{path}: file not found")]
    NotFound {
        /// The missing path.
        path: PathBuf,
    },
    /// An operating-system error while touching a file.
    #[error("{path}: cannot {action}: {source}")]
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// What we were doing (`"read"`, `"create temporary file"`, ...).
        action: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not syntactically valid JSON.
    #[error("{path}:{line}:{column}: bad JSON: {message}")]
    BadJson {
        /// The file.
        path: PathBuf,
        /// 1-based line of the problem.
        line: usize,
        /// 1-based column of the problem.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// The JSON is well formed but a field is missing, unknown or has the wrong type.
    #[error("{path}:{line}:{column}: bad field: {message}")]
    BadField {
        /// The file.
        path: PathBuf,
        /// 1-based line of the problem.
        line: usize,
        /// 1-based column of the problem.
        column: usize,
        /// The deserialiser's message (names the field).
        message: String,
    },
    /// The content parsed but breaks a rule (e.g. a class definition that does not validate).
    #[error("{path}: invalid content: {why}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// A write lost a race with another writer (a model version already published by
    /// another replica, an id already stored).
    #[error("conflict: {0}")]
    Conflict(String),
    /// The database could not be reached or refused a statement.
    #[error("database: cannot {action}: {message}")]
    Database {
        /// What we were doing.
        action: &'static str,
        /// The driver's message (never the password).
        message: String,
    },
    /// A value could not be serialised to JSON.
    #[error("{path}: cannot serialise: {message}")]
    Serialise {
        /// The file that was to be written.
        path: PathBuf,
        /// The serialiser's message.
        message: String,
    },
}

/// Checks a name that will be used as a file or directory name (class, task, exemplar id,
/// gripper): 1 to 64 characters from `[a-z0-9_-]`. This rules out `..`, `/`, `\`, empty
/// names, uppercase (case-insensitive file systems would merge `Cup` and `cup`) and
/// anything starting with a dot.
pub fn validate_name(name: &str) -> Result<(), StoreError> {
    match crate::names::name_problem(name) {
        None => Ok(()),
        Some(why) => Err(StoreError::BadName {
            name: name.to_string(),
            why,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_file_name_rule() {
        for good in ["cup", "tool_use", "a", "x-1_b", &"a".repeat(64)] {
            assert!(validate_name(good).is_ok(), "{good} should pass");
        }
        for bad in [
            "",
            "..",
            "../x",
            "a/b",
            "a\\b",
            "Cup",
            ".hidden",
            "a b",
            "é",
            &"a".repeat(65),
        ] {
            assert!(
                matches!(validate_name(bad), Err(StoreError::BadName { .. })),
                "{bad:?} should fail"
            );
        }
    }
}
