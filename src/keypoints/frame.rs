//! Keypoint frames (sec. III-C): the class-specific Euclidean coordinate system of a link.
//!
//! Origin at the link's reference keypoint `from`, x along the link toward `to`, and
//! - **third keypoint** (`Link::third`): z is the normal of the plane through the three
//!   keypoints, `z = x × (third − from)` normalised, and `y = z × x`, so y points toward the
//!   third keypoint's side of the link. The sign is fixed by the keypoints themselves, so the
//!   frame never flips between views, instances or poses.
//! - **principal axes** (no third keypoint, or one within [`COLLINEAR_SIN`] of the link's
//!   line): the object's points are projected on the plane ⟂ x (through the link's line) and
//!   y is the principal eigenvector of their covariance, z = x × y. An eigenvector has no
//!   sign, so we choose it from the shape: first by which side of the link the points' centroid
//!   lies on along y, else by the sign of the third moment (skew) along y; if y is symmetric
//!   both ways, the same tests on z fix z and y follows from z × x. Each test only counts if it
//!   is clear (> [`SIGN_MARGIN`] of the spread), so noise cannot flip it. An object symmetric
//!   about both axes (a cylinder) has no preferred y at all: the frame is then only determined
//!   up to a rotation about x, which [`FrameBasis::PrincipalAxes`] reports through its
//!   `anisotropy` (0 = round cross-section).
//!
//! Both constructions are equivariant: rotating and translating the keypoints and points
//! rotates and translates the frame with them, and uniform scaling changes only the origin
//! and the link length `S`, never the axes (hypothesis H3 of the paper relies on this).

use super::{ClassDef, KeypointError, Keypoints3d, Link};
use crate::geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use nalgebra::{Matrix3, Rotation3, SymmetricEigen, Translation3};

/// Links shorter than this have no usable direction (coinciding keypoints), metres.
pub const MIN_LINK_LENGTH_M: f64 = 1e-3;
/// A third keypoint whose direction from `from` is within asin(0.05) ≈ 2.9° of the link's line
/// does not define a plane that noise cannot spin; the principal-axes frame is used instead.
pub const COLLINEAR_SIN: f64 = 0.05;
/// A sign test must exceed this fraction of the points' spread to count.
pub const SIGN_MARGIN: f64 = 0.05;
/// Below this anisotropy a principal-axes frame's roll about x is set by noise, not shape.
pub const MIN_ANISOTROPY: f64 = 0.1;
/// Distances to two links closer than this fraction of the nearer one count as a tie. Points
/// beyond a shared endpoint are exactly as far from both links, and rounding must not decide
/// between them. Relative, not in metres, so that scaling the scene (H3) cannot turn a tie
/// into a choice: an absolute tolerance took one link at one scale and the other at 1.2×.
pub const LINK_TIE_TOLERANCE: f64 = 1e-9;

/// How a frame's y/z axes were fixed.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameBasis {
    /// From the plane through the link and this third keypoint.
    ThirdKeypoint(String),
    /// From the principal axes of the object's points around the link.
    PrincipalAxes {
        /// 1 − λ₂/λ₁ of the projected covariance: 0 for a round cross-section (y is then
        /// arbitrary), towards 1 for a flat object (y well defined).
        anisotropy: f64,
    },
}

/// The frame a link defines at its reference keypoint.
#[derive(Debug, Clone, PartialEq)]
pub struct KeypointFrame {
    /// Maps coordinates in the keypoint frame to the world frame.
    pub world_from_keypoint: Isometry3,
    /// `S = |to − from|`, metres: the scale of eq. 6.
    pub link_length_m: f64,
    /// How y and z were chosen.
    pub basis: FrameBasis,
}

impl KeypointFrame {
    /// A world point in this frame's coordinates (metres, not yet scaled by `S`).
    pub fn to_local(&self, point_in_world: &Point3) -> Vector3 {
        (self
            .world_from_keypoint
            .inverse_transform_point(point_in_world))
        .coords
    }

