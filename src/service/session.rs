//! What one session holds between calls: the object's class, the scene (table, robot base,
//! gripper), the fused pSDF grid and the keypoint observations of every frame, the plans it
//! produced and the outcomes the robot reported.
//!
//! Depth buffers are dropped as soon as a frame is fused (the grid holds what they said), so a
//! session's memory is the grid plus a few hundred bytes per frame, plus the last perception
//! (a few MB) kept for the next plan.

use crate::camera::{DepthImage, Frame, Intrinsics, Keypoint2d};
use crate::fusion::PsdfGrid;
use crate::geometry::{Isometry3, Plane, Point3};
use crate::grasp::PlanningScene;
use crate::pipeline::perceive::Perception;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The 2-D keypoint observations of one frame, kept for triangulation after its depth is
/// fused and dropped.
#[derive(Debug, Clone)]
pub struct KeypointView {
    /// The frame's intrinsics.
    pub intrinsics: Intrinsics,
    /// The frame's camera pose.
    pub world_from_camera: Isometry3,
    /// What the detector saw.
    pub keypoints_2d: Vec<Keypoint2d>,
}

impl KeypointView {
    /// Bytes this view holds (for the memory limit).
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of::<Self>()
            + self
                .keypoints_2d
                .iter()
                .map(|k| std::mem::size_of::<Keypoint2d>() + k.name.len())
                .sum::<usize>()
    }
}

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
}

/// What the robot reported after executing a grasp.
#[derive(Debug, Clone)]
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

/// Everything a session holds.
pub struct Session {
    /// Object class (validated against the class definitions at open).
    pub object_class: String,
    /// The support plane.
    pub table: Plane,
    /// The robot base in the world.
    pub world_from_base: Isometry3,
    /// Gripper file name under `models/grippers/`.
    pub gripper: String,
    /// The fused grid.
    pub grid: PsdfGrid,
    /// Frames fused so far.
    pub frames_fused: u32,
    /// Keypoint observations of every fused frame.
    pub keypoint_views: Vec<KeypointView>,
    /// 3-D keypoints the client sent (the latest value of each name wins).
    pub given_keypoints_3d: BTreeMap<String, Point3>,
    /// Plans produced.
    pub plans: Vec<PlanSummary>,
    /// Outcomes reported.
    pub outcomes: Vec<Outcome>,
    /// The last perception (extracted surface and triangulated keypoints), reused by later
    /// plans until another frame is fused: planning every task of an object extracts once.
    pub perception: Option<CachedPerception>,
}

/// A perception and what it was computed from.
pub struct CachedPerception {
    /// `frames_fused` when it was extracted.
    pub frames_fused: u32,
    /// The extraction's sampling seed.
    pub seed: u64,
    /// The result.
    pub perception: Arc<Perception>,
    /// Its surface indexed for the planner against the session's table.
    pub scene: Arc<PlanningScene>,
}

impl CachedPerception {
    /// Approximate bytes held: mesh, per-vertex sigma, surface points and the planner's
    /// indexes.
    pub fn memory_bytes(&self) -> usize {
        let e = &self.perception.extraction;
        e.mesh.vertices.len() * (24 + 8)
            + e.mesh.triangles.len() * 12
            + e.surface.len() * 72
            + self.scene.memory_bytes()
    }
}

impl Session {
    /// Bytes held: the grid, the observations and the cached perception.
    pub fn memory_bytes(&self) -> usize {
        self.grid.memory_bytes()
            + self.observation_bytes()
            + self
                .perception
                .as_ref()
                .map_or(0, CachedPerception::memory_bytes)
    }

    /// Bytes held besides the grid.
    pub fn observation_bytes(&self) -> usize {
        self.keypoint_views
            .iter()
            .map(KeypointView::memory_bytes)
            .sum::<usize>()
            + self.given_keypoints_3d.len() * 64
    }

    /// The frames as triangulation needs them: intrinsics, pose and 2-D keypoints. Their
    /// depth buffers were dropped after fusion (triangulation reads no depth), so each
    /// frame carries an empty depth image of the right size.
    pub fn keypoint_frames(&self) -> Vec<Frame> {
        self.keypoint_views
            .iter()
            .map(|v| Frame {
                intrinsics: v.intrinsics,
                depth: DepthImage {
                    width: v.intrinsics.width,
                    height: v.intrinsics.height,
                    depth_m: Vec::new(),
                },
                mask: None,
                color: None,
                world_from_camera: v.world_from_camera,
                keypoints_2d: v.keypoints_2d.clone(),
            })
            .collect()
    }

    /// The plan with this id, if this session produced it.
    pub fn plan(&self, plan_id: &str) -> Option<&PlanSummary> {
        self.plans.iter().find(|p| p.plan_id == plan_id)
    }
}
