//! The whole method as one call per step, shared by the CLI, the service and the evaluation.
//!
//! - [`perceive`]: surface extraction and keypoint triangulation (sec. III-A);
//! - [`plan`]: task scoring and grasp planning (sec. III-C, III-D);
//! - [`sequence`]: planning for an ordered list of tasks (eq. 5's product over tasks);
//! - [`ObjectSession`]: the stateful object the three callers hold — fusion under a memory
//!   budget, keypoint observations, and the cached perception and planning scene;
//! - [`StageTimings`] and [`DropCounts`]: what a plan cost and what it dropped.

pub mod memory;
pub mod perceive;
pub mod plan;
pub mod sequence;
pub mod session;
pub mod timings;

pub use memory::{MemoryBudget, MemoryPool};
pub use perceive::{PerceiveError, Perception};
pub use plan::{PipelineError, PlanReport, TaskScorer};
pub use sequence::{plan_sequence, SequencePlan};
pub use session::{
    FrameSegmentation, IntegrateReport, ObjectSession, Observation, PerceivedScene, PlanRequest,
    SessionError, SessionPlan,
};
pub use timings::{drop_counts, DropCounts, StageTimings};
