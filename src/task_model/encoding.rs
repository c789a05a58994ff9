//! The keypoint-relative encoding of a surface point (sec. III-C, eq. 6).
//!
//! The paper takes the vector from a keypoint to a grasp point in that keypoint's frame,
//! scales it onto a sphere of radius S (the link length) and fits mixtures over the spherical
//! angles (θ, φ). We keep the idea and change the coordinates:
//!
//! - **Direction as a unit vector** `(u_x, u_y, u_z)` instead of raw angles. θ wraps at ±π
//!   and φ is singular at the poles, so a Gaussian over (θ, φ) splits one cluster in two
//!   at the seam; the unit vector is continuous everywhere, and a full-covariance Gaussian
//!   over it is a good local model of a cap on the sphere.
//! - **Scale-free distance** `ρ = |v| / S` as a fourth feature. The paper's encoding drops
//!   the distance entirely, so every point on a ray from the keypoint looks alike; ρ keeps
//!   "how far along" while staying invariant to uniform scaling of the object.
//!
//! Invariance (hypothesis H3): `v` is expressed in the keypoint frame, which moves with the
//! object under rotation and translation, and both the direction and ρ are ratios of lengths
//! that scale together, so the features are unchanged by rotation, translation and uniform
//! scale whenever the frames themselves are equivariant (`keypoints::link_frame`).
//!
//! **Links without a third keypoint** (a screwdriver's, a brush's) take their roll about the
//! link from the principal axes of the object's points, which a round cross-section leaves
//! undetermined: the frame may turn about x between instances, views or poses. For those links
//! [`Encoding::Axial`] keeps only what the roll cannot change: `[u_x, ρ]`, the angle from the
//! link axis and the scaled distance, which place the point in the (axial, radial) half-plane.
//!
//! A point that coincides with the keypoint has no direction: it gets the frame's x axis,
//! which is harmless (ρ = 0 already tells the mixture where it is).

use crate::geometry::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Which features a link's mixtures are fitted on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    /// `[u_x, u_y, u_z, ρ]`: the link has a third keypoint, so the frame's roll is fixed.
    #[default]
    Full,
    /// `[u_x, ρ]`: invariant to the frame's roll about the link.
    Axial,
}

impl Encoding {
    /// The encoding a link gets: axial when no third keypoint fixes its roll.
    pub fn for_link(link: &crate::keypoints::Link) -> Self {
        if link.third.is_some() {
            Encoding::Full
        } else {
            Encoding::Axial
        }
    }

    /// The features of `point_in_world` relative to the keypoint frame.
    pub fn features(
        self,
        point_in_world: &Point3,
        world_from_keypoint: &Isometry3,
        link_length_m: f64,
    ) -> Vec<f64> {
        let f = encode(point_in_world, world_from_keypoint, link_length_m);
        match self {
            Encoding::Full => f.to_vec(),
            Encoding::Axial => vec![f[0], f[3]],
        }
    }
}

/// Number of features per encoded point: `[u_x, u_y, u_z, ρ]`.
pub const FEATURE_DIM: usize = 4;

/// Below this distance (as a fraction of the link length) a point counts as sitting on the
/// keypoint and its direction is not meaningful.
const COINCIDENT_FRACTION: f64 = 1e-9;

/// Encodes `point_in_world` relative to a keypoint frame.
///
/// `world_from_keypoint` has its origin at the keypoint and its axes from the link
/// (`keypoints::link_frame`, with the origin moved to the keypoint being encoded);
/// `link_length_m` is S of eq. 6 and must be positive.
pub fn encode(
    point_in_world: &Point3,
    world_from_keypoint: &Isometry3,
    link_length_m: f64,
) -> [f64; FEATURE_DIM] {
    let point_in_keypoint = world_from_keypoint.inverse_transform_point(point_in_world);
    let v: Vector3 = point_in_keypoint.coords;
    let distance_m = v.norm();
    let rho = distance_m / link_length_m;
    let direction = if rho > COINCIDENT_FRACTION {
        v / distance_m
    } else {
        Vector3::x()
    };
    [direction.x, direction.y, direction.z, rho]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::UnitQuaternion;
    use nalgebra::Translation3;

    #[test]
    fn encodes_direction_and_scaled_distance_in_the_keypoint_frame() {
        // Keypoint at (1, 0, 0), frame rotated 90° about z: the frame's x axis is world y.
        let frame = Isometry3::from_parts(
            Translation3::new(1.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        let f = encode(&Point3::new(1.0, 0.3, 0.0), &frame, 0.15);
        assert!((f[0] - 1.0).abs() < 1e-12, "world +y is frame +x: {f:?}");
        assert!(f[1].abs() < 1e-12 && f[2].abs() < 1e-12);
        assert!((f[3] - 2.0).abs() < 1e-12, "0.3 m over S = 0.15 m is ρ = 2");
    }

    #[test]
    fn is_continuous_across_the_azimuth_seam() {
        // Two points either side of θ = ±π are 2 mm apart; their features must be close too
        // (raw θ would jump by 2π here).
        let frame = Isometry3::identity();
        let a = encode(&Point3::new(-0.1, 0.001, 0.02), &frame, 0.1);
        let b = encode(&Point3::new(-0.1, -0.001, 0.02), &frame, 0.1);
        let gap: f64 = a.iter().zip(&b).map(|(x, y)| (x - y).powi(2)).sum::<f64>();
        assert!(
            gap.sqrt() < 0.03,
            "features jump at the seam: {a:?} vs {b:?}"
        );
    }

    #[test]
    fn invariant_to_uniform_scale_and_rigid_motion() {
        let frame = Isometry3::from_parts(
            Translation3::new(0.02, -0.01, 0.05),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let p = Point3::new(0.07, 0.03, 0.09);
        let base = encode(&p, &frame, 0.12);
        let motion = Isometry3::from_parts(
            Translation3::new(-0.4, 0.2, 0.1),
            UnitQuaternion::from_euler_angles(-0.7, 0.5, 2.0),
        );
        let scale = 1.37;
        let moved_frame = Isometry3::from_parts(
            Translation3::from((motion * Point3::from(frame.translation.vector * scale)).coords),
            motion.rotation * frame.rotation,
        );
        let moved_point = motion * Point3::from(p.coords * scale);
        let moved = encode(&moved_point, &moved_frame, 0.12 * scale);
        for (x, y) in base.iter().zip(&moved) {
            assert!((x - y).abs() < 1e-12, "{base:?} vs {moved:?}");
        }
    }

    #[test]
    fn axial_features_ignore_roll_about_the_link() {
        let p = Point3::new(0.05, 0.02, -0.01);
        let rolled = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 2.1),
        );
        let a = Encoding::Axial.features(&p, &Isometry3::identity(), 0.1);
        let b = Encoding::Axial.features(&p, &rolled, 0.1);
        assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
        let full_a = Encoding::Full.features(&p, &Isometry3::identity(), 0.1);
        let full_b = Encoding::Full.features(&p, &rolled, 0.1);
        assert!(
            (full_a[1] - full_b[1]).abs() > 0.1,
            "the full encoding does see the roll"
        );
    }

    #[test]
    fn point_on_the_keypoint_has_zero_distance() {
        let f = encode(&Point3::new(0.0, 0.0, 0.0), &Isometry3::identity(), 0.1);
        assert_eq!(f, [1.0, 0.0, 0.0, 0.0]);
    }
}
