//! The surface under a finger pad (sec. III-B's contact normal, eq. 3): a plane fitted to
//! the recovered points under the pad's whole footprint, weighted by 1/c_i. Departure from
//! the paper, which takes one point's normal: a single pSDF normal is tens of degrees noisy
//! where the views were grazing, and the pad presses on its whole patch, not one point.

use super::gripper::PadSpec;
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{Isometry3, Point3, Surface, Vector3};

/// Surface points within this distance of a contact along the push are under the pad: the
/// pad's 1 mm compliance and the noise of the recovered surface, metres.
const PATCH_DEPTH_M: f64 = 0.001;

/// Fewest points under a pad for a fitted normal.
const PATCH_MIN_POINTS: usize = 5;

/// Standard deviation of the patch's second principal axis below which the patch is a strip
/// and its plane is not fitted, metres.
const PATCH_MIN_SPREAD_M: f64 = 0.0015;

/// Floor of c_i in the patch weights 1/c_i, metres.
const MIN_SIGMA_M: f64 = 1e-4;

/// Points whose normal is within 60° of facing the pad belong to its patch; the far side of
/// a thin wall faces away.
const FACING_COS: f64 = 0.5;

/// The normal of the surface under the whole pad at `contact`: a plane fitted to the
/// recovered points inside the pad's footprint (its width along the TCP's x, its height
/// along z) within [`PATCH_DEPTH_M`] of the contact along the push, weighted by 1/c_i so
/// that well-observed points decide, oriented against the push. Where the patch is a
/// strip too thin to fix a plane (a 6 mm shaft), the weighted mean normal of its points.
/// `None` when fewer than [`PATCH_MIN_POINTS`] points face the pad.
pub(crate) fn patch_normal(
    index: &PointIndex,
    surface: &Surface,
    pad: &PadSpec,
    contact: &Point3,
    push: &Vector3,
    tcp: &Isometry3,
) -> Option<Vector3> {
    let x = tcp.rotation * Vector3::x();
    let z = tcp.rotation * Vector3::z();
    let reach_m = 0.5 * pad.width_m.hypot(pad.height_m) + PATCH_DEPTH_M;
    let mut weight_sum = 0.0;
    let mut centroid = Vector3::zeros();
    let mut mean_normal = Vector3::zeros();
    let mut members = Vec::new();
    for (j, _) in index.within(contact, reach_m) {
        let d = surface.points[j] - contact;
        let n = surface.normals[j];
        if d.dot(&x).abs() > pad.width_m / 2.0
            || d.dot(&z).abs() > pad.height_m / 2.0
            || d.dot(push).abs() > PATCH_DEPTH_M
            || n.dot(push) >= -FACING_COS
        {
            continue;
        }
        let w = 1.0 / surface.uncertainty_m[j].max(MIN_SIGMA_M);
        weight_sum += w;
        centroid += d * w;
        mean_normal += n * w;
        members.push((d, w));
    }
    if members.len() < PATCH_MIN_POINTS {
        return None;
    }
    centroid /= weight_sum;
    let mut covariance = nalgebra::Matrix3::zeros();
    for (d, w) in &members {
        let r = d - centroid;
        covariance += r * r.transpose() * (*w / weight_sum);
    }
    let eigen = covariance.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let spread_m2 = eigen.eigenvalues[order[1]];
    let fitted = if spread_m2 >= PATCH_MIN_SPREAD_M * PATCH_MIN_SPREAD_M {
        let n: Vector3 = eigen.eigenvectors.column(order[0]).clone_owned();
        if n.dot(push) > 0.0 {
            -n
        } else {
            n
        }
    } else {
        mean_normal
    };
    fitted.try_normalize(1e-9)
}
