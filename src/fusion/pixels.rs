//! Per-pixel measurement variance σ²_sens (eq. 7–9) of one frame, with the incidence angle θ
//! of eq. 9 estimated from the depth image: the pixel's neighbours are back-projected, the
//! cross product of the two tangent differences is the surface normal, and θ is its angle to
//! the viewing ray.
//!
//! Central differences over [`NORMAL_STEP_PX`] pixels are used where both neighbours are usable; at a depth edge (a
//! neighbour missing, outside the mask, or more than [`EDGE_JUMP_RATIO`] × depth away) the
//! one-sided difference toward the surface the pixel belongs to is used instead, so the
//! silhouette of an object in front of the table is not mistaken for a grazing surface.

use super::FusionConfig;
use crate::camera::Frame;
use rayon::prelude::*;

/// Depth jump, relative to the pixel's depth, that separates two surfaces (1 cm at 0.5 m).
/// A real surface only jumps that much between neighbouring pixels beyond ≈ 87° incidence,
/// which the noise model drops anyway.
const EDGE_JUMP_RATIO: f32 = 0.02;

/// Baseline of the depth differences, pixels. Per-pixel depth noise (≈ 0.3 mm) over a
/// one-pixel baseline (≈ 0.4 mm at 0.4 m) would tilt the estimated normal by tens of
/// degrees and drop good pixels as grazing; three pixels cut that error threefold while
/// staying well inside the curvature of a tabletop object. Falls back to one pixel near
/// edges and thin parts.
const NORMAL_STEP_PX: isize = 3;

/// What one frame contributes: for every pixel, its depth and σ²_sens, or NaN variance when
/// the pixel is not fused (outside the mask, no depth, out of range, or dropped).
pub(crate) struct PixelMeasurements {
    /// Row-major σ²_sens in m²; NaN = not used.
    pub variance_m2: Vec<f32>,
    /// Object pixels that carry a usable measurement.
    pub used: usize,
    /// Object pixels with a depth in range that the noise model (or a missing normal)
    /// rejected.
    pub dropped: usize,
}

