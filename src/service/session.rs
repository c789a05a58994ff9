//! What the service keeps per client session around the core's
//! [`ObjectSession`](crate::pipeline::ObjectSession): who opened it, the robot base and
//! gripper it plans for, the plans it produced and the outcomes the robot reported.

use crate::geometry::Isometry3;
use crate::pipeline::ObjectSession;

/// A plan the session produced (kept so outcomes can name it).
#[derive(Debug, Clone)]
pub struct PlanSummary {
    /// Id returned to the client.
    pub plan_id: String,
    /// Requested task.
    pub task: String,
    /// `"<class>/<task>"` of the model used, or `"baseline"`.
    pub model_id: String,
    /// Version of that model (0 for the baseline).
    pub model_version: u64,
    /// Number of grasps returned.
    pub grasps: usize,
    /// The tasks planned for, in order (one for a single task).
    pub tasks: Vec<String>,
    /// Per returned grasp (rank order): what an outcome of it is calibrated and proposed
    /// with.
    pub grasp_details: Vec<GraspDetail>,
    /// The keypoints the plan used, world frame, metres.
    pub keypoints_m: std::collections::BTreeMap<String, [f64; 3]>,
}

/// A returned grasp as its outcome needs it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GraspDetail {
    /// Eq. 2's total (the success calibration's input).
    pub score: f64,
    /// The stability score (the hold calibration's input).
    pub stability: f64,
    /// The success probability given.
    pub predicted_success: f64,
    /// Its contacts, world frame, metres.
    pub contacts_m: Vec<[f64; 3]>,
}

/// What the robot reported after executing a grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The plan it came from.
    pub plan_id: String,
    /// Rank of the grasp in that plan (1 = best).
    pub grasp_rank: u32,
    /// The object stayed in the hand.
    pub held: bool,
    /// The grasp allowed the task.
    pub task_met: bool,
    /// Free text.
    pub note: String,
    /// Made up by a tool (demo, load generator, test), not executed by a robot: anything
    /// that learns or calibrates from outcomes must skip it.
    pub synthetic: bool,
}

/// Everything a service session holds.
#[derive(Debug)]
pub struct Session {
    /// The object: fused grid, keypoint observations, cached perception.
    pub object: ObjectSession,
    /// The robot base in the world.
    pub world_from_base: Isometry3,
    /// Gripper file name under `models/grippers/`.
    pub gripper: String,
    /// Plans produced.
    pub plans: Vec<PlanSummary>,
    /// Outcomes reported.
    pub outcomes: Vec<Outcome>,
    /// The client that opened it (for the per-client quota).
    pub client: String,
}

impl Session {
    /// The plan with this id, if this session produced it.
    pub fn plan(&self, plan_id: &str) -> Option<&PlanSummary> {
        self.plans.iter().find(|p| p.plan_id == plan_id)
    }
}
