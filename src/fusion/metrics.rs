//! Reconstruction quality against a known mesh (synthetic captures carry one).
//!
//! - accuracy: mean distance from each reconstructed point to the true surface (exact point
//!   projection on the true mesh with parry);
//! - completeness: mean distance from samples of the true surface to the nearest
//!   reconstructed point, over the part of the true surface at least one camera saw;
//! - chamfer: the mean of the two;
//! - normal error: the angle between each surface point's recovered normal and the true
//!   mesh's outward normal at the point's projection, over observed points only (the
//!   projection is seen by a camera, as below), which is what eq. 3's friction cone reads.
//!
//! A true-surface sample counts as seen when it faces the camera, projects inside a frame, onto an object
//! pixel (if the frame has a mask), and that pixel's depth agrees with the sample's depth
//! within [`SEEN_TOLERANCE_M`]. Completeness measures distances to points, so pass a cloud
//! denser than the voxel size (e.g. a fine sampling of the extracted mesh) or the spacing
//! itself shows up as error.

use super::extract::Extraction;
use crate::camera::Frame;
use crate::geometry::neighbours::PointIndex;
use crate::geometry::Surface;
use crate::geometry::{Point3, TriMesh, Vector3};
use parry3d_f64::query::{PointQuery, PointQueryWithLocation};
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

/// True when a true surface sample `p` with outward `normal` was seen by `frame`: it faces the
/// camera and lands on an object pixel whose depth agrees within [`SEEN_TOLERANCE_M`].
pub fn seen_by(frame: &Frame, p: &Point3, normal: &Vector3) -> bool {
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

/// Surface points farther than this from the true mesh are not scored for their normal: their
/// "true normal" would be that of whatever part happens to be nearest (a stray fragment).
pub const NORMAL_MAX_DISTANCE_M: f64 = 0.004;

/// Radius over which the truth's normal is averaged for [`NormalErrors::observed_smoothed_deg`]:
/// one default voxel, the finest scale the fused field resolves.
pub const TRUTH_NORMAL_RADIUS_M: f64 = 0.002;

/// Angular error of recovered normals against the truth, observed points only.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NormalErrors {
    /// One angle per scored point against the normal of the true triangle it projects onto,
    /// degrees, sorted ascending.
    pub observed_deg: Vec<f64>,
    /// The same points against the area-weighted mean normal of the true triangles within
    /// [`TRUTH_NORMAL_RADIUS_M`] of the projection that face the same side, degrees, sorted.
    /// A scanned mesh is faceted (the YCB spoon's triangle normals scatter about 10° around
    /// their 2 mm neighbourhood): against single facets the metric measures the scan.
    pub observed_smoothed_deg: Vec<f64>,
    /// Points not scored: farther than [`NORMAL_MAX_DISTANCE_M`] from the truth, or whose
    /// projection on the truth no camera saw.
    pub skipped: usize,
}

/// The `q`-quantile (0 = smallest, 0.5 = median, 1 = largest) of sorted angles; NaN when
/// there are none.
pub fn quantile_deg(sorted_deg: &[f64], q: f64) -> f64 {
    let n = sorted_deg.len();
    if n == 0 || !q.is_finite() {
        return f64::NAN;
    }
    let rank = (q.clamp(0.0, 1.0) * (n - 1) as f64).round() as usize;
    sorted_deg[rank]
}

impl NormalErrors {
    /// The `q`-quantile of the errors against single true triangles, degrees.
    pub fn quantile_deg(&self, q: f64) -> f64 {
        quantile_deg(&self.observed_deg, q)
    }

    /// Median error against single true triangles, degrees.
    pub fn median_deg(&self) -> f64 {
        self.quantile_deg(0.5)
    }

    /// Median error against the truth's normal averaged over [`TRUTH_NORMAL_RADIUS_M`].
    pub fn smoothed_median_deg(&self) -> f64 {
        quantile_deg(&self.observed_smoothed_deg, 0.5)
    }
}

fn angle_deg(a: &Vector3, b: &Vector3) -> Option<f64> {
    let cos = a.dot(b) / (a.norm() * b.norm());
    cos.is_finite()
        .then(|| cos.clamp(-1.0, 1.0).acos().to_degrees())
}

/// Angle between each recovered normal of `surface` and the outward normal of the triangle of
/// `truth` its point projects onto, for points within [`NORMAL_MAX_DISTANCE_M`] of the truth
/// whose projection one of `frames` saw. An empty or unusable truth scores nothing.
pub fn normal_errors(surface: &Surface, truth: &TriMesh, frames: &[Frame]) -> NormalErrors {
    let Ok(parry) = truth.to_parry() else {
        return NormalErrors {
            observed_deg: Vec::new(),
            observed_smoothed_deg: Vec::new(),
            skipped: surface.len(),
        };
    };
    let centroids: Vec<Point3> = (0..truth.triangles.len())
        .map(|t| {
            let [a, b, c] = truth.corners(t);
            Point3::from((a.coords + b.coords + c.coords) / 3.0)
        })
        .collect();
    let areas_m2: Vec<f64> = (0..truth.triangles.len())
        .map(|t| {
            let [a, b, c] = truth.corners(t);
            (b - a).cross(&(c - a)).norm() * 0.5
        })
        .collect();
    let centroid_index = PointIndex::new(&centroids);
    let scored: Vec<Option<(f64, f64)>> = surface
        .points
        .par_iter()
        .zip(surface.normals.par_iter())
        .map(|(p, n)| {
            let (projection, (triangle, _)) = parry
                .project_local_point_and_get_location_with_max_dist(
                    p,
                    false,
                    NORMAL_MAX_DISTANCE_M,
                )?;
            let true_normal = truth.triangle_normal(triangle as usize);
            if !frames
                .iter()
                .any(|f| seen_by(f, &projection.point, &true_normal))
            {
                return None;
            }
            let smoothed = centroid_index
                .within(&projection.point, TRUTH_NORMAL_RADIUS_M)
                .into_iter()
                .map(|(t, _)| (truth.triangle_normal(t), areas_m2[t]))
                .filter(|(normal, _)| normal.dot(&true_normal) > 0.0)
                .fold(true_normal * 1e-12, |sum, (normal, area)| {
                    sum + normal * area
                });
            Some((angle_deg(n, &true_normal)?, angle_deg(n, &smoothed)?))
        })
        .collect();
    let mut observed_deg: Vec<f64> = scored.iter().flatten().map(|s| s.0).collect();
    let mut observed_smoothed_deg: Vec<f64> = scored.iter().flatten().map(|s| s.1).collect();
    observed_deg.sort_by(f64::total_cmp);
    observed_smoothed_deg.sort_by(f64::total_cmp);
    NormalErrors {
        skipped: surface.len() - observed_deg.len(),
        observed_deg,
        observed_smoothed_deg,
    }
}