/// Computes σ²_sens for every pixel of `frame` (already validated).
pub(crate) fn measure(frame: &Frame, config: &FusionConfig) -> PixelMeasurements {
    let k = &frame.intrinsics;
    let (width, height) = (k.width as usize, k.height as usize);
    let depth = &frame.depth.depth_m;
    let mask = frame.mask.as_ref().map(|m| &m.object);
    let (min_d, max_d) = (config.min_depth_m as f32, config.max_depth_m as f32);
    let usable = |i: usize| -> Option<f32> {
        if let Some(mask) = mask {
            if !mask[i] {
                return None;
            }
        }
        let d = depth[i];
        (d.is_finite() && d >= min_d && d <= max_d).then_some(d)
    };
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    let noise = config.noise;
    let mut variance_m2 = vec![f32::NAN; width * height];
    let counts: Vec<(usize, usize)> = variance_m2
        .par_chunks_mut(width)
        .enumerate()
        .map(|(y, row)| {
            let (mut used, mut dropped) = (0usize, 0usize);
            for (x, out) in row.iter_mut().enumerate() {
                let i = y * width + x;
                let Some(d) = usable(i) else { continue };
                let neighbour = |nx: isize, ny: isize, step: isize| -> Option<f32> {
                    if nx < 0 || ny < 0 || nx as usize >= width || ny as usize >= height {
                        return None;
                    }
                    let nd = usable(ny as usize * width + nx as usize)?;
                    ((nd - d).abs() <= EDGE_JUMP_RATIO * d * step as f32).then_some(nd)
                };
                let back = |px: f32, py: f32, z: f32| [(px - cx) / fx * z, (py - cy) / fy * z, z];
                let (xi, yi) = (x as isize, y as isize);
                let tangent = |a: Option<(isize, isize, f32)>, b: Option<(isize, isize, f32)>| {
                    let p = |(px, py, z): (isize, isize, f32)| back(px as f32, py as f32, z);
                    match (a, b) {
                        (Some(a), Some(b)) => Some(sub(p(b), p(a))),
                        (None, Some(b)) => Some(sub(p(b), p((xi, yi, d)))),
                        (Some(a), None) => Some(sub(p((xi, yi, d)), p(a))),
                        (None, None) => None,
                    }
                };
                let tangents = |s: isize| {
                    let left = neighbour(xi - s, yi, s).map(|z| (xi - s, yi, z));
                    let right = neighbour(xi + s, yi, s).map(|z| (xi + s, yi, z));
                    let up = neighbour(xi, yi - s, s).map(|z| (xi, yi - s, z));
                    let down = neighbour(xi, yi + s, s).map(|z| (xi, yi + s, z));
                    Some((tangent(left, right)?, tangent(up, down)?))
                };
                let Some((du, dv)) = tangents(NORMAL_STEP_PX).or_else(|| tangents(1)) else {
                    dropped += 1;
                    continue;
                };
                let n = cross(du, dv);
                let ray = back(x as f32, y as f32, 1.0);
                let n_norm = norm(n);
                let ray_norm = norm(ray);
                if n_norm.is_nan() || n_norm <= 0.0 {
                    dropped += 1;
                    continue;
                }
                let cos = (dot(n, ray).abs() / (n_norm * ray_norm)).min(1.0);
                match noise.variance_m2(d as f64, (cos as f64).acos()) {
                    Some(v) => {
                        *out = v as f32;
                        used += 1;
                    }
                    None => dropped += 1,
                }
            }
            (used, dropped)
        })
        .collect();
    let (used, dropped) = counts
        .iter()
        .fold((0, 0), |(u, d), &(cu, cd)| (u + cu, d + cd));
    PixelMeasurements {
        variance_m2,
        used,
        dropped,
    }
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f32; 3]) -> f32 {
    dot(a, a).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{DepthImage, Intrinsics, Mask};
    use crate::geometry::Isometry3;

    fn frame_of(depth: impl Fn(f32, f32) -> f32, mask: Option<Vec<bool>>) -> Frame {
        let k = Intrinsics {
            width: 64,
            height: 48,
            fx: 600.0,
            fy: 600.0,
            cx: 31.5,
            cy: 23.5,
        };
        let data = (0..48)
            .flat_map(|y| (0..64).map(move |x| (x, y)))
            .map(|(x, y)| depth(x as f32, y as f32))
            .collect();
        Frame {
            intrinsics: k,
            depth: DepthImage::from_f32_m(64, 48, data).unwrap(),
            mask: mask.map(|m| Mask::new(64, 48, m).unwrap()),
            color: None,
            world_from_camera: Isometry3::identity(),
            keypoints_2d: Vec::new(),
        }
    }

    #[test]
    fn fronto_parallel_plane_gets_the_plane_noise_only() {
        let config = FusionConfig::default();
        let m = measure(&frame_of(|_, _| 0.5, None), &config);
        assert_eq!(m.used, 64 * 48);
        assert_eq!(m.dropped, 0);
        // Only E_drms remains at normal incidence: 0.362 mm at 0.5 m (eq. 7).
        let centre = m.variance_m2[23 * 64 + 31].sqrt() * 1000.0;
        assert!((centre - 0.3620).abs() < 0.01, "centre σ {centre} mm");
    }

    #[test]
    fn tilted_plane_matches_eq_9_and_grazing_is_dropped() {
        let config = FusionConfig::default();
        // Plane z = 0.5 + tan(60°)·x in camera coordinates: incidence 60° at the centre.
        let slope = 60f32.to_radians().tan();
        let plane = |px: f32, _py: f32| {
            // Solve z = 0.5 + slope·x with x = (px - cx)/fx · z.
            let a = (px - 31.5) / 600.0;
            0.5 / (1.0 - slope * a)
        };
        let m = measure(&frame_of(plane, None), &config);
        let v = m.variance_m2[23 * 64 + 31] as f64;
        let expected = config.noise.variance_m2(0.5, 60f64.to_radians()).unwrap();
        assert!(
            (v.sqrt() - expected.sqrt()).abs() / expected.sqrt() < 0.02,
            "σ {} vs {}",
            v.sqrt(),
            expected.sqrt()
        );
        let grazing = |px: f32, _py: f32| {
            let a = (px - 31.5) / 600.0;
            0.5 / (1.0 - 85f32.to_radians().tan() * a)
        };
        let m = measure(&frame_of(grazing, None), &config);
        assert!(m.variance_m2[23 * 64 + 31].is_nan());
        assert!(m.dropped > 0);
    }

    #[test]
    fn mask_limits_pixels_and_silhouettes_use_one_sided_normals() {
        let config = FusionConfig::default();
        // A box at 0.4 m in front of a wall at 0.8 m, masked to the box.
        let inside = |x: f32, y: f32| (20.0..44.0).contains(&x) && (12.0..36.0).contains(&y);
        let mask: Vec<bool> = (0..48)
            .flat_map(|y| (0..64).map(move |x| inside(x as f32, y as f32)))
            .collect();
        let depth = move |x: f32, y: f32| if inside(x, y) { 0.4 } else { 0.8 };
        let m = measure(&frame_of(depth, Some(mask)), &config);
        assert_eq!(m.used, 24 * 24);
        // The pixel on the box's edge is fused as a head-on plane, not dropped as grazing.
        let edge = m.variance_m2[12 * 64 + 20].sqrt() as f64;
        let ray = nalgebra::Vector3::<f64>::new((20.0 - 31.5) / 600.0, (12.0 - 23.5) / 600.0, 1.0);
        let incidence = (1.0 / ray.norm()).acos();
        let expected = config.noise.variance_m2(0.4, incidence).unwrap().sqrt();
        assert!(
            (edge - expected).abs() < 1e-6,
            "edge σ {edge} vs {expected}"
        );
        assert!(m.variance_m2[5 * 64 + 5].is_nan());
    }
}
