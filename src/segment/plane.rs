//! The table plane from depth alone: RANSAC over three-point planes, then a total least
//! squares refit on the inliers (twice, the inlier set re-selected in between).

use super::SegmentError;
use crate::geometry::{Point3, Vector3};
use nalgebra::{Matrix3, SymmetricEigen};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A plane fitted in the camera frame: `normal · p = offset_m`, the normal toward the camera
/// (the camera's origin is on its positive side).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPlane {
    /// Unit normal, camera frame, pointing toward the camera.
    pub normal_in_camera: Vector3,
    /// Offset along the normal, metres (negative: the camera is above the plane).
    pub offset_m: f64,
    /// Points within the inlier distance after the refit.
    pub inliers: usize,
    /// Root mean square distance of those inliers to the plane, metres.
    pub rms_m: f64,
}

impl CameraPlane {
    /// Height of `point_in_camera` above the plane, metres (positive on the camera's side).
    pub fn height_m(&self, point_in_camera: &Point3) -> f64 {
        self.normal_in_camera.dot(&point_in_camera.coords) - self.offset_m
    }
}

/// Total least squares plane through `points`: (centroid, unit normal of least scatter).
fn least_squares(points: &[Point3]) -> Option<(Point3, Vector3)> {
    if points.len() < 3 {
        return None;
    }
    let centroid = points.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / points.len() as f64;
    let mut scatter = Matrix3::zeros();
    for p in points {
        let d = p.coords - centroid;
        scatter += d * d.transpose();
    }
    let eigen = SymmetricEigen::new(scatter);
    let normal = eigen
        .eigenvectors
        .column(eigen.eigenvalues.imin())
        .into_owned()
        .try_normalize(1e-12)?;
    Some((Point3::from(centroid), normal))
}

/// Orients `normal` toward the camera at the origin and returns the plane through `on`.
fn oriented(on: &Point3, normal: Vector3) -> (Vector3, f64) {
    let offset = normal.dot(&on.coords);
    if offset > 0.0 {
        (-normal, -offset)
    } else {
        (normal, offset)
    }
}

/// The dominant plane of `points` (camera frame): the three-point plane with the most points
/// within `inlier_m` over `iterations` draws, refitted by least squares on its inliers.
/// Fails when no plane holds at least `min_inliers` points.
pub fn fit_table_plane(
    points: &[Point3],
    inlier_m: f64,
    iterations: usize,
    min_inliers: usize,
    seed: u64,
) -> Result<CameraPlane, SegmentError> {
    if points.len() < min_inliers.max(3) {
        return Err(SegmentError::NoPlane(format!(
            "only {} valid depth points, a plane needs at least {}",
            points.len(),
            min_inliers.max(3)
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best: Option<(usize, Vector3, f64)> = None;
    for _ in 0..iterations {
        let [a, b, c] = [0; 3].map(|_| points[rng.random_range(0..points.len())]);
        let Some(normal) = (b - a).cross(&(c - a)).try_normalize(1e-12) else {
            continue;
        };
        let offset = normal.dot(&a.coords);
        let count = points
            .iter()
            .filter(|p| (normal.dot(&p.coords) - offset).abs() <= inlier_m)
            .count();
        if best.is_none_or(|(n, _, _)| count > n) {
            best = Some((count, normal, offset));
        }
    }
    let Some((count, mut normal, mut offset)) = best else {
        return Err(SegmentError::NoPlane(
            "every sample of three points was degenerate".into(),
        ));
    };
    if count < min_inliers {
        return Err(SegmentError::NoPlane(format!(
            "the best plane holds {count} points within {:.1} mm, fewer than the {min_inliers} a table needs",
            inlier_m * 1e3
        )));
    }
    let mut inliers: Vec<Point3> = Vec::new();
    for _ in 0..2 {
        inliers = points
            .iter()
            .copied()
            .filter(|p| (normal.dot(&p.coords) - offset).abs() <= inlier_m)
            .collect();
        let Some((on, n)) = least_squares(&inliers) else {
            break;
        };
        (normal, offset) = oriented(&on, n);
    }
    let (normal, offset) = oriented(&Point3::from(normal * offset), normal);
    let residuals: Vec<f64> = inliers
        .iter()
        .map(|p| normal.dot(&p.coords) - offset)
        .filter(|d| d.abs() <= inlier_m)
        .collect();
    let rms_m =
        (residuals.iter().map(|d| d * d).sum::<f64>() / residuals.len().max(1) as f64).sqrt();
    Ok(CameraPlane {
        normal_in_camera: normal,
        offset_m: offset,
        inliers: residuals.len(),
        rms_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_noisy_plane_with_clutter_is_recovered() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let normal = Vector3::new(0.0, -0.8, -0.6).normalize();
        let offset = -0.5;
        let (u, v) = (Vector3::x(), normal.cross(&Vector3::x()).normalize());
        let mut points = Vec::new();
        for _ in 0..4000 {
            let (s, t): (f64, f64) = (rng.random_range(-0.4..0.4), rng.random_range(-0.4..0.4));
            let noise: f64 = rng.random_range(-0.002..0.002);
            points.push(Point3::from(normal * (offset + noise) + u * s + v * t));
        }
        for _ in 0..1500 {
            points.push(Point3::new(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
                rng.random_range(0.3..1.0),
            ));
        }
        let plane = fit_table_plane(&points, 0.005, 200, 500, 1).unwrap();
        assert!(plane.normal_in_camera.dot(&normal) > (0.5f64.to_radians()).cos());
        assert!((plane.offset_m - offset).abs() < 0.002, "{plane:?}");
        assert!(plane.inliers >= 3900);
    }

    #[test]
    fn scattered_points_have_no_plane() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let points: Vec<Point3> = (0..2000)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(0.5..2.5),
                )
            })
            .collect();
        let err = fit_table_plane(&points, 0.005, 100, 1000, 0).unwrap_err();
        assert!(matches!(err, SegmentError::NoPlane(_)), "{err}");
    }
}
