//! Candidate poses and finger closing (sec. III-D).
//!
//! A candidate starts from a sampled surface point `p` with outward normal `n`: the +y finger
//! is placed against `p` opposing n, the hand above the object in the plane of n and the
//! world's up vector, then rotated by the candidate's angle about the closing axis. When n is
//! within `level_within_rad` (the friction cone's half-angle) of horizontal, the closing axis
//! is n levelled and the approach straight down; otherwise the closing axis is n itself and
//! the approach the downward direction in that plane perpendicular to it. Levelling matters
//! on real reconstructions: the underside of an object on a table is never observed, so a
//! ray along a slightly upward normal enters the object through the hole and finds no
//! second contact. Closing moves
//! both pads inward along y from the full opening until each touches the reconstructed mesh.

use super::gripper::Gripper;
use crate::geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use nalgebra::{Matrix3, Rotation3, Translation3, Unit};
use parry3d_f64::query::Ray;
use parry3d_f64::shape::{CompositeShapeRef, TriMesh as ParryMesh};

/// Smallest gap between the pads that still counts as a second contact, metres. Below it the
/// second "contact" is the first surface seen from behind through an open mesh.
const MIN_CONTACT_GAP_M: f64 = 0.002;

/// When the normal is within this angle of vertical (sin of ~10°), the plane of the normal
/// and up is ill-defined and the approach falls back to the given horizontal direction.
const VERTICAL_NORMAL_SIN: f64 = 0.17;

/// Why closing failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloseFailure {
    /// A finger swept its whole travel without touching the mesh.
    NoContact,
    /// The object is wider than the opening along the closing axis (a pad started inside
    /// it, or no room for clearance).
    TooWide,
    /// The contacts are closer than the gripper's smallest opening.
    TooNarrow,
}

/// A closed grasp: the TCP re-centred between the contacts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosedGrasp {
    /// TCP pose with its origin midway between the pads along y.
    pub world_from_tcp: Isometry3,
    /// Distance between the pads at contact, metres.
    pub contact_width_m: f64,
    /// Opening before closing: contact width plus clearance on each side, capped by the
    /// gripper's range, metres.
    pub opening_m: f64,
    /// Contact points of the +y and −y fingers, world frame.
    pub contact_points: [Point3; 2],
}

/// Rotation whose columns are the TCP axes x = y × z, y, z.
fn frame(y: &Vector3, z: &Vector3) -> UnitQuaternion {
    let x = y.cross(z);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, *y, *z],
    )))
}

/// How candidate hands are oriented (see the module header).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachRule {
    /// The world's up vector (the robot base's z axis).
    pub up: Vector3,
    /// Approach used when the normal is near vertical, e.g. from the robot to the object.
    pub fallback_approach: Vector3,
    /// Normals within this angle of horizontal get a level closing axis, radians.
    pub level_within_rad: f64,
}

/// The pose of a candidate before closing: TCP axes from the normal and `rule`, turned by
/// `rotation_rad` about the closing axis; origin midway between `point` and the first
/// surface the −y pad meets coming from the full opening.
pub fn candidate_pose(
    point: &Point3,
    normal: &Vector3,
    rotation_rad: f64,
    rule: &ApproachRule,
    mesh: &ParryMesh,
    gripper: &Gripper,
) -> Result<Isometry3, CloseFailure> {
    let (fallback_approach, level_within_rad) = (&rule.fallback_approach, rule.level_within_rad);
    let n = normal.try_normalize(1e-12).ok_or(CloseFailure::NoContact)?;
    let up = rule.up.try_normalize(1e-12).unwrap_or(Vector3::z());
    let horizontal = n - up * up.dot(&n);
    let tilt_rad = up.dot(&n).clamp(-1.0, 1.0).asin().abs();
    let (y, z0) = if tilt_rad < level_within_rad && horizontal.norm() > 1e-6 {
        // Level closing axis, hand straight down: still in the plane of n and up, the pad
        // within the friction cone of n, and the far pad closes at the same height, where
        // a tabletop object's unobserved underside cannot swallow the ray.
        (horizontal.normalize(), -up)
    } else {
        let down_in_plane = -(up - n * up.dot(&n));
        let z0 = if down_in_plane.norm() > VERTICAL_NORMAL_SIN {
            down_in_plane.normalize()
        } else {
            let f = fallback_approach - n * fallback_approach.dot(&n);
            f.try_normalize(1e-6).unwrap_or_else(|| {
                n.cross(&Vector3::x())
                    .try_normalize(1e-6)
                    .unwrap_or(Vector3::z())
            })
        };
        (n, z0)
    };
    let z = Rotation3::from_axis_angle(&Unit::new_unchecked(y), rotation_rad) * z0;
    let rotation = frame(&y, &z);

    let travel_m = gripper.opening_max_m;
    let start = point - y * travel_m;
    // Cast past `point` so that a pad starting inside the object (object wider than the
    // travel) is recognised: it meets the surface at `point` from behind.
    let hit = first_hit(mesh, &start, &y, travel_m + MIN_CONTACT_GAP_M);
    let width_m = match hit {
        Some(Hit { toi_m, front: true }) if toi_m <= travel_m - MIN_CONTACT_GAP_M => {
            travel_m - toi_m
        }
        Some(Hit { front: false, .. }) => return Err(inside_or_open(mesh, &start, &y)),
        _ => return Err(CloseFailure::NoContact),
    };
    let origin = point - y * (width_m / 2.0);
    Ok(Isometry3::from_parts(
        Translation3::from(origin.coords),
        rotation,
    ))
}

