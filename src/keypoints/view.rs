//! What triangulation reads from one view: the calibrated camera and the 2-D detections.
//! A full [`Frame`] carries depth, mask and colour too; a session keeps only this after the
//! depth is fused, so the observations live on as their own type instead of as frames with
//! empty buffers.

use crate::camera::{Frame, Intrinsics, Keypoint2d};
use crate::geometry::Isometry3;

/// The keypoint observations of one view: its camera and what the detector saw.
#[derive(Debug, Clone, PartialEq)]
pub struct KeypointView {
    /// The view's intrinsics.
    pub intrinsics: Intrinsics,
    /// The view's camera pose.
    pub world_from_camera: Isometry3,
    /// The 2-D detections.
    pub keypoints_2d: Vec<Keypoint2d>,
}

impl KeypointView {
    /// The observations of a frame (its depth, mask and colour are not kept).
    pub fn of_frame(frame: &Frame) -> Self {
        KeypointView {
            intrinsics: frame.intrinsics,
            world_from_camera: frame.world_from_camera,
            keypoints_2d: frame.keypoints_2d.clone(),
        }
    }

    /// Approximate heap and inline bytes held (for session memory accounting).
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of::<Self>()
            + self
                .keypoints_2d
                .iter()
                .map(|k| std::mem::size_of::<Keypoint2d>() + k.name.len())
                .sum::<usize>()
    }
}

/// A view triangulation can read: a whole [`Frame`] or a [`KeypointView`].
pub trait KeypointSource {
    /// The camera's intrinsics.
    fn intrinsics(&self) -> Intrinsics;
    /// The camera's pose.
    fn world_from_camera(&self) -> Isometry3;
    /// The 2-D detections.
    fn keypoints_2d(&self) -> &[Keypoint2d];
}

impl KeypointSource for Frame {
    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }
    fn world_from_camera(&self) -> Isometry3 {
        self.world_from_camera
    }
    fn keypoints_2d(&self) -> &[Keypoint2d] {
        &self.keypoints_2d
    }
}

impl KeypointSource for KeypointView {
    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }
    fn world_from_camera(&self) -> Isometry3 {
        self.world_from_camera
    }
    fn keypoints_2d(&self) -> &[Keypoint2d] {
        &self.keypoints_2d
    }
}
