//! Candidate hand poses of sec. III-D: from a sampled surface point, a closing axis, a hand
//! above the object turned by 0° and ±20°, and a few depths along the approach.
//!
//! The paper places a fingertip against the point, opposing its normal, with the hand in the
//! plane of the normal and the world's up vector. We keep the fingertip at the point and the
//! hand in that plane, with two departures that a tabletop object needs:
//! - **A level closing axis.** The closing axis is the normal's horizontal part and the hand
//!   comes straight down. A closing axis along a tilted normal sends the far finger under the
//!   object, into the table or through the unobserved underside. Where the nearby surface's
//!   footprint is elongated and narrow another way (across a cup's handle, whose recovered
//!   normals scatter), that way is tried as well. Where the normal is close to vertical (the
//!   top of a lying handle, a rim) its horizontal part means nothing; there the footprint's
//!   narrow way is the only axis, which crosses a handle rather than running along it.
//! - **Depths.** The sampled point on the upper side of a lying handle has a normal far outside
//!   the friction cone for a level closing axis; the same hand a centimetre lower closes on
//!   the handle's sides. Each candidate is therefore also tried advanced along its approach
//!   axis in `depth_step_m` steps up to `max_depth_m` (or as deep as the table allows), and
//!   its best-scoring depth is kept.

use super::closing::{first_front_hit_width, CloseFailure};
use super::gripper::Gripper;
use super::support::ClosingMesh;
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use nalgebra::{Matrix2, Matrix3, Rotation3, Translation3, Unit};

/// Normals steeper than this above (or below) horizontal take the footprint's minor axis as
/// their closing axis, radians (60°).
const STEEP_NORMAL_RAD: f64 = 1.047;

/// Radius of the neighbourhood whose footprint gives the minor axis, metres.
const FOOTPRINT_RADIUS_M: f64 = 0.015;

/// Rotation whose columns are the TCP axes x = y × z, y, z.
pub(crate) fn tcp_rotation(y: &Vector3, z: &Vector3) -> UnitQuaternion {
    let x = y.cross(z);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, *y, *z],
    )))
}

/// Two unit vectors spanning the plane perpendicular to `up`.
fn horizontal_basis(up: &Vector3) -> (Vector3, Vector3) {
    let seed = if up.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = (seed - up * up.dot(&seed)).normalize();
    (e1, up.cross(&e1))
}

/// The horizontal direction in which the surface around `point` is narrowest, pointing from
/// the neighbourhood's centre towards `point` (so the +y finger sits on the point's side).
fn footprint_minor_axis(
    point: &Point3,
    up: &Vector3,
    index: &PointIndex,
    points: &[Point3],
) -> Option<Footprint> {
    let near = index.within(point, FOOTPRINT_RADIUS_M);
    if near.len() < 3 {
        return None;
    }
    let (e1, e2) = horizontal_basis(up);
    let centre = near
        .iter()
        .fold(Vector3::zeros(), |acc, &(i, _)| acc + points[i].coords)
        / near.len() as f64;
    let mut covariance = Matrix2::zeros();
    for &(i, _) in &near {
        let d = points[i].coords - centre;
        let uv = nalgebra::Vector2::new(d.dot(&e1), d.dot(&e2));
        covariance += uv * uv.transpose();
    }
    let eigen = covariance.symmetric_eigen();
    let minor = if eigen.eigenvalues[0] <= eigen.eigenvalues[1] {
        0
    } else {
        1
    };
    let v = eigen.eigenvectors.column(minor);
    let axis = (e1 * v[0] + e2 * v[1]).try_normalize(1e-9)?;
    let major_m2 = eigen.eigenvalues[1 - minor];
    Some(Footprint {
        minor_axis: if axis.dot(&(point.coords - centre)) < 0.0 {
            -axis
        } else {
            axis
        },
        elongated: major_m2 > 0.0 && eigen.eigenvalues[minor] < ELONGATED_RATIO * major_m2,
    })
}

/// The horizontal shape of the surface around a point.
struct Footprint {
    /// Where the surface is narrowest, pointing from its centre towards the point.
    minor_axis: Vector3,
    /// True when clearly narrower one way than the other (variance ratio below
    /// [`ELONGATED_RATIO`]): a handle, a wall, a rim.
    elongated: bool,
}

