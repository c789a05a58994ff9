//! Reconstruction quality against a known mesh (synthetic captures carry one).
//!
//! - accuracy: mean distance from each reconstructed point to the true surface (exact point
//!   projection on the true mesh with parry);
//! - completeness: mean distance from samples of the true surface to the nearest
//!   reconstructed point, over the part of the true surface at least one camera saw;
//! - chamfer: the mean of the two.
//!
//! A true-surface sample counts as seen when it faces the camera, projects inside a frame, onto an object
//! pixel (if the frame has a mask), and that pixel's depth agrees with the sample's depth
//! within [`SEEN_TOLERANCE_M`]. Completeness measures distances to points, so pass a cloud
//! denser than the voxel size (e.g. a fine sampling of the extracted mesh) or the spacing
//! itself shows up as error.

use super::extract::Extraction;
use crate::camera::Frame;
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{Point3, TriMesh, Vector3};
use parry3d_f64::query::PointQuery;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Depth agreement for "this camera saw this true-surface point": a few times the sensor
/// noise at tabletop range plus the renderer's quantisation (1 mm depth units).
pub const SEEN_TOLERANCE_M: f64 = 0.003;

/// True-surface samples per m² for completeness (one per mm²), capped.
const TRUTH_SAMPLES_PER_M2: f64 = 1.0e6;
const MAX_TRUTH_SAMPLES: usize = 200_000;

/// The three figures of issue 2, millimetres.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SurfaceMetrics {
    /// Mean distance from reconstructed points to the true mesh, mm.
    pub accuracy_mm: f64,
    /// Mean distance from seen true-surface samples to the reconstruction, mm.
    pub completeness_mm: f64,
    /// Mean of accuracy and completeness, mm.
    pub chamfer_mm: f64,
    /// How many true-surface samples were seen by a camera (the completeness population).
    pub seen_samples: usize,
}

/// Accuracy, completeness and chamfer of `points` against `truth` as seen by `frames`.
/// Degenerate input (no points, an empty true mesh, nothing seen) gives NaN for the
/// figures it makes undefined, never a panic.
pub fn surface_metrics(points: &[Point3], truth: &TriMesh, frames: &[Frame]) -> SurfaceMetrics {
    let accuracy_mm = match truth.to_parry() {
        Ok(parry) if !points.is_empty() => {
            // Collected, then summed in order: a parallel sum would change in the last digit
            // from run to run.
            let distances: Vec<f64> = points
                .par_iter()
                .map(|p| {
                    let projection = parry.project_local_point(p, false);
                    (projection.point - p).norm()
                })
                .collect();
            let total: f64 = distances.iter().sum();
            total / points.len() as f64 * 1000.0
        }
        _ => f64::NAN,
    };
    let count = ((truth.area_m2() * TRUTH_SAMPLES_PER_M2) as usize).min(MAX_TRUTH_SAMPLES);
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
    let samples = truth.sample_uniform(count, &mut rng);
    let seen: Vec<Point3> = samples
        .par_iter()
        .filter(|&&(p, t)| {
            let normal = truth.triangle_normal(t);
            frames.iter().any(|f| seen_by(f, &p, &normal))
        })
        .map(|&(p, _)| p)
        .collect();
    let index = PointIndex::new(points);
    let completeness_mm = if seen.is_empty() || index.is_empty() {
        f64::NAN
    } else {
        let distances: Vec<f64> = seen
            .par_iter()
            .map(|p| index.nearest(p).map_or(0.0, |(_, d)| d))
            .collect();
        let total: f64 = distances.iter().sum();
        total / seen.len() as f64 * 1000.0
    };
    SurfaceMetrics {
        accuracy_mm,
        completeness_mm,
        chamfer_mm: 0.5 * (accuracy_mm + completeness_mm),
        seen_samples: seen.len(),
    }
}

/// [`surface_metrics`] on a dense sampling of the extracted mesh (spacing ≤ `spacing_m`),
/// so the figures measure the surface, not the gaps of the planner's point cloud.
pub fn extraction_metrics(
    extraction: &Extraction,
    truth: &TriMesh,
    frames: &[Frame],
    spacing_m: f64,
) -> SurfaceMetrics {
    let spacing = if spacing_m.is_finite() && spacing_m > 0.0 {
        spacing_m
    } else {
        0.0005
    };
    let count = ((extraction.mesh.area_m2() / (spacing * spacing)) as usize).clamp(1, 400_000);
    let mut rng = ChaCha8Rng::seed_from_u64(0xd15c);
    let points: Vec<Point3> = extraction
        .mesh
        .sample_uniform(count, &mut rng)
        .into_iter()
        .map(|(p, _)| p)
        .collect();
    surface_metrics(&points, truth, frames)
}

fn seen_by(frame: &Frame, p: &Point3, normal: &Vector3) -> bool {
    // The back of a surface is never seen, even where its depth matches the front (the
    // underside of an object next to its visible bottom edge).
    let to_camera = frame.world_from_camera.translation.vector - p.coords;
    if normal.dot(&to_camera) <= 0.0 {
        return false;
    }
    let in_camera = frame.world_from_camera.inverse_transform_point(p);
    let Some((u, v)) = frame.intrinsics.project(&in_camera) else {
        return false;
    };
    let (x, y) = (u.round(), v.round());
    let k = &frame.intrinsics;
    if !(x >= 0.0 && y >= 0.0 && x < k.width as f64 && y < k.height as f64) {
        return false;
    }
    let (x, y) = (x as u32, y as u32);
    if frame.depth.width != k.width || frame.depth.height != k.height {
        return false;
    }
    if let Some(mask) = &frame.mask {
        if mask.width != k.width || mask.height != k.height || !mask.is_object(x, y) {
            return false;
        }
    }
    frame
        .depth
        .get_m(x, y)
        .is_some_and(|d| (d as f64 - in_camera.z).abs() <= SEEN_TOLERANCE_M)
}