/// How far back a ray looks to tell "the pad starts inside the object" from "the mesh is
/// open here", metres (larger than any graspable object).
const INSIDE_PROBE_M: f64 = 0.5;

/// A pad ray from `origin` along `dir` met a surface from behind. If the ray the other way
/// also leaves through a surface from behind, `origin` is inside the object: the object is
/// wider than the travel. Otherwise the mesh is open there (an unobserved side) and the pad
/// simply found no contact.
fn inside_or_open(mesh: &ParryMesh, origin: &Point3, dir: &Vector3) -> CloseFailure {
    match first_hit(mesh, origin, &-dir, INSIDE_PROBE_M) {
        Some(Hit { front: false, .. }) => CloseFailure::TooWide,
        _ => CloseFailure::NoContact,
    }
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    toi_m: f64,
    /// True when the ray met the outside of the surface (triangle normal against the ray).
    front: bool,
}

fn first_hit(mesh: &ParryMesh, origin: &Point3, dir: &Vector3, max_m: f64) -> Option<Hit> {
    if max_m <= 0.0 {
        return None;
    }
    let ray = Ray::new(*origin, *dir);
    let (triangle, hit) =
        CompositeShapeRef(mesh).cast_local_ray_and_get_normal(&ray, max_m, false)?;
    let front = mesh
        .triangle(triangle)
        .normal()
        .map(|n| n.dot(dir) < 0.0)
        .unwrap_or(true);
    Some(Hit {
        toi_m: hit.time_of_impact,
        front,
    })
}

/// Earliest hit over the pad rays of one finger: (toi, contact point), or why there is none.
fn pad_hit(
    mesh: &ParryMesh,
    world_from_tcp: &Isometry3,
    pad_y_m: f64,
    dir_tcp: &Vector3,
    max_m: f64,
    gripper: &Gripper,
) -> Result<(f64, Point3), CloseFailure> {
    let dir = world_from_tcp.rotation * dir_tcp;
    let mut best: Option<(f64, Point3, Point3, bool)> = None;
    for (dx, dz) in gripper.pad_ray_offsets() {
        let origin = world_from_tcp * Point3::new(dx, pad_y_m, dz);
        if let Some(hit) = first_hit(mesh, &origin, &dir, max_m) {
            if best.is_none_or(|(t, ..)| hit.toi_m < t) {
                best = Some((hit.toi_m, origin + dir * hit.toi_m, origin, hit.front));
            }
        }
    }
    match best {
        None => Err(CloseFailure::NoContact),
        Some((toi_m, point, _, true)) => Ok((toi_m, point)),
        Some((_, _, origin, false)) => Err(inside_or_open(mesh, &origin, &dir)),
    }
}

/// Closes both pads from the full opening at `world_from_tcp` until they touch `mesh`, and
/// re-centres the TCP between them. `clearance_m` is the approach gap left on each side in
/// the opening before closing; at least `min_clearance_m` must fit in the opening range.
pub fn close_fingers(
    world_from_tcp: &Isometry3,
    mesh: &ParryMesh,
    gripper: &Gripper,
    clearance_m: f64,
    min_clearance_m: f64,
) -> Result<ClosedGrasp, CloseFailure> {
    let full_m = gripper.opening_max_m;
    let (t_plus, c_plus) = pad_hit(
        mesh,
        world_from_tcp,
        full_m / 2.0,
        &-Vector3::y(),
        full_m,
        gripper,
    )?;
    let (t_minus, c_minus) = pad_hit(
        mesh,
        world_from_tcp,
        -full_m / 2.0,
        &Vector3::y(),
        full_m - t_plus - MIN_CONTACT_GAP_M,
        gripper,
    )?;
    let contact_width_m = full_m - t_plus - t_minus;
    if contact_width_m < gripper.opening_min_m {
        return Err(CloseFailure::TooNarrow);
    }
    if contact_width_m + 2.0 * min_clearance_m > full_m {
        return Err(CloseFailure::TooWide);
    }
    // Pad positions along the TCP's y after closing; the centre moves to their midpoint.
    let y_plus = full_m / 2.0 - t_plus;
    let y_minus = -full_m / 2.0 + t_minus;
    let shift = world_from_tcp.rotation * Vector3::y() * ((y_plus + y_minus) / 2.0);
    let recentred = Isometry3::from_parts(
        Translation3::from(world_from_tcp.translation.vector + shift),
        world_from_tcp.rotation,
    );
    Ok(ClosedGrasp {
        world_from_tcp: recentred,
        contact_width_m,
        opening_m: (contact_width_m + 2.0 * clearance_m).min(full_m),
        contact_points: [c_plus, c_minus],
    })
}
