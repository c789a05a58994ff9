//! Rim pinches: a candidate family for open vessels standing on the table (a departure from
//! sec. III-D, which samples every candidate ∝ T_i and places a fingertip against the point).
//!
//! A mug 78 mm across its body, held around the outside, leaves the Panda's 80 mm opening no
//! room to close; the grasp a person uses on such a cup is the pinch across the wall at the
//! rim: the hand comes straight down, one finger inside the cup and one outside, closing
//! radially. Sampling ∝ T_i reaches it only from a point on the inner wall, and one view sees
//! the inner wall at its back only, so the family is generated from the vessel's geometry:
//!
//! - the axis is the completion's revolution axis (`completion`, re-aimed and re-centred on the
//!   observed surface), given to the scene by whoever ran completion
//!   ([`super::PlanningScene::set_revolution_axis`]);
//! - it is a vessel when the axis stands within [`UPRIGHT_COS`] of the table's normal and the
//!   space on the axis just below the surface's top was **seen free** by a camera (the view
//!   looked into it): a solid of revolution (a screwdriver's handle, a bottle with its cap)
//!   gets no pinch;
//! - the rim's top is the highest recovered point near the wall's radius;
//! - poses at [`AZIMUTHS`] azimuths around the axis, the TCP's y radial (both ways: the hand
//!   is symmetric, the arm is not), at the depths below the top in [`DEPTHS_M`], with the TCP
//!   on the fitted radius so the fingers, at full opening, start on both sides of the wall.
//!
//! Every pose then closes, collides, is scored (P1–P4) and refused exactly as a sampled
//! candidate is (`planner`); an azimuth's best passing pose is one candidate.

use crate::fusion::{SpaceMap, SpaceState};
use crate::geometry::{Isometry3, Point3, Surface, Vector3};
use nalgebra::Translation3;

/// The axis must be within this cosine (20°) of the table's normal.
const UPRIGHT_COS: f64 = 0.94;

/// Azimuths around the axis at which a pinch is tried (every 15°).
pub(crate) const AZIMUTHS: usize = 24;

/// Depths of the TCP below the rim's top, metres: the pad (18 mm tall, its rays 7.2 mm
/// above and below the TCP) just under the top, then lower down the wall.
const DEPTHS_M: [f64; 3] = [0.009, 0.013, 0.018];

/// Points within this fraction of the fitted radius of the wall count towards the top.
const WALL_BAND: (f64, f64) = (0.8, 1.15);

/// How far below the top the axis must have been seen free, metres.
const SEEN_INSIDE_M: f64 = 0.015;

/// An open vessel's rim: where the pinches are placed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rim {
    /// The axis at the height of the rim's top, world frame.
    pub top: Point3,
    /// The axis direction, unit, pointing out of the opening.
    pub up: Vector3,
    /// Radius of the wall (the circle fit of the observed surface), metres.
    pub radius_m: f64,
}

