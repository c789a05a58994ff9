//! [`StateStore`]: what changes at run time (class definitions, exemplars, fitted models and
//! their versions, reported outcomes), behind one trait with two implementations: the
//! `models/` directory ([`ModelStore`](super::ModelStore), the default) and PostgreSQL
//! ([`PgStore`](super::PgStore)). Grippers and the arm stay files shipped with the binary.
//!
//! The trait speaks documents: the JSON text of an exemplar, a model or an outcome, as the
//! directory stores it byte for byte, with the few fields a backend indexes (class, task,
//! id, version). The typed layer is the registry's (`task_model`) and the outcome store's,
//! which keeps this module free of them.
//!
//! The trait is synchronous, as the registry that drives it is: retraining runs on blocking
//! threads, never on the async runtime. The one write that matters for consistency is
//! [`StateStore::commit_model`]: a model's new version together with the exemplar change
//! that produced it. The directory writes the exemplar file, then the model file (a crash
//! between the two is put right at start by refitting); PostgreSQL does both in one
//! transaction.

use super::StoreError;
use crate::keypoints::ClassDef;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Relative path of a model file in the directory layout.
pub fn model_path(class: &str, task: &str) -> PathBuf {
    Path::new("task_models")
        .join(class)
        .join(format!("{task}.json"))
}

/// Relative directory of a (class, task)'s exemplars in the directory layout.
pub fn exemplar_dir(class: &str, task: &str) -> PathBuf {
    Path::new("exemplars").join(class).join(task)
}

/// A model as stored: its key, its version and its exact JSON text.
#[derive(Debug, Clone, Copy)]
pub struct ModelDoc<'a> {
    /// Object class.
    pub class: &'a str,
    /// Task.
    pub task: &'a str,
    /// The version the text holds.
    pub version: u64,
    /// The JSON text (pretty, newline-terminated when the service wrote it).
    pub text: &'a [u8],
}

/// An exemplar as stored: its id and its exact JSON text (class and task are the model's).
#[derive(Debug, Clone, Copy)]
pub struct ExemplarDoc<'a> {
    /// Content-derived id.
    pub id: &'a str,
    /// The JSON text.
    pub text: &'a [u8],
}

/// An outcome record as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct OutcomeDoc {
    /// Its id (the file name in the directory layout).
    pub id: String,
    /// When it was reported, seconds since the Unix epoch (the listing's order).
    pub reported_unix_s: f64,
    /// The JSON text.
    pub text: Vec<u8>,
}

/// The change of a (class, task)'s exemplar set that a new model version goes with.
#[derive(Debug, Clone, Copy)]
pub enum ExemplarChange<'a> {
    /// The model was refitted from the stored exemplars (reconciliation, retraining).
    None,
    /// The exemplar is stored with the model.
    Add(ExemplarDoc<'a>),
    /// The exemplar with this id is removed with the model.
    Remove(&'a str),
}

/// (class, task) → version of every stored model.
pub type ModelVersions = BTreeMap<(String, String), u64>;

/// Run-time state of the service, in a directory or a database.
pub trait StateStore: Send + Sync + std::fmt::Debug {
    /// Where the state lives, fit for logs (a database URL without its password).
    fn location(&self) -> String;

    /// True when other processes write the same state (a database shared by replicas):
    /// writers then catch up with the stored versions before they refit.
    fn is_shared(&self) -> bool {
        false
    }

    /// Every class definition, validated (borrowing included).
    fn classes(&self) -> Result<BTreeMap<String, ClassDef>, StoreError>;

    /// Stores a class definition (validated first), replacing one of the same name.
    fn put_class(&self, class: &ClassDef) -> Result<(), StoreError>;

    /// Ids of the stored exemplars of (class, task), sorted; none is not an error.
    fn exemplar_ids(&self, class: &str, task: &str) -> Result<Vec<String>, StoreError>;

    /// The JSON text of one stored exemplar; [`StoreError::NotFound`] if it is not stored.
    fn exemplar_json(&self, class: &str, task: &str, id: &str) -> Result<Vec<u8>, StoreError>;

    /// The stored model of (class, task) as its exact JSON text (what the directory holds
    /// byte for byte), `None` if it has none. Refits compare against this text.
    fn model_json(&self, class: &str, task: &str) -> Result<Option<Vec<u8>>, StoreError>;

    /// Stores `model` and applies `change` to its exemplar set, both or neither where the
    /// backend has transactions. A backend shared by several writers refuses (with
    /// [`StoreError::Conflict`]) a model whose version is not one more than the stored
    /// one's, so two replicas cannot both publish the same version.
    fn commit_model(
        &self,
        change: ExemplarChange<'_>,
        model: ModelDoc<'_>,
    ) -> Result<(), StoreError>;

    /// Makes (class, task)'s stored model exactly `model` and its exemplar set exactly
    /// `exemplars` (seeding, export), unless the same text and exemplar set are already
    /// stored: returns whether anything changed. A newer stored version is a conflict.
    fn put_model_set(
        &self,
        model: ModelDoc<'_>,
        exemplars: &[ExemplarDoc<'_>],
    ) -> Result<bool, StoreError>;

    /// Versions of every stored model: how a replica tells what it lacks.
    fn model_versions(&self) -> Result<ModelVersions, StoreError>;

    /// Every stored outcome, oldest first.
    fn outcomes(&self) -> Result<Vec<OutcomeDoc>, StoreError>;

    /// Stores one outcome durably; storing the same id twice is a conflict.
    fn append_outcome(&self, outcome: &OutcomeDoc) -> Result<(), StoreError>;
}

/// The fields of a stored model the store itself reads.
#[derive(serde::Deserialize)]
struct ModelHeader {
    class: String,
    task: String,
    version: u64,
}

/// The version of a stored model's text, checking it is the (class, task) it is stored under.
pub fn model_version_of(
    at: &Path,
    class: &str,
    task: &str,
    text: &[u8],
) -> Result<u64, StoreError> {
    let header: ModelHeader = super::model_store::parse_json(at, text)?;
    if header.class != class || header.task != task {
        return Err(StoreError::Invalid {
            path: at.to_path_buf(),
            why: format!(
                "stored as {class}/{task} but is the model of {}/{}",
                header.class, header.task
            ),
        });
    }
    Ok(header.version)
}
