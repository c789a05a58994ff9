//! Two-or-more-view geometry of one point: observations, the linear DLT and a
//! Levenberg–Marquardt refinement of the confidence-weighted reprojection error.

use super::view::KeypointSource;
use crate::camera::{Intrinsics, Keypoint2d};
use crate::geometry::{Isometry3, Point3, Vector3};
use nalgebra::{Matrix3, Matrix4, SymmetricEigen, Vector4};

/// Points closer to a camera than this along its optical axis count as behind it, metres.
pub(crate) const MIN_DEPTH_M: f64 = 1e-3;

/// One 2-D detection of a keypoint with its calibrated camera.
#[derive(Debug, Clone)]
pub(crate) struct Observation {
    /// Index of the frame in the caller's slice.
    pub frame: usize,
    /// Pixel column.
    pub u: f64,
    /// Pixel row.
    pub v: f64,
    /// Detector confidence, used as the weight of the squared reprojection error.
    pub weight: f64,
    camera_from_world: Isometry3,
    intrinsics: Intrinsics,
    /// Unit ray through the pixel, world frame.
    ray_in_world: Vector3,
}

impl Observation {
    /// An observation from a frame's detection; `None` if the intrinsics or pose are unusable.
    pub fn new<V: KeypointSource + ?Sized>(
        frame_index: usize,
        frame: &V,
        detection: &Keypoint2d,
    ) -> Option<Self> {
        let k = frame.intrinsics();
        k.validate().ok()?;
        let pose = frame.world_from_camera();
        let pose_finite = pose.translation.vector.iter().all(|c| c.is_finite())
            && pose.rotation.coords.iter().all(|c| c.is_finite());
        if !(pose_finite && detection.u.is_finite() && detection.v.is_finite()) {
            return None;
        }
        let ray_in_camera = Vector3::new(
            (detection.u - k.cx) / k.fx,
            (detection.v - k.cy) / k.fy,
            1.0,
        );
        Some(Observation {
            frame: frame_index,
            u: detection.u,
            v: detection.v,
            weight: detection.confidence,
            camera_from_world: pose.inverse(),
            intrinsics: k,
            ray_in_world: pose.rotation * ray_in_camera.normalize(),
        })
    }

    /// The point in this camera's frame.
    fn in_camera(&self, point_in_world: &Point3) -> Point3 {
        self.camera_from_world * point_in_world
    }

    /// True if the point is in front of the camera.
    pub fn in_front(&self, point_in_world: &Point3) -> bool {
        self.in_camera(point_in_world).z > MIN_DEPTH_M
    }

    /// Reprojection error in pixels; `None` if the point is behind the camera.
    pub fn residual_px(&self, point_in_world: &Point3) -> Option<f64> {
        let p = self.in_camera(point_in_world);
        if p.z <= MIN_DEPTH_M {
            return None;
        }
        let (u, v) = self.intrinsics.project(&p)?;
        Some(((u - self.u).powi(2) + (v - self.v).powi(2)).sqrt())
    }

    /// Angle between this observation's ray and another's, radians.
    pub fn ray_angle_rad(&self, other: &Observation) -> f64 {
        self.ray_in_world
            .dot(&other.ray_in_world)
            .clamp(-1.0, 1.0)
            .acos()
    }
}

/// Largest angle between any two observation rays, radians: the parallax available.
pub(crate) fn max_ray_angle_rad(observations: &[&Observation]) -> f64 {
    let mut best: f64 = 0.0;
    for (i, a) in observations.iter().enumerate() {
        for b in &observations[i + 1..] {
            best = best.max(a.ray_angle_rad(b));
        }
    }
    best
}

/// Linear triangulation: each observation contributes two rows `x·P₃ − P₁`, `y·P₃ − P₂` in
/// normalised image coordinates (which keeps the system well conditioned), each row scaled to
/// unit length and weighted by √confidence; the point is the null vector of the stacked
/// system, taken as the eigenvector of AᵀA with the smallest eigenvalue. `None` if the
/// solution is at infinity (parallel rays).
pub(crate) fn dlt(observations: &[&Observation]) -> Option<Point3> {
    let mut normal = Matrix4::<f64>::zeros();
    for obs in observations {
        let k = &obs.intrinsics;
        let (x, y) = ((obs.u - k.cx) / k.fx, (obs.v - k.cy) / k.fy);
        let m = obs.camera_from_world.to_homogeneous();
        let (p1, p2, p3) = (m.row(0), m.row(1), m.row(2));
        for row in [p3 * x - p1, p3 * y - p2] {
            let norm = row.norm();
            if norm <= f64::MIN_POSITIVE {
                continue;
            }
            let row: Vector4<f64> = (row / norm).transpose() * obs.weight.sqrt();
            normal += row * row.transpose();
        }
    }
    let eigen = SymmetricEigen::new(normal);
    let smallest = eigen.eigenvalues.imin();
    let h = eigen.eigenvectors.column(smallest);
    let scale = h[3];
    if scale.abs() < 1e-12 {
        return None;
    }
    let point = Point3::new(h[0] / scale, h[1] / scale, h[2] / scale);
    point.coords.iter().all(|c| c.is_finite()).then_some(point)
}

/// Weighted squared reprojection cost; infinite if the point is behind any camera.
fn cost(observations: &[&Observation], point: &Point3) -> f64 {
    observations
        .iter()
        .map(|obs| match obs.residual_px(point) {
            Some(r) => obs.weight * r * r,
            None => f64::INFINITY,
        })
        .sum()
}

/// Levenberg–Marquardt on Σ wᵢ‖π(Xᵢ) − uᵢ‖², starting from `start` (analytic 2×3 pinhole
/// Jacobians). Steps that raise the cost or put the point behind a camera are refused and
/// the damping raised, so the result is never worse than the start.
pub(crate) fn refine(
    observations: &[&Observation],
    start: Point3,
    max_iterations: usize,
) -> Point3 {
    let mut point = start;
    let mut current = cost(observations, &point);
    if !current.is_finite() {
        return point;
    }
    let mut lambda = 1e-3;
    for _ in 0..max_iterations {
        let mut hessian = Matrix3::<f64>::zeros();
        let mut gradient = Vector3::zeros();
        for obs in observations {
            let p = obs.in_camera(&point);
            let k = &obs.intrinsics;
            let inv_z = 1.0 / p.z;
            let ru = k.fx * p.x * inv_z + k.cx - obs.u;
            let rv = k.fy * p.y * inv_z + k.cy - obs.v;
            let rotation = obs.camera_from_world.rotation.to_rotation_matrix();
            let r = rotation.matrix();
            let du = (r.row(0) * k.fx - r.row(2) * (k.fx * p.x * inv_z)) * inv_z;
            let dv = (r.row(1) * k.fy - r.row(2) * (k.fy * p.y * inv_z)) * inv_z;
            for (j, res) in [(du, ru), (dv, rv)] {
                let j = j.transpose();
                hessian += j * j.transpose() * obs.weight;
                gradient += j * (res * obs.weight);
            }
        }
        let mut improved = false;
        for _ in 0..8 {
            let mut damped = hessian;
            for d in 0..3 {
                damped[(d, d)] += lambda * hessian[(d, d)].max(1e-9);
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&(-gradient))) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = point + step;
            let candidate_cost = cost(observations, &candidate);
            if candidate_cost < current {
                let converged = step.norm() < 1e-10;
                point = candidate;
                current = candidate_cost;
                lambda = (lambda * 0.1).max(1e-9);
                improved = !converged;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    point
}
