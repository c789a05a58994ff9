//! What perception reads from one view once its depth is fused: the calibrated camera, the
//! 2-D detections with the depth right under them, and the view's [`Silhouette`], which shape
//! completion checks its predictions against. A full [`Frame`] carries the whole depth, mask
//! and colour too; a session keeps only this, so the observations live on as their own type
//! instead of as frames with empty buffers.

use crate::camera::{Frame, Intrinsics, Keypoint2d, Silhouette};
use crate::geometry::Isometry3;
use std::borrow::Cow;

/// Half width, pixels, of the depth window a view keeps around each detection, so that a
/// single view can still be lifted to 3-D after its depth image is dropped (see
/// `keypoints::lift_single_view`, whose default window this covers).
pub const KEPT_DEPTH_RADIUS_PX: u32 = 2;

/// The keypoint observations of one view: its camera and what the detector saw.
#[derive(Debug, Clone, PartialEq)]
pub struct KeypointView {
    /// The view's intrinsics.
    pub intrinsics: Intrinsics,
    /// The view's camera pose.
    pub world_from_camera: Isometry3,
    /// The 2-D detections.
    pub keypoints_2d: Vec<Keypoint2d>,
    /// Object depth (metres) of the pixels within [`KEPT_DEPTH_RADIUS_PX`] of a detection,
    /// as `(x, y, depth_m)`, sorted by pixel: masked-out and invalid pixels are left out.
    pub depth_near_keypoints: Vec<(u32, u32, f32)>,
    /// The view had an object mask.
    pub masked: bool,
    /// What the view saw beside the object (`None` without a mask).
    pub silhouette: Option<Silhouette>,
}

impl KeypointView {
    /// The observations of a frame (its depth, mask and colour are not kept).
    pub fn of_frame(frame: &Frame) -> Self {
        KeypointView {
            intrinsics: frame.intrinsics,
            world_from_camera: frame.world_from_camera,
            keypoints_2d: frame.keypoints_2d.clone(),
            depth_near_keypoints: kept_depth(frame),
            masked: frame.mask.is_some(),
            silhouette: Silhouette::of_frame(frame),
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
            + self.depth_near_keypoints.len() * std::mem::size_of::<(u32, u32, f32)>()
            + self.silhouette.as_ref().map_or(0, Silhouette::memory_bytes)
    }
}

/// The object depth around every finite detection of `frame`.
fn kept_depth(frame: &Frame) -> Vec<(u32, u32, f32)> {
    let (w, h) = (
        frame.intrinsics.width as i64,
        frame.intrinsics.height as i64,
    );
    let r = KEPT_DEPTH_RADIUS_PX as i64;
    let mut kept = Vec::new();
    for k in frame
        .keypoints_2d
        .iter()
        .filter(|k| k.u.is_finite() && k.v.is_finite())
    {
        let (x, y) = (k.u.round(), k.v.round());
        if !(x >= 0.0 && y >= 0.0 && x < w as f64 && y < h as f64) {
            continue;
        }
        let (x, y) = (x as i64, y as i64);
        for yy in (y - r).max(0)..=(y + r).min(h - 1) {
            for xx in (x - r).max(0)..=(x + r).min(w - 1) {
                if let Some(d) = masked_depth(frame, xx as u32, yy as u32) {
                    kept.push((xx as u32, yy as u32, d));
                }
            }
        }
    }
    kept.sort_by_key(|&(x, y, _)| (y, x));
    kept.dedup_by_key(|&mut (x, y, _)| (x, y));
    kept
}

fn masked_depth(frame: &Frame, x: u32, y: u32) -> Option<f32> {
    if frame.mask.as_ref().is_some_and(|m| !m.is_object(x, y)) {
        return None;
    }
    frame.depth.get_m(x, y)
}

/// A view perception can read: a whole [`Frame`] or a [`KeypointView`].
pub trait KeypointSource {
    /// The camera's intrinsics.
    fn intrinsics(&self) -> Intrinsics;
    /// The camera's pose.
    fn world_from_camera(&self) -> Isometry3;
    /// The 2-D detections.
    fn keypoints_2d(&self) -> &[Keypoint2d];
    /// Object depth at pixel `(x, y)`, metres: `None` where the pixel has no valid depth or
    /// lies off the object mask (or was not kept).
    fn object_depth_m(&self, x: u32, y: u32) -> Option<f32>;
    /// The view carries an object mask.
    fn has_mask(&self) -> bool;
    /// What the view saw beside the object (`None` without a mask).
    fn silhouette(&self) -> Option<Cow<'_, Silhouette>>;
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
    fn object_depth_m(&self, x: u32, y: u32) -> Option<f32> {
        masked_depth(self, x, y)
    }
    fn has_mask(&self) -> bool {
        self.mask.is_some()
    }
    fn silhouette(&self) -> Option<Cow<'_, Silhouette>> {
        Silhouette::of_frame(self).map(Cow::Owned)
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
    fn object_depth_m(&self, x: u32, y: u32) -> Option<f32> {
        self.depth_near_keypoints
            .binary_search_by_key(&(y, x), |&(px, py, _)| (py, px))
            .ok()
            .map(|i| self.depth_near_keypoints[i].2)
    }
    fn has_mask(&self) -> bool {
        self.masked
    }
    fn silhouette(&self) -> Option<Cow<'_, Silhouette>> {
        self.silhouette.as_ref().map(Cow::Borrowed)
    }
}