    /// The same axes and link length with the origin moved to another point, e.g. the link's
    /// `to` keypoint, whose per-link mixture needs a frame of its own.
    pub fn translated_to(&self, origin: &Point3) -> KeypointFrame {
        KeypointFrame {
            world_from_keypoint: Isometry3::from_parts(
                Translation3::from(origin.coords),
                self.world_from_keypoint.rotation,
            ),
            link_length_m: self.link_length_m,
            basis: self.basis.clone(),
        }
    }

    /// False for a principal-axes frame of a (nearly) round cross-section
    /// (anisotropy < [`MIN_ANISOTROPY`]): its y/z are then arbitrary about x, and an encoding
    /// that must be rotation invariant should not depend on the azimuth about x.
    pub fn roll_defined(&self) -> bool {
        match self.basis {
            FrameBasis::ThirdKeypoint(_) => true,
            FrameBasis::PrincipalAxes { anisotropy } => anisotropy >= MIN_ANISOTROPY,
        }
    }

    /// The frame's x, y and z axes in world coordinates.
    pub fn axes(&self) -> [Vector3; 3] {
        let r = self.world_from_keypoint.rotation;
        [r * Vector3::x(), r * Vector3::y(), r * Vector3::z()]
    }
}

fn keypoint<'a>(
    keypoints: &'a Keypoints3d,
    name: &str,
    link: &Link,
) -> Result<&'a Point3, KeypointError> {
    let p = keypoints
        .get(name)
        .ok_or_else(|| KeypointError::MissingKeypoint {
            name: name.to_string(),
            from: link.from.clone(),
            to: link.to.clone(),
        })?;
    if !p.coords.iter().all(|c| c.is_finite()) {
        return Err(KeypointError::NotFinite {
            what: format!("keypoint {name:?}"),
        });
    }
    Ok(p)
}

/// The frame of `link` (sec. III-C) from the 3-D keypoints, and the object's points when the
/// link has no usable third keypoint. Errors: the link is not the class's, a keypoint it needs
/// is missing or not finite, the keypoints coincide, or the principal-axes frame is needed
/// and the points are absent or all on the link's line.
pub fn link_frame(
    class: &ClassDef,
    link: &Link,
    keypoints: &Keypoints3d,
    object_points: Option<&[Point3]>,
) -> Result<KeypointFrame, KeypointError> {
    if !class.links.contains(link) {
        return Err(KeypointError::BadLink {
            class: class.name.clone(),
            from: link.from.clone(),
            to: link.to.clone(),
            why: "not a link of this class".into(),
        });
    }
    let from = keypoint(keypoints, &link.from, link)?;
    let to = keypoint(keypoints, &link.to, link)?;
    let along = to - from;
    let link_length_m = along.norm();
    if link_length_m < MIN_LINK_LENGTH_M {
        return Err(KeypointError::DegenerateLink {
            from: link.from.clone(),
            to: link.to.clone(),
            length_m: link_length_m,
        });
    }
    let x = along / link_length_m;
    let from_third = match &link.third {
        Some(name) => {
            let w = keypoint(keypoints, name, link)? - from;
            let w_perp = w - x * w.dot(&x);
            (w_perp.norm() > COLLINEAR_SIN * w.norm()).then(|| (name.clone(), w_perp.normalize()))
        }
        None => None,
    };
    let (y, basis) = match from_third {
        Some((name, y)) => (y, FrameBasis::ThirdKeypoint(name)),
        None => principal_y(link, from, &x, object_points)?,
    };
    // Re-orthogonalise against rounding so the rotation is exactly orthonormal.
    let y = (y - x * y.dot(&x)).normalize();
    let z = x.cross(&y);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Ok(KeypointFrame {
        world_from_keypoint: Isometry3::from_parts(
            Translation3::from(from.coords),
            UnitQuaternion::from_rotation_matrix(&rotation),
        ),
        link_length_m,
        basis,
    })
}

