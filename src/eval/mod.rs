//! The paper's experiment (sec. IV, Table I and Fig. 5) reproduced in simulation (issue 5).
//!
//! - [`judge`]: the robot's "lift 10 cm and hold for 10 s" replaced by a quasi-static
//!   lift-and-hold judge that closes the planned hand on the *ground-truth* mesh and asks
//!   whether the true contacts carry the true mass ([`hold`] documents the force model).
//! - [`suitability`]: the paper's visual "does it meet the task criteria" replaced by the
//!   ground-truth part labels of `sim::task_region`.
//! - [`physics`]: the same trial simulated in a rigid-body engine (rapier3d): close at the
//!   gripper's force, lift 10 cm, hold 10 s. When it runs, its verdict is the one Table I
//!   reports, and [`agreement`] compares the two judges grasp by grasp.
//! - [`protocol`]: the trials of Table I and Fig. 5 and the H3 sweep; [`report`] lays them
//!   out like Table I with the paper's figures beside ours.
//! - [`calibration`]: the success calibration's held-out reliability (ECE, diagram) and
//!   the prior the server ships.
//! - [`real_objects`]: the same protocol on real scanned objects (`sim::ycb`).
//!
//! Departures from the paper: no physical robot. The quasi-static judge has no dynamics: the
//! lift is a load factor on gravity (1.06 g, the peak of the lift the engine simulates) and
//! the contacts are rigid except for a 1 mm pad compliance. Task suitability is decided from
//! part labels and a 5 mm hand footprint margin rather than by eye. A trial whose planner returns no grasp counts as a failure (unstable, unsuitable).

pub mod agreement;
pub mod calibration;
pub mod hold;
pub mod judge;
pub mod physics;
pub mod protocol;
pub mod real_objects;
pub mod report;
pub mod suitability;

pub use hold::{analyse_hold, ContactLoad, HoldAnalysis, HoldContact, HoldLoad};
pub use judge::{Judge, JudgeConfig, Outcome, TrueContact, Verdict, GRAVITY_M_S2};
pub use suitability::{suitability, Suitability, FOOTPRINT_MARGIN_M};

/// Why an evaluation step could not run (as opposed to a grasp failing, which is a
/// [`Verdict`]).
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A setting is out of range.
    #[error("invalid evaluation setting: {0}")]
    InvalidConfig(String),
    /// The ground-truth object is unusable.
    #[error("ground-truth object: {0}")]
    BadObject(String),
    /// A mesh could not be built.
    #[error("mesh: {0}")]
    Mesh(#[from] crate::geometry::MeshError),
    /// The gripper is invalid, or planning failed outright.
    #[error("grasp: {0}")]
    Grasp(#[from] crate::grasp::GraspError),
    /// The (class, task) has no ground-truth region.
    #[error("no task region for class {class:?}, task {task:?}")]
    UnknownTask {
        /// Class.
        class: String,
        /// Task.
        task: String,
    },
    /// A task model could not be found or used.
    #[error("task model: {0}")]
    Model(String),
    /// Fusion or keypoint triangulation failed on a scene.
    #[error("perception: {0}")]
    Perception(String),
    /// Writing the report failed.
    #[error("report {path}: {message}")]
    Report {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// A scene could not be built.
    #[error("scene: {0}")]
    Sim(#[from] crate::sim::SimError),
    /// The physics judge could not be set up.
    #[error("{0}")]
    Physics(#[from] physics::PhysicsError),
}