/// Variance ratio (minor / major) below which a footprint is elongated.
const ELONGATED_RATIO: f64 = 0.5;

/// A candidate's closing axis (TCP y, from the −y finger to the +y finger).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosingAxis {
    /// Unit, horizontal.
    pub y: Vector3,
    /// True when taken from the footprint because the normal is steep: the hand is then
    /// centred over the point instead of having a fingertip against it.
    pub across_footprint: bool,
}

/// The closing axes tried for a candidate at `point` (see the module header): the levelled
/// normal, and across the footprint where that is elongated and points another way (on a
/// cup's handle the recovered normals scatter, and the narrow way across the handle is the
/// one a parallel hand can close on). Steep normals get the footprint's axis alone.
pub fn closing_axes(
    point: &Point3,
    normal: &Vector3,
    up: &Vector3,
    index: &PointIndex,
    points: &[Point3],
) -> Vec<ClosingAxis> {
    let Some(n) = normal.try_normalize(1e-12) else {
        return Vec::new();
    };
    let tilt_rad = up.dot(&n).clamp(-1.0, 1.0).asin().abs();
    let footprint = footprint_minor_axis(point, up, index, points);
    if tilt_rad >= STEEP_NORMAL_RAD {
        return footprint
            .map(|f| ClosingAxis {
                y: f.minor_axis,
                across_footprint: true,
            })
            .into_iter()
            .collect();
    }
    let Some(level) = (n - up * up.dot(&n)).try_normalize(1e-9) else {
        return Vec::new();
    };
    let mut axes = vec![ClosingAxis {
        y: level,
        across_footprint: false,
    }];
    if let Some(f) = footprint.filter(|f| f.elongated) {
        // Turned so the +y finger still faces the point's side.
        let y = if f.minor_axis.dot(&level) < 0.0 {
            -f.minor_axis
        } else {
            f.minor_axis
        };
        if y.dot(&level) < DISTINCT_AXES_COS {
            axes.push(ClosingAxis {
                y,
                across_footprint: false,
            });
        }
    }
    axes
}

/// Two closing axes closer than this cosine (30°) are one.
const DISTINCT_AXES_COS: f64 = 0.866;

/// The shallowest pose of a candidate: the TCP axes from the closing axis and straight down,
/// turned by `rotation_rad` about y; the origin midway between `point` and the first surface
/// the −y finger meets coming from the full opening (or at `point` itself for a footprint
/// axis). `known_space`: the fingers close on the completed mesh, not the table walls
/// (`ClosingMesh::closing_parts`).
pub fn candidate_start(
    point: &Point3,
    axis: &ClosingAxis,
    rotation_rad: f64,
    up: &Vector3,
    mesh: &ClosingMesh,
    known_space: bool,
    gripper: &Gripper,
) -> Result<Isometry3, CloseFailure> {
    let y = axis.y;
    let z = Rotation3::from_axis_angle(&Unit::new_unchecked(y), rotation_rad) * -up;
    let origin = if axis.across_footprint {
        *point
    } else {
        let width_m = first_front_hit_width(mesh, known_space, point, &y, gripper.opening_max_m)?;
        point - y * (width_m / 2.0)
    };
    Ok(Isometry3::from_parts(
        Translation3::from(origin.coords),
        tcp_rotation(&y, &z),
    ))
}

/// `start` and the poses advanced from it along its approach axis (TCP z) every `step_m`,
/// up to `limit_m`; the limit itself is the last pose, so the deepest pose the table allows
/// is always tried (a spoon's handle is only a few millimetres high). A negative limit (the
/// start is already too low for the table) gives the one pose backed off to it.
pub fn advanced(start: &Isometry3, step_m: f64, limit_m: f64) -> Vec<Isometry3> {
    let z = start.rotation * Vector3::z();
    let at = |d: f64| {
        Isometry3::from_parts(
            Translation3::from(start.translation.vector + z * d),
            start.rotation,
        )
    };
    if limit_m < 0.0 {
        return vec![at(limit_m)];
    }
    let mut poses = vec![*start];
    if !(limit_m > 0.0 && step_m > 0.0) {
        return poses;
    }
    let mut d = step_m;
    while d < limit_m - 1e-4 {
        poses.push(at(d));
        d += step_m;
    }
    poses.push(at(limit_m));
    poses
}