/// y from the principal axes of the object's points projected on the plane ⟂ x.
fn principal_y(
    link: &Link,
    origin: &Point3,
    x: &Vector3,
    object_points: Option<&[Point3]>,
) -> Result<(Vector3, FrameBasis), KeypointError> {
    let fail = |why: String| KeypointError::NoPrincipalAxes {
        from: link.from.clone(),
        to: link.to.clone(),
        why,
    };
    let points = object_points.ok_or_else(|| {
        fail("the link has no third keypoint off its line and no object points were given".into())
    })?;
    if points.len() < 3 {
        return Err(fail(format!("{} points, need at least 3", points.len())));
    }
    if let Some(i) = points
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(KeypointError::NotFinite {
            what: format!("object point {i}"),
        });
    }
    // Offsets from the link's line, in the plane ⟂ x.
    let offsets: Vec<Vector3> = points
        .iter()
        .map(|p| {
            let d = p - origin;
            d - x * d.dot(x)
        })
        .collect();
    let n = offsets.len() as f64;
    let centroid = offsets.iter().sum::<Vector3>() / n;
    let covariance = offsets
        .iter()
        .map(|q| (q - centroid) * (q - centroid).transpose())
        .sum::<Matrix3<f64>>()
        / n;
    let eigen = SymmetricEigen::new(covariance);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let (l1, l2) = (
        eigen.eigenvalues[order[0]],
        eigen.eigenvalues[order[1]].max(0.0),
    );
    let spread = l1.max(0.0).sqrt();
    if spread < 1e-6 {
        return Err(fail(
            "all points lie on the link's line (no spread across it)".into(),
        ));
    }
    let y0 = eigen.eigenvectors.column(order[0]).into_owned();
    let z0 = x.cross(&y0);
    let y = match sign_of(&offsets, &centroid, &y0, spread) {
        Some(s) => y0 * s,
        // y symmetric: fix z from the shape instead; y = z × x keeps the frame right-handed.
        None => match sign_of(&offsets, &centroid, &z0, spread) {
            Some(s) => (z0 * s).cross(x),
            None => y0,
        },
    };
    let anisotropy = if l1 > 0.0 { 1.0 - l2 / l1 } else { 0.0 };
    Ok((y, FrameBasis::PrincipalAxes { anisotropy }))
}

/// +1/−1 if the points clearly favour one direction of `axis`: by the side of the link their
/// centroid is on, else by their skew. `None` when neither is clear.
fn sign_of(offsets: &[Vector3], centroid: &Vector3, axis: &Vector3, spread: f64) -> Option<f64> {
    let side = centroid.dot(axis);
    if side.abs() > SIGN_MARGIN * spread {
        return Some(side.signum());
    }
    let n = offsets.len() as f64;
    let third_moment = offsets
        .iter()
        .map(|q| (q - centroid).dot(axis).powi(3))
        .sum::<f64>()
        / n;
    let skew = third_moment / spread.powi(3);
    (skew.abs() > SIGN_MARGIN).then(|| skew.signum())
}

/// Euclidean distance from `p` to the segment `a`–`b`, metres (to `a` if the segment is a
/// point).
pub fn distance_to_segment_m(p: &Point3, a: &Point3, b: &Point3) -> f64 {
    let ab = b - a;
    let length_sq = ab.norm_squared();
    if length_sq <= f64::MIN_POSITIVE {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&ab) / length_sq).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// The index in `class.links` of the link nearest to `p` (distance to its segment) among the
/// links whose two keypoints are present, with that distance. Ties (within
/// [`LINK_TIE_TOLERANCE`] of the distance) go to the earlier link, so the order of `class.links` is their
/// priority: a point beyond an endpoint two links share (a cup's base below `bottom`, a
/// hammer's claw beyond `handle_end`) belongs to the link listed first, whatever the
/// rounding. `None` if no link has both keypoints.
pub fn nearest_link(class: &ClassDef, keypoints: &Keypoints3d, p: &Point3) -> Option<(usize, f64)> {
    class
        .links
        .iter()
        .enumerate()
        .filter_map(|(i, link)| {
            let a = keypoints.get(&link.from)?;
            let b = keypoints.get(&link.to)?;
            Some((i, distance_to_segment_m(p, a, b)))
        })
        .fold(None, |best: Option<(usize, f64)>, (i, d)| match best {
            Some((_, best_d)) if d >= best_d * (1.0 - LINK_TIE_TOLERANCE) => best,
            _ => Some((i, d)),
        })
}
