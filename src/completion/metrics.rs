//! How good the observed and the completed surface are against a known mesh, apart.
//!
//! - accuracy: mean distance from the points of each origin to the true surface;
//! - completeness: mean distance from samples of the true surface to the nearest point of
//!   the whole reconstruction (observed and completed), over the samples a camera saw, the
//!   samples none saw, and all of them.
//!
//! "Seen" is the test of `fusion::metrics` (faces the camera, lands on an object pixel whose
//! depth agrees within `SEEN_TOLERANCE_M`).

use crate::camera::Frame;
use crate::fusion::metrics::seen_by;
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{Point3, PointOrigin, Surface, TriMesh};
use parry3d_f64::query::{PointQuery, PointQueryWithLocation};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// True-surface samples per m² (one per mm²), capped.
const TRUTH_SAMPLES_PER_M2: f64 = 1.0e6;
const MAX_TRUTH_SAMPLES: usize = 200_000;

/// Accuracy and completeness, millimetres, split by origin. NaN where a population is empty.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SplitMetrics {
    /// Observed points to the truth, mm.
    pub accuracy_observed_mm: f64,
    /// Completed points to the truth, mm.
    pub accuracy_completed_mm: f64,
    /// Seen true samples to the reconstruction, mm.
    pub completeness_observed_mm: f64,
    /// Unseen true samples to the reconstruction, mm: what completion is for.
    pub completeness_completed_mm: f64,
    /// Every true sample to the reconstruction, mm.
    pub completeness_mm: f64,
    /// True samples a camera saw.
    pub seen_samples: usize,
    /// True samples no camera saw.
    pub unseen_samples: usize,
}

fn mean_mm(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.iter().sum::<f64>() / values.len() as f64 * 1000.0
}

/// [`SplitMetrics`] of `observed` and `completed` points against `truth` seen by `frames`.
pub fn split_metrics(
    observed: &[Point3],
    completed: &[Point3],
    truth: &TriMesh,
    frames: &[Frame],
) -> SplitMetrics {
    let accuracy = |points: &[Point3]| match truth.to_parry() {
        Ok(parry) => {
            let d: Vec<f64> = points
                .par_iter()
                .map(|p| (parry.project_local_point(p, false).point - p).norm())
                .collect();
            mean_mm(&d)
        }
        Err(_) => f64::NAN,
    };
    let count = ((truth.area_m2() * TRUTH_SAMPLES_PER_M2) as usize).clamp(1, MAX_TRUTH_SAMPLES);
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
    let samples = truth.sample_uniform(count, &mut rng);
    let all: Vec<Point3> = observed.iter().chain(completed).copied().collect();
    let index = PointIndex::new(&all);
    let per_sample: Vec<(bool, f64)> = samples
        .par_iter()
        .map(|&(p, t)| {
            let normal = truth.triangle_normal(t);
            let seen = frames.iter().any(|f| seen_by(f, &p, &normal));
            (seen, index.nearest(&p).map_or(f64::NAN, |h| h.1))
        })
        .collect();
    let pick = |want: Option<bool>| -> Vec<f64> {
        per_sample
            .iter()
            .filter(|(s, d)| d.is_finite() && want.is_none_or(|w| *s == w))
            .map(|s| s.1)
            .collect()
    };
    let seen = pick(Some(true));
    let unseen = pick(Some(false));
    SplitMetrics {
        accuracy_observed_mm: accuracy(observed),
        accuracy_completed_mm: accuracy(completed),
        completeness_observed_mm: mean_mm(&seen),
        completeness_completed_mm: mean_mm(&unseen),
        completeness_mm: mean_mm(&pick(None)),
        seen_samples: seen.len(),
        unseen_samples: unseen.len(),
    }
}

/// Completed points farther than this from the truth are not scored for their normal: the
/// nearest true triangle would then belong to whatever part happens to be closest. Wider than
/// the observed points' limit, since completed points stand millimetres off the truth.
pub const COMPLETED_NORMAL_MAX_DISTANCE_M: f64 = 0.01;

/// Angle between each completed point's normal and the outward normal of the true triangle
/// its point projects onto, degrees, sorted ascending; completed points farther than
/// [`COMPLETED_NORMAL_MAX_DISTANCE_M`] from `truth` (or all, for an unusable truth) are left
/// out. The observed side is `fusion::metrics::normal_errors`.
pub fn completed_normal_errors_deg(surface: &Surface, truth: &TriMesh) -> Vec<f64> {
    let Ok(parry) = truth.to_parry() else {
        return Vec::new();
    };
    let mut errors_deg: Vec<f64> = (0..surface.len())
        .into_par_iter()
        .filter(|&i| surface.origin[i] == PointOrigin::Completed)
        .filter_map(|i| {
            let (_, (triangle, _)) = parry.project_local_point_and_get_location_with_max_dist(
                &surface.points[i],
                false,
                COMPLETED_NORMAL_MAX_DISTANCE_M,
            )?;
            let true_normal = truth.triangle_normal(triangle as usize);
            let n = surface.normals[i];
            let cos = n.dot(&true_normal) / (n.norm() * true_normal.norm());
            cos.is_finite()
                .then(|| cos.clamp(-1.0, 1.0).acos().to_degrees())
        })
        .collect();
    errors_deg.sort_by(f64::total_cmp);
    errors_deg
}
