//! Task models (sec. III-C, eq. 5–6): where on an object a given task wants the fingers.
//!
//! A task model belongs to one (class, task). For every skeleton link of the class it holds
//! one Gaussian mixture per keypoint of the link, fitted to the exemplar grasp points whose
//! nearest link it is, each point encoded relative to that keypoint ([`encoding`]). At run
//! time every surface point is assigned to its nearest link and scored with the product of
//! that link's normalised keypoint densities ([`model`]), giving `T_i ∈ [0, 1]`.
//!
//! - [`encoding`]: eq. 6, unit direction plus scale-free distance (departs from raw angles).
//! - [`exemplar`]: the expert's demonstration, validation and content-derived ids.
//! - [`model`]: [`TaskModel`], serialised JSON, and scoring.
//! - [`train`]: fitting a model from exemplars (Dirichlet-process by default, EM selectable).
//! - [`sequence`]: several tasks on one grasp, `P3 = ∏_j T_j` (eq. 5), and their conflicts.
//! - [`registry`]: every model of a model store, borrowing between classes (H2), and the
//!   add/delete/retrain core the HTTP service wraps.
//! - shipped exemplars: generated from sim's training instances by `tools::defaults`, a tool.
//! - [`gmm`]: the mixtures themselves (kg/gmm).

pub mod gmm;

pub mod encoding;
pub mod exemplar;
pub mod model;
pub mod registry;
pub mod sequence;
pub mod train;

pub use exemplar::Exemplar;
pub use model::{KeypointDensity, LinkModel, TaskModel};
pub use registry::{
    exemplar_dir, model_path, model_text, parse_model, read_exemplar, read_exemplars,
    AddedExemplar, ModelRegistry, Reconciled, ResolvedModel,
};
pub use sequence::{TaskConflict, TaskFactor, TaskSequence};
pub use train::{train, train_with, FitMethod, TrainConfig};

use crate::keypoints::KeypointError;
use crate::store::StoreError;
use gmm::GmmError;

/// Why a task model could not be trained, loaded or used.
#[derive(Debug, thiserror::Error)]
pub enum TaskModelError {
    /// The class is not defined in the model store.
    #[error("unknown object class {0:?}")]
    UnknownClass(String),
    /// The class does not support the task.
    #[error("class {class:?} has no task {task:?} (it supports: {supported})")]
    UnknownTask {
        /// The class.
        class: String,
        /// The task asked for.
        task: String,
        /// Comma-separated tasks the class has.
        supported: String,
    },
    /// A keypoint name that the class does not define.
    #[error("class {class:?} has no keypoint {name:?}")]
    UnknownKeypoint {
        /// The class.
        class: String,
        /// The offending name.
        name: String,
    },
    /// Keypoints the model needs were not given (or not triangulated).
    #[error("missing keypoints needed by the {class}/{task} model: {}", .missing.join(", "))]
    MissingKeypoints {
        /// Class of the model.
        class: String,
        /// Task of the model.
        task: String,
        /// Names that are missing.
        missing: Vec<String>,
    },
    /// A value is NaN or infinite.
    #[error("{0} is not finite (NaN or infinity)")]
    NotFinite(String),
    /// An exemplar without grasp points.
    #[error("exemplar has no grasp points")]
    NoGraspPoints,
    /// Two keypoints at (almost) the same place: no link frame can be built.
    #[error("keypoints {a:?} and {b:?} coincide ({distance_mm:.3} mm apart)")]
    CoincidingKeypoints {
        /// First keypoint.
        a: String,
        /// Second keypoint.
        b: String,
        /// Their distance, millimetres.
        distance_mm: f64,
    },
    /// The exemplar or model is for another class or task than asked.
    #[error("{what}: expected {expected:?}, got {got:?}")]
    Mismatch {
        /// What was compared.
        what: String,
        /// What was expected.
        expected: String,
        /// What was found.
        got: String,
    },
    /// The class takes this task's model from another class (H2); exemplars go there.
    #[error("class {class:?} borrows its {task:?} model from {from:?}: add exemplars to {from:?}")]
    Borrowed {
        /// The borrowing class.
        class: String,
        /// The task.
        task: String,
        /// The class that owns the model.
        from: String,
    },
    /// No trained model for this (class, task).
    #[error("no task model for {class}/{task} (no exemplars have been trained)")]
    NoModel {
        /// The class (after following a borrow).
        class: String,
        /// The task.
        task: String,
    },
    /// Nothing left to fit: every link got too few grasp points.
    #[error("cannot train {class}/{task}: {why}")]
    NoTrainingData {
        /// The class.
        class: String,
        /// The task.
        task: String,
        /// Why.
        why: String,
    },
    /// An exemplar id that is not stored.
    #[error("no exemplar with id {0:?}")]
    ExemplarNotFound(String),
    /// The same exemplar (same content, same id) is already stored.
    #[error("exemplar {0:?} is already stored")]
    ExemplarExists(String),
    /// Deleting the only exemplar would leave the (class, task) without a model.
    #[error(
        "exemplar {id:?} is the last one of {class}/{task}; upload another before deleting it"
    )]
    LastExemplar {
        /// The exemplar.
        id: String,
        /// Its class.
        class: String,
        /// Its task.
        task: String,
    },
    /// The surface to score has no points.
    #[error("surface to score is empty")]
    EmptySurface,
    /// A keypoint frame could not be built.
    #[error("keypoint frame: {0}")]
    Keypoint(#[from] KeypointError),
    /// A mixture fit failed.
    #[error("mixture fit for link {link} keypoint {keypoint:?}: {source}")]
    Fit {
        /// The link, `from->to`.
        link: String,
        /// The keypoint whose mixture failed.
        keypoint: String,
        /// The fit's error.
        source: GmmError,
    },
    /// Reading or writing the model store failed.
    #[error("model store: {0}")]
    Store(#[from] StoreError),
    /// A task sequence that cannot be planned for (empty, repeated task, mixed classes).
    #[error("task sequence: {0}")]
    Sequence(String),
}

#[cfg(test)]
mod tests;
