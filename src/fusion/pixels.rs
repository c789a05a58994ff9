//! Per-pixel measurement variance σ²_sens (eq. 7–9) of one frame, with the incidence angle θ
//! of eq. 9 estimated from the depth image itself. No pixel is dropped for its incidence:
//! eq. 9 is evaluated with θ clamped just short of π/2
//! ([`crate::camera::NoiseModel::fusion_variance_m2`]), so grazing pixels weigh little.
//!
//! The normal comes from back-projected points, but not from single neighbouring pixels:
//! eq. 9 gives millimetres of depth noise at 50–65° incidence, and over a one-pixel baseline
//! (≈ 0.4 mm at 0.4 m) that noise turns the normal at random, so whole side faces would be
//! weighed as grazing. Instead each pixel's neighbourhood is summarised by the centroid of
//! the back-projected object pixels in a (2R+1)² window ([`WINDOW_RADIUS_PX`], from integral
//! images, O(1) per pixel), and the tangents are differences of the centroids
//! [`STEP_PX`] pixels left/right and up/down. Centroids are averages of real surface points,
//! so a window cut by the mask edge still lies on the surface: silhouettes are not mistaken
//! for grazing surfaces. A neighbour centroid whose depth is more than [`EDGE_JUMP_RATIO`] ×
//! depth away belongs to another surface; the one-sided difference is used instead.

use super::FusionConfig;
use crate::camera::Frame;
use rayon::prelude::*;

/// Depth jump, relative to the pixel's depth, that separates two surfaces (≈ 1.7 cm at
/// 0.42 m between centroids [`STEP_PX`] apart: only beyond ≈ 83° incidence, where eq. 9
/// already gives a variance that counts for nothing, does one surface change that much).
const EDGE_JUMP_RATIO: f64 = 0.04;

/// Half-size of the averaging window, pixels (11×11 ≈ 4.6 mm at 0.42 m: noise on the
/// centroid falls elevenfold, curvature of tabletop objects barely shows).
const WINDOW_RADIUS_PX: usize = 5;

/// Distance between the centroids whose difference is a tangent, pixels.
const STEP_PX: usize = 5;

/// What one frame contributes: for every pixel, σ²_sens, or NaN when the pixel is not fused
/// (outside the mask, no depth, out of range, or no normal could be estimated).
pub(crate) struct PixelMeasurements {
    /// Row-major σ²_sens in m²; NaN = not used.
    pub variance_m2: Vec<f32>,
    /// Object pixels that carry a usable measurement.
    pub used: usize,
    /// Of `used`, those whose estimated incidence exceeds the noise model's sensor limit
    /// (`max_incidence_rad`): fused with eq. 9's large variance instead of dropped.
    pub grazing: usize,
    /// Object pixels with a depth in range that have too few object neighbours for a
    /// normal (isolated specks).
    pub dropped: usize,
    /// Image rows `[first, last + 1)` that hold a usable pixel (`[0, 0)` for none).
    pub rows: [usize; 2],
}

/// Summed-area tables of the back-projected usable points over a pixel rectangle.
struct Integral {
    x0: usize,
    y0: usize,
    w: usize,
    h: usize,
    /// (w + 1) × (h + 1) entries of [count, Σx, Σy, Σz].
    sums: Vec<[f64; 4]>,
}

impl Integral {
    /// `points` covers exactly `bbox`, row-major.
    fn build(points: &[Option<[f64; 3]>], bbox: [usize; 4]) -> Self {
        let [x0, y0, x1, y1] = bbox;
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let mut sums = vec![[0.0f64; 4]; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = [0.0f64; 4];
            for x in 0..w {
                if let Some(p) = points[y * w + x] {
                    row[0] += 1.0;
                    row[1] += p[0];
                    row[2] += p[1];
                    row[3] += p[2];
                }
                let above = sums[y * (w + 1) + x + 1];
                sums[(y + 1) * (w + 1) + x + 1] = std::array::from_fn(|c| above[c] + row[c]);
            }
        }
        Integral { x0, y0, w, h, sums }
    }

