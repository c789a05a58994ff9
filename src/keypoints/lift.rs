//! Single-view keypoints: a 2-D detection lifted to 3-D with the depth under it.
//!
//! The paper triangulates keypoints from several views (sec. III-C); one RGB-D view has no
//! second ray, but it has depth. The depth at a keypoint's pixel is the median of the valid
//! depths in a small window around it (on object pixels when the frame has a mask), which
//! is robust to the dropouts and flying pixels of a stereo or structured-light sensor at an
//! object's edge. The lifted point lies on the visible surface: a keypoint defined inside the
//! object (a cup's axis) comes out on the surface in front of it, which completion's axis fit
//! corrects for the symmetries it uses.

use super::KeypointSource;
use super::{KeypointError, Keypoints3d, Triangulation};

/// How a keypoint's depth is read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftConfig {
    /// Half width of the square window, pixels (2 → 5 × 5).
    pub window_radius_px: u32,
    /// Fewest valid depths in the window.
    pub min_valid: usize,
    /// Detections below this confidence are ignored (as in triangulation).
    pub min_confidence: f64,
}

impl Default for LiftConfig {
    /// A 5 × 5 window, 3 valid pixels: small enough to stay on a mug's handle at 1 m.
    fn default() -> Self {
        LiftConfig {
            window_radius_px: 2,
            min_valid: 3,
            min_confidence: 0.3,
        }
    }
}

/// Median valid depth in the window around `(u, v)`, metres, or why there is none.
fn depth_under<V: KeypointSource>(
    frame: &V,
    u: f64,
    v: f64,
    config: &LiftConfig,
) -> Result<f64, String> {
    let k = frame.intrinsics();
    let (x, y) = (u.round(), v.round());
    if !(x >= 0.0 && y >= 0.0 && x < k.width as f64 && y < k.height as f64) {
        return Err(format!(
            "pixel ({u:.1}, {v:.1}) is outside the {}×{} image",
            k.width, k.height
        ));
    }
    let (x, y) = (x as i64, y as i64);
    let r = config.window_radius_px as i64;
    let mut depths = Vec::new();
    for yy in (y - r).max(0)..=(y + r).min(k.height as i64 - 1) {
        for xx in (x - r).max(0)..=(x + r).min(k.width as i64 - 1) {
            let (xx, yy) = (xx as u32, yy as u32);
            if let Some(d) = frame.object_depth_m(xx, yy) {
                depths.push(d as f64);
            }
        }
    }
    if depths.len() < config.min_valid {
        return Err(format!(
            "{} valid depth pixel(s) in the {}×{} window around ({u:.1}, {v:.1}){}, need {}",
            depths.len(),
            2 * r + 1,
            2 * r + 1,
            if frame.has_mask() { " on the mask" } else { "" },
            config.min_valid
        ));
    }
    let mid = depths.len() / 2;
    let (_, median, _) = depths.select_nth_unstable_by(mid, f64::total_cmp);
    Ok(*median)
}

/// Places each keypoint of `names`: from `given_3d` if it is there, else lifted from the
/// frame's most confident detection of it. A keypoint with no detection is reported missing;
/// a detection with no depth under it is an error, since the client sent a keypoint the
/// sensor cannot place.
pub fn lift_single_view<V: KeypointSource>(
    frame: &V,
    names: &[String],
    given_3d: &Keypoints3d,
    config: &LiftConfig,
) -> Result<Triangulation, KeypointError> {
    let mut result = Triangulation::default();
    for name in names {
        if result.keypoints.contains_key(name) || result.missing.contains(name) {
            continue;
        }
        if let Some(p) = given_3d
            .get(name)
            .filter(|p| p.coords.iter().all(|c| c.is_finite()))
        {
            result.keypoints.insert(name.clone(), *p);
            continue;
        }
        let detection = frame
            .keypoints_2d()
            .iter()
            .filter(|k| {
                k.name == *name && k.confidence >= config.min_confidence && k.confidence <= 1.0
            })
            .filter(|k| k.u.is_finite() && k.v.is_finite())
            .max_by(|a, b| a.confidence.total_cmp(&b.confidence));
        let Some(detection) = detection else {
            result.missing.push(name.clone());
            result
                .missing_reason
                .insert(name.clone(), "not detected in the single view".into());
            continue;
        };
        let depth = depth_under(frame, detection.u, detection.v, config).map_err(|why| {
            KeypointError::NoDepth {
                name: name.clone(),
                why,
            }
        })?;
        let in_camera = frame
            .intrinsics()
            .backproject(detection.u, detection.v, depth);
        result
            .keypoints
            .insert(name.clone(), frame.world_from_camera() * in_camera);
        result.inlier_frames.insert(name.clone(), vec![0]);
    }
    result.missing.sort();
    Ok(result)
}
