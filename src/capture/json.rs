//! The serde shape of `capture.json`, exactly as issue 2 specifies it. Kept apart from the
//! validated in-memory [`super::Capture`] so the wire format cannot drift by accident.

use crate::camera::{Intrinsics, Keypoint2d};
use crate::geometry::PoseJson;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The format string every capture carries.
pub const FORMAT: &str = "keygrasp-capture/1";

#[derive(Debug, Serialize, Deserialize)]
pub(super) struct CaptureJson {
    pub format: String,
    pub object_class: String,
    pub depth_scale: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<TableJson>,
    pub frames: Vec<FrameJson>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keypoints_3d: Option<BTreeMap<String, [f64; 3]>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_truth: Option<GroundTruthJson>,
}

#[derive(Debug, Serialize, Deserialize)]
pub(super) struct TableJson {
    pub normal: [f64; 3],
    pub offset: f64,
}

#[derive(Debug, Serialize, Deserialize)]
pub(super) struct FrameJson {
    pub depth: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub color: Option<String>,
    pub intrinsics: Intrinsics,
    pub world_from_camera: PoseJson,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keypoints_2d: Option<Vec<Keypoint2d>>,
}

#[derive(Debug, Serialize, Deserialize)]
pub(super) struct GroundTruthJson {
    pub mesh: String,
    #[serde(default)]
    pub keypoints: BTreeMap<String, [f64; 3]>,
    /// Extension over issue 2: the density of each part named by the mesh's face labels,
    /// so an evaluation can compute mass and centre of mass from a capture alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parts: Option<Vec<PartJson>>,
}

#[derive(Debug, Serialize, Deserialize)]
pub(super) struct PartJson {
    pub name: String,
    pub density_kg_m3: f64,
}
