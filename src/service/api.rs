//! The service's own request and response types: what [`App`](super::App) takes and returns.
//! They are transport-free; `convert` maps protobuf onto them and `http.rs` maps JSON, so
//! the core calls behind `App` see neither.
//!
//! Strings a client sends come back in error messages and logs only through [`echo`], which
//! bounds them: a 100 KB session id must not become a 100 KB status message (it would
//! overflow the client's metadata limit) nor a 100 KB log line.

use crate::geometry::{Isometry3, Plane};
use crate::pipeline::PlanReport;

/// Longest object class, task or gripper name accepted (the store's file-name rule).
pub const MAX_NAME_LEN: usize = crate::store::MAX_NAME_LEN;
/// Longest session or plan id accepted (ids we issue are 32 hex digits).
pub const MAX_ID_LEN: usize = 64;
/// Longest outcome note accepted, bytes.
pub const MAX_NOTE_LEN: usize = 1024;
/// Characters of a client string that an error message or log line repeats.
const ECHO_CHARS: usize = 48;

/// A client string made safe to repeat: quoted, and cut after a few dozen characters with
/// its full length noted.
pub fn echo(value: &str) -> String {
    let mut chars = value.char_indices();
    match chars.nth(ECHO_CHARS) {
        None => format!("{value:?}"),
        Some((cut, _)) => format!("{:?}… ({} bytes)", &value[..cut], value.len()),
    }
}

/// Refuses a name longer than `max` bytes, naming the field (INVALID_ARGUMENT).
pub fn check_len(field: &str, value: &str, max: usize) -> Result<(), super::ServiceError> {
    if value.len() > max {
        return Err(super::ServiceError::InvalidArgument(format!(
            "{field} is {} bytes long, the limit is {max}: {}",
            value.len(),
            echo(value)
        )));
    }
    Ok(())
}

/// Who a request comes from, for the per-client session quota (see
/// `config::ClientKeySource`).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ClientId(pub String);

/// `OpenSession`.
#[derive(Debug, Clone)]
pub struct OpenSession {
    /// Object class (must have a class definition).
    pub object_class: String,
    /// The support plane.
    pub table: Plane,
    /// False when the client sent no table: `table` is then the default z = 0 until a frame
    /// without a mask is segmented, whose fitted plane becomes the session's table.
    pub table_given: bool,
    /// The robot base; `None` for the default placement.
    pub world_from_base: Option<Isometry3>,
    /// Voxel edge, metres; `None` for the default.
    pub voxel_size_m: Option<f64>,
    /// Gripper name; `None` for the server's default.
    pub gripper: Option<String>,
    /// Who opens it.
    pub client: ClientId,
}

/// The limits a session gets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionLimits {
    /// Frames per session.
    pub max_frames: u32,
    /// Pixels per frame.
    pub max_frame_pixels: u64,
    /// Bytes per session.
    pub max_memory_bytes: u64,
    /// Idle time before expiry, seconds.
    pub idle_ttl_s: f64,
}

/// `PlanGrasp`.
#[derive(Debug, Clone)]
pub struct PlanGrasps {
    /// The session.
    pub session_id: String,
    /// Task name (one of the class's tasks).
    pub task: String,
    /// The paper's baseline instead of the task model.
    pub baseline: bool,
    /// Grasps to return; `None` for the server's default.
    pub max_grasps: Option<u32>,
    /// Seed of the sampler and the surface sampling.
    pub seed: u64,
    /// Score weights (w1, w2, w3); `None` for the planner's defaults.
    pub weights: Option<[f64; 3]>,
    /// An ordered task sequence for one grasp; empty for the single `task`.
    pub tasks: Vec<String>,
}

impl PlanGrasps {
    /// The tasks planned for, in order: the sequence, or the single task.
    pub fn task_list(&self) -> Vec<String> {
        if self.tasks.is_empty() {
            vec![self.task.clone()]
        } else {
            self.tasks.clone()
        }
    }
}

/// The answer to `PlanGrasp`.
#[derive(Debug, Clone)]
pub struct PlannedGrasps {
    /// Id the robot reports outcomes against.
    pub plan_id: String,
    /// Grasps, keypoints, stage timings and drop counts.
    pub report: PlanReport,
    /// Keypoints the task model wanted that the views did not show.
    pub missing_keypoints: Vec<String>,
    /// `class/task` of the model used; empty for the baseline.
    pub model_id: String,
    /// Its version; 0 for the baseline.
    pub model_version: u64,
    /// The tasks planned for, in order.
    pub tasks: Vec<String>,
    /// For a sequence: each task's factor per returned grasp (rank order); empty otherwise.
    pub task_factors: Vec<Vec<crate::task_model::TaskFactor>>,
    /// The same for the grasp offered apart as not task-suitable.
    pub not_task_suitable_factors: Vec<crate::task_model::TaskFactor>,
    /// For a sequence without a grasp: the conflicting pair.
    pub conflict: Option<crate::task_model::TaskConflict>,
    /// Per returned grasp (rank order): its calibrated success probability.
    pub success: Vec<crate::outcomes::SuccessEstimate>,
    /// The grasp offered as not task-suitable: its calibrated probability of holding (event
    /// `held`).
    pub not_task_suitable_success: Option<crate::outcomes::SuccessEstimate>,
}

/// `ReportOutcome`.
#[derive(Debug, Clone)]
pub struct OutcomeReport {
    /// The session.
    pub session_id: String,
    /// The plan.
    pub plan_id: String,
    /// Rank of the grasp executed (1 = best).
    pub grasp_rank: u32,
    /// The object stayed in the hand.
    pub held: bool,
    /// The task could be done.
    pub task_met: bool,
    /// Free text.
    pub note: String,
    /// Sent by a tool (demo, load generator, test), not by a robot that executed the grasp:
    /// counted apart and kept out of anything that learns from outcomes.
    pub synthetic: bool,
    /// Propose the grasp's contacts as an exemplar (real, held and task met only).
    pub propose_exemplar: bool,
}

/// What `ReportOutcome` stored.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutcomeStored {
    /// Outcomes the session holds.
    pub outcomes_recorded: u32,
    /// The durable record's id.
    pub outcome_id: String,
    /// The exemplar proposal made from it, if one was asked for.
    pub proposal_id: Option<String>,
}

/// What a closed session had done.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClosedSession {
    /// Frames fused.
    pub frames_fused: u32,
    /// Plans made.
    pub plans: u32,
    /// Outcomes reported.
    pub outcomes: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn echo_bounds_what_it_repeats() {
        assert_eq!(echo("cup"), "\"cup\"");
        let long = "x".repeat(100_000);
        let echoed = echo(&long);
        assert!(echoed.len() < 80, "{echoed}");
        assert!(echoed.ends_with("(100000 bytes)"), "{echoed}");
        // Multi-byte characters are cut on a boundary.
        assert!(echo(&"é".repeat(60)).contains("(120 bytes)"));
        assert!(check_len("task", &long, MAX_NAME_LEN).is_err());
        assert!(check_len("task", "pour", MAX_NAME_LEN).is_ok());
    }
}
