//! The surface under a finger pad (sec. III-B's contact normal, eq. 3): the mean of the
//! recovered normals under the pad's whole footprint, weighted by 1/c_i. Departure from the
//! paper, which takes one point's normal: the pad presses on its whole patch, not one point,
//! and one recovered normal carries one pSDF cell's noise.
//!
//! The normals fusion fits to the field over a ball of voxels are a few degrees off on
//! observed surface, where the points' positions, fused from grazing views, are millimetres
//! noisy across the surface: a plane fitted to the positions of a patch a few millimetres
//! deep turned tens of degrees about its long axis on a lying handle, and passed contacts
//! the true surface puts outside the friction cone. So the normals decide, not a fit of the
//! positions.

use super::gripper::PadSpec;
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{Isometry3, Point3, Surface, Vector3};

/// Surface points within this distance of a contact along the push are under the pad: the
/// pad's 1 mm compliance and the noise of the recovered surface, metres.
const PATCH_DEPTH_M: f64 = 0.001;

/// Fewest points under a pad for a patch normal.
const PATCH_MIN_POINTS: usize = 5;

/// Floor of c_i in the patch weights 1/c_i, metres.
const MIN_SIGMA_M: f64 = 1e-4;

/// Points whose normal is within 60° of facing the pad belong to its patch; the far side of
/// a thin wall faces away.
const FACING_COS: f64 = 0.5;

/// The normal of the surface under the whole pad at `contact`: the mean of the recovered
/// normals inside the pad's footprint (its width along the TCP's x, its height along z)
/// within [`PATCH_DEPTH_M`] of the contact along the push that face the pad, weighted by
/// 1/c_i so that well-observed points decide. `None` when fewer than [`PATCH_MIN_POINTS`]
/// points qualify.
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
    let mut members = 0usize;
    let mut mean_normal = Vector3::zeros();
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
        mean_normal += n / surface.uncertainty_m[j].max(MIN_SIGMA_M);
        members += 1;
    }
    if members < PATCH_MIN_POINTS {
        return None;
    }
    mean_normal.try_normalize(1e-9)
}