    /// Centroid of the usable points in the window of radius `r` around image pixel
    /// `(px, py)`, if it holds at least a quarter of a full window.
    fn centroid(&self, px: isize, py: isize, r: usize) -> Option<[f64; 3]> {
        let r = r as isize;
        let lx = (px - r - self.x0 as isize).max(0) as usize;
        let ly = (py - r - self.y0 as isize).max(0) as usize;
        let hx = (px + r + 1 - self.x0 as isize).min(self.w as isize);
        let hy = (py + r + 1 - self.y0 as isize).min(self.h as isize);
        if hx <= lx as isize || hy <= ly as isize {
            return None;
        }
        let (hx, hy) = (hx as usize, hy as usize);
        let at = |x: usize, y: usize| &self.sums[y * (self.w + 1) + x];
        let s: [f64; 4] =
            std::array::from_fn(|c| at(hx, hy)[c] - at(lx, hy)[c] - at(hx, ly)[c] + at(lx, ly)[c]);
        let full = ((2 * r + 1) * (2 * r + 1)) as f64;
        (s[0] >= 0.25 * full).then(|| [s[1] / s[0], s[2] / s[0], s[3] / s[0]])
    }
}

/// Computes σ²_sens for every pixel of `frame` (already validated).
pub(crate) fn measure(frame: &Frame, config: &FusionConfig) -> PixelMeasurements {
    let k = &frame.intrinsics;
    let (width, height) = (k.width as usize, k.height as usize);
    let depth = &frame.depth.depth_m;
    let mask = frame.mask.as_ref().map(|m| &m.object);
    let (min_d, max_d) = (config.min_depth_m, config.max_depth_m);
    let usable = |i: usize| {
        let d = depth[i] as f64;
        mask.is_none_or(|m| m[i]) && d.is_finite() && d >= min_d && d <= max_d
    };
    let mut variance_m2 = vec![f32::NAN; width * height];
    let Some(bbox) = bounding_box(&usable, mask.map(|m| m.as_slice()), width, height) else {
        return PixelMeasurements {
            variance_m2,
            used: 0,
            grazing: 0,
            dropped: 0,
            rows: [0, 0],
        };
    };
    // Back-projected points of the bounding box only: the object covers a small part of
    // a 1280×720 frame.
    let bw = bbox[2] - bbox[0] + 1;
    let points: Vec<Option<[f64; 3]>> = (0..bw * (bbox[3] - bbox[1] + 1))
        .into_par_iter()
        .map(|j| {
            let (x, y) = (bbox[0] + j % bw, bbox[1] + j / bw);
            let i = y * width + x;
            if !usable(i) {
                return None;
            }
            let d = depth[i] as f64;
            Some([
                (x as f64 - k.cx) / k.fx * d,
                (y as f64 - k.cy) / k.fy * d,
                d,
            ])
        })
        .collect();
    let integral = Integral::build(&points, bbox);
    let noise = config.noise;
    let (r, s) = (WINDOW_RADIUS_PX, STEP_PX as isize);
    let counts: Vec<[usize; 3]> = variance_m2
        .par_chunks_mut(width)
        .enumerate()
        .map(|(y, row)| {
            let (mut used, mut grazing, mut dropped) = (0usize, 0usize, 0usize);
            if y < bbox[1] || y > bbox[3] {
                return [0, 0, 0];
            }
            for x in bbox[0]..=bbox[2] {
                let Some(p) = points[(y - bbox[1]) * bw + x - bbox[0]] else {
                    continue;
                };
                let d = p[2];
                let (xi, yi) = (x as isize, y as isize);
                let centre = integral.centroid(xi, yi, r).unwrap_or(p);
                let near = |c: [f64; 3]| (c[2] - d).abs() <= EDGE_JUMP_RATIO * d;
                let at = |dx: isize, dy: isize| {
                    integral.centroid(xi + dx, yi + dy, r).filter(|c| near(*c))
                };
                let tangent = |a: Option<[f64; 3]>, b: Option<[f64; 3]>| match (a, b) {
                    (Some(a), Some(b)) => Some(sub(b, a)),
                    (None, Some(b)) => Some(sub(b, centre)),
                    (Some(a), None) => Some(sub(centre, a)),
                    (None, None) => None,
                };
                let du = tangent(at(-s, 0), at(s, 0));
                let dv = tangent(at(0, -s), at(0, s));
                let (Some(du), Some(dv)) = (du, dv) else {
                    dropped += 1;
                    continue;
                };
                let n = cross(du, dv);
                let n_norm = norm(n);
                if n_norm.is_nan() || n_norm <= 0.0 {
                    dropped += 1;
                    continue;
                }
                let incidence = (dot(n, p).abs() / (n_norm * norm(p))).min(1.0).acos();
                match noise.fusion_variance_m2(d, incidence) {
                    Some(v) => {
                        row[x] = v as f32;
                        used += 1;
                        grazing += usize::from(incidence > noise.max_incidence_rad);
                    }
                    None => dropped += 1,
                }
            }
            [used, grazing, dropped]
        })
        .collect();
    let [used, grazing, dropped] = counts
        .iter()
        .fold([0; 3], |a, c| [a[0] + c[0], a[1] + c[1], a[2] + c[2]]);
    PixelMeasurements {
        variance_m2,
        used,
        grazing,
        dropped,
        rows: [bbox[1], bbox[3] + 1],
    }
}