impl Rim {
    /// The rim of the vessel of revolution about (`point`, `direction`) with wall radius
    /// `radius_m`, or `None` when it does not stand on the table (`table_up`) or its inside was
    /// not seen to be empty.
    pub fn find(
        point: &Point3,
        direction: &Vector3,
        radius_m: f64,
        table_up: &Vector3,
        surface: &Surface,
        space: &SpaceMap,
    ) -> Option<Rim> {
        let d = direction.try_normalize(1e-9)?;
        let up = if d.dot(table_up) < 0.0 { -d } else { d };
        if up.dot(table_up) < UPRIGHT_COS || !(radius_m > 0.0 && radius_m.is_finite()) {
            return None;
        }
        let top_height_m = surface
            .points
            .iter()
            .filter_map(|p| {
                let v = p - point;
                let h = v.dot(&up);
                let r = (v - up * h).norm();
                (r >= WALL_BAND.0 * radius_m && r <= WALL_BAND.1 * radius_m).then_some(h)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        if !top_height_m.is_finite() {
            return None;
        }
        let top = point + up * top_height_m;
        let inside = top - up * SEEN_INSIDE_M;
        (space.state_at(&inside) == SpaceState::Free).then_some(Rim { top, up, radius_m })
    }

    /// The poses of the pinch at azimuth `k` of [`AZIMUTHS`]: both hand orientations at every
    /// depth. `seed` is any unit vector not along the axis, fixing azimuth 0.
    pub fn poses(&self, k: usize, seed: &Vector3) -> Vec<Isometry3> {
        let e1 = (seed - self.up * self.up.dot(seed))
            .try_normalize(1e-9)
            .unwrap_or_else(|| self.up.cross(&Vector3::x()).normalize());
        let e2 = self.up.cross(&e1);
        let angle = std::f64::consts::TAU * k as f64 / AZIMUTHS as f64;
        let radial = e1 * angle.cos() + e2 * angle.sin();
        let z = -self.up;
        let mut poses = Vec::with_capacity(2 * DEPTHS_M.len());
        for depth_m in DEPTHS_M {
            let origin = self.top + radial * self.radius_m - self.up * depth_m;
            for y in [radial, -radial] {
                poses.push(Isometry3::from_parts(
                    Translation3::from(origin.coords),
                    super::candidates::tcp_rotation(&y, &z),
                ));
            }
        }
        poses
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on a cylinder of radius 40 mm about the z axis from z = 0 to 90 mm.
    fn cylinder() -> Surface {
        let mut points = Vec::new();
        let mut normals = Vec::new();
        for k in 0..72 {
            let a = std::f64::consts::TAU * k as f64 / 72.0;
            for j in 0..=30 {
                points.push(Point3::new(
                    0.04 * a.cos(),
                    0.04 * a.sin(),
                    0.003 * j as f64,
                ));
                normals.push(Vector3::new(a.cos(), a.sin(), 0.0));
            }
        }
        let n = points.len();
        Surface::observed(points, normals, vec![0.001; n], vec![0.0; n])
    }

    #[test]
    fn no_rim_where_no_camera_saw_inside_or_the_axis_lies_down() {
        let surface = cylinder();
        let unseen = SpaceMap::unobserved(0.002);
        let axis = Point3::origin();
        // Upright, but nothing says the inside is empty: it may be a solid.
        assert_eq!(
            Rim::find(&axis, &Vector3::z(), 0.04, &Vector3::z(), &surface, &unseen),
            None
        );
        // A bad radius is no rim either, not a panic.
        assert_eq!(
            Rim::find(
                &axis,
                &Vector3::z(),
                f64::NAN,
                &Vector3::z(),
                &surface,
                &unseen
            ),
            None
        );
        // Lying down: a pinch from above would not cross a rim.
        assert_eq!(
            Rim::find(&axis, &Vector3::x(), 0.04, &Vector3::z(), &surface, &unseen),
            None
        );
    }

    #[test]
    fn poses_come_straight_down_and_close_radially_on_the_wall() {
        let rim = Rim {
            top: Point3::new(0.1, 0.0, 0.09),
            up: Vector3::z(),
            radius_m: 0.04,
        };
        for k in 0..AZIMUTHS {
            let poses = rim.poses(k, &Vector3::x());
            assert_eq!(poses.len(), 2 * DEPTHS_M.len());
            for pose in &poses {
                let z = pose.rotation * Vector3::z();
                let y = pose.rotation * Vector3::y();
                assert!((z + Vector3::z()).norm() < 1e-9, "approach {z}");
                let o = Point3::from(pose.translation.vector);
                let radial = Vector3::new(o.x - 0.1, o.y, 0.0);
                assert!((radial.norm() - 0.04).abs() < 1e-9);
                assert!((y.dot(&radial.normalize()).abs() - 1.0).abs() < 1e-9);
                assert!(o.z < 0.09 && o.z > 0.09 - 0.02);
            }
        }
    }
}
