//! Plausible ranges for the numbers of a capture. A capture is data from outside: a value
//! that is finite but absurd (a focal length of 1e-300 px, a camera 1e308 m away) would
//! otherwise be fused into nothing, or planned with 0 grasps, without a word. Each check
//! returns the reason, and the caller names the field.
//!
//! The bounds are generous: they refuse what no camera, robot cell or object could be, not
//! what is merely unusual.

use crate::camera::{Intrinsics, Keypoint2d};

/// Largest distance from the world origin of a camera, a table plane or a keypoint, metres.
/// A robot cell is a few metres across; a hundred leaves room for any world frame choice.
pub const MAX_WORLD_COORDINATE_M: f64 = 100.0;

/// Focal lengths in pixels: a 1-pixel-wide fisheye to a long telephoto on an 8K sensor.
pub const FOCAL_RANGE_PX: (f64, f64) = (1.0, 1.0e5);

/// How far outside the image a principal point or a 2-D keypoint may lie, in image sizes.
/// Detectors may place an occluded keypoint just beyond the border; never a whole image
/// width beyond it.
pub const IMAGE_MARGIN: f64 = 1.0;

/// Metres per depth unit: from a micrometre to a metre.
pub const DEPTH_SCALE_RANGE_M: (f64, f64) = (1.0e-6, 1.0);

/// Densities of real materials, kg/m³ (aerogel to osmium, with room on both sides).
pub const DENSITY_RANGE_KG_M3: (f64, f64) = (1.0, 30_000.0);

fn in_range(value: f64, (lo, hi): (f64, f64)) -> bool {
    value.is_finite() && value >= lo && value <= hi
}

/// The depth scale is positive and within [`DEPTH_SCALE_RANGE_M`].
pub fn depth_scale(scale_m: f64) -> Result<(), String> {
    if in_range(scale_m, DEPTH_SCALE_RANGE_M) {
        Ok(())
    } else {
        Err(format!(
            "must be within [{:e}, {}] metres per unit, got {scale_m:e}",
            DEPTH_SCALE_RANGE_M.0, DEPTH_SCALE_RANGE_M.1
        ))
    }
}

/// Focal lengths within [`FOCAL_RANGE_PX`] and a principal point at most
/// [`IMAGE_MARGIN`] image sizes outside the image. Returns the sub-field and the reason.
pub fn intrinsics(k: &Intrinsics) -> Result<(), (&'static str, String)> {
    for (name, f) in [("fx", k.fx), ("fy", k.fy)] {
        if !in_range(f, FOCAL_RANGE_PX) {
            return Err((
                name,
                format!(
                    "focal length must be within [{}, {:e}] px, got {f:e}",
                    FOCAL_RANGE_PX.0, FOCAL_RANGE_PX.1
                ),
            ));
        }
    }
    for (name, c, size) in [("cx", k.cx, k.width), ("cy", k.cy, k.height)] {
        if !within_image(c, size) {
            return Err((
                name,
                format!("principal point {c:e} px is far outside the {size}-px image"),
            ));
        }
    }
    Ok(())
}

fn within_image(coordinate_px: f64, size_px: u32) -> bool {
    let size = f64::from(size_px);
    coordinate_px.is_finite()
        && coordinate_px >= -IMAGE_MARGIN * size
        && coordinate_px <= (1.0 + IMAGE_MARGIN) * size
}

/// A 2-D keypoint lies at most [`IMAGE_MARGIN`] image sizes outside the image. Returns the
/// sub-field (`u` or `v`) and the reason.
pub fn keypoint_2d(kp: &Keypoint2d, k: &Intrinsics) -> Result<(), (&'static str, String)> {
    for (name, c, size) in [("u", kp.u, k.width), ("v", kp.v, k.height)] {
        if !within_image(c, size) {
            return Err((
                name,
                format!(
                    "pixel coordinate {c:e} is far outside the {}×{} image",
                    k.width, k.height
                ),
            ));
        }
    }
    Ok(())
}

/// Every coordinate of a world-frame point or translation within
/// ±[`MAX_WORLD_COORDINATE_M`].
pub fn world_point(p: &[f64; 3]) -> Result<(), String> {
    match p
        .iter()
        .find(|c| !(c.is_finite() && c.abs() <= MAX_WORLD_COORDINATE_M))
    {
        None => Ok(()),
        Some(c) => Err(format!(
            "coordinate {c:e} m is beyond ±{MAX_WORLD_COORDINATE_M} m of the world origin"
        )),
    }
}

/// A plane offset within ±[`MAX_WORLD_COORDINATE_M`].
pub fn plane_offset(offset_m: f64) -> Result<(), String> {
    world_point(&[offset_m, 0.0, 0.0])
        .map_err(|_| format!("offset {offset_m:e} m is beyond ±{MAX_WORLD_COORDINATE_M} m"))
}

/// A density within [`DENSITY_RANGE_KG_M3`].
pub fn density(kg_m3: f64) -> Result<(), String> {
    if in_range(kg_m3, DENSITY_RANGE_KG_M3) {
        Ok(())
    } else {
        Err(format!(
            "must be within [{}, {}] kg/m³, got {kg_m3:e}",
            DENSITY_RANGE_KG_M3.0, DENSITY_RANGE_KG_M3.1
        ))
    }
}