/// `[x0, y0, x1, y1]` (inclusive) of the usable pixels. With a mask, each row's search
/// starts at its first and last object pixel (a plain byte scan): the object covers a small
/// part of the frame, and testing the depth of every background pixel would dominate.
fn bounding_box(
    usable: &(impl Fn(usize) -> bool + Sync),
    mask: Option<&[bool]>,
    width: usize,
    height: usize,
) -> Option<[usize; 4]> {
    let rows: Vec<Option<(usize, usize)>> = (0..height)
        .into_par_iter()
        .map(|y| {
            let row = y * width;
            let (lo, hi) = match mask {
                Some(m) => {
                    let r = m.get(row..row + width)?;
                    (r.iter().position(|&b| b)?, r.iter().rposition(|&b| b)?)
                }
                None => (0, width.checked_sub(1)?),
            };
            let first = (lo..=hi).find(|&x| usable(row + x))?;
            let last = (first..=hi).rev().find(|&x| usable(row + x))?;
            Some((first, last))
        })
        .collect();
    let y0 = rows.iter().position(Option::is_some)?;
    let y1 = rows.iter().rposition(Option::is_some)?;
    let (x0, x1) = rows
        .iter()
        .flatten()
        .fold((usize::MAX, 0), |(lo, hi), &(a, b)| (lo.min(a), hi.max(b)));
    Some([x0, y0, x1, y1])
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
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
    fn tilted_plane_matches_eq_9_and_grazing_is_kept_with_little_weight() {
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
        // 75°: beyond the sensor's 70° limit, so the sensor would drop it; fusion keeps it
        // with eq. 9's variance (σ ≈ 19 mm, against 0.36 mm head-on).
        let grazing = |px: f32, _py: f32| {
            let a = (px - 31.5) / 600.0;
            0.5 / (1.0 - 75f32.to_radians().tan() * a)
        };
        let m = measure(&frame_of(grazing, None), &config);
        let v = m.variance_m2[23 * 64 + 31] as f64;
        let expected = config
            .noise
            .fusion_variance_m2(0.5, 75f64.to_radians())
            .unwrap();
        assert!(
            (v.sqrt() - expected.sqrt()).abs() / expected.sqrt() < 0.05,
            "grazing σ {} vs {}",
            v.sqrt(),
            expected.sqrt()
        );
        assert_eq!(m.dropped, 0);
        assert!(m.grazing > 0 && m.grazing <= m.used);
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
