//! [`StateStore`]: what changes at run time (class definitions, exemplars, fitted models and
//! their versions, reported outcomes), behind one trait with two implementations: the
//! `models/` directory ([`ModelStore`](super::ModelStore), the default) and PostgreSQL
//! ([`PgStore`](super::PgStore)). Grippers and the arm stay files shipped with the binary.
//!
//! The trait is synchronous, as the registry that drives it is: retraining runs on blocking
//! threads, never on the async runtime. The one write that matters for consistency is
//! [`StateStore::commit_model`]: a model's new version together with the exemplar change
//! that produced it. The directory writes the exemplar file, then the model file (a crash
//! between the two is put right at start by refitting); PostgreSQL does both in one
//! transaction.

use super::StoreError;
use crate::keypoints::ClassDef;
use crate::outcomes::OutcomeRecord;
use crate::task_model::{Exemplar, TaskModel};
use std::collections::BTreeMap;

/// The change of a (class, task)'s exemplar set that a new model version goes with.
#[derive(Debug, Clone, Copy)]
pub enum ExemplarChange<'a> {
    /// The model was refitted from the stored exemplars (reconciliation, retraining).
    None,
    /// The exemplar is stored with the model.
    Add(&'a Exemplar),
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

    /// One stored exemplar; [`StoreError::NotFound`] if it is not stored.
    fn exemplar(&self, class: &str, task: &str, id: &str) -> Result<Exemplar, StoreError>;

    /// The stored model of (class, task) as its exact JSON text (what the directory holds
    /// byte for byte), `None` if it has none. Refits compare against this text.
    fn model_json(&self, class: &str, task: &str) -> Result<Option<Vec<u8>>, StoreError>;

    /// Stores `model` and applies `change` to its exemplar set, both or neither where the
    /// backend has transactions. A backend shared by several writers refuses (with
    /// [`StoreError::Conflict`]) a model whose version is not one more than the stored
    /// one's, so two replicas cannot both publish the same version.
    fn commit_model(&self, change: ExemplarChange<'_>, model: &TaskModel)
        -> Result<(), StoreError>;

    /// Makes (class, task)'s stored model exactly `text` (the JSON of `model`, kept byte for
    /// byte) and its exemplar set exactly `exemplars` (seeding, export), unless the same
    /// text and exemplar set are already stored: returns whether anything changed. A newer
    /// stored version is a conflict.
    fn put_model_set(
        &self,
        model: &TaskModel,
        text: &[u8],
        exemplars: &[Exemplar],
    ) -> Result<bool, StoreError>;

    /// Versions of every stored model: how a replica tells what it lacks.
    fn model_versions(&self) -> Result<ModelVersions, StoreError>;

    /// Every stored outcome, oldest first.
    fn outcomes(&self) -> Result<Vec<OutcomeRecord>, StoreError>;

    /// Stores one outcome durably; storing the same id twice is a conflict.
    fn append_outcome(&self, record: &OutcomeRecord) -> Result<(), StoreError>;
}

/// The text a model is stored as: pretty JSON and a newline, as the directory writes it.
pub fn model_text(model: &TaskModel) -> Result<Vec<u8>, StoreError> {
    let mut text = serde_json::to_vec_pretty(model).map_err(|e| StoreError::Serialise {
        path: crate::task_model::model_path(&model.class, &model.task),
        message: e.to_string(),
    })?;
    text.push(b'\n');
    Ok(text)
}

/// Parses a stored model and checks it is the (class, task) it is stored under.
pub fn parse_model(
    where_: &std::path::Path,
    class: &str,
    task: &str,
    text: &[u8],
) -> Result<TaskModel, StoreError> {
    let model: TaskModel = super::model_store::parse_json(where_, text)?;
    if model.class != class || model.task != task {
        return Err(StoreError::Invalid {
            path: where_.to_path_buf(),
            why: format!(
                "stored as {class}/{task} but is the model of {}",
                model.id()
            ),
        });
    }
    Ok(model)
}
