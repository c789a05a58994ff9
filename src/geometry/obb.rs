//! An oriented box tested against triangles and axis-aligned boxes by separating axes.
//!
//! The planner asks, for every hand pose it keeps, whether any of the hand's boxes overlaps
//! the reconstructed mesh. parry answers that by walking every triangle whose bounding box
//! meets the box's *world* bounding box and running its generic support-map test on each.
//! A hand box turned about the vertical and tilted by 20° has a world bounding box several
//! times its own volume; next to a cup's wall that meant ~1700 triangle tests per box.
//! Here the BVH is pruned against the box itself ([`OrientedBox::may_overlap_aabb`]) and
//! each remaining triangle gets the 13-axis box–triangle test of Akenine-Möller (2001),
//! written out for this one pair of shapes.

use super::{Isometry3, Point3, Vector3};

/// A box with its own axes: centre, unit axes and half extents, all in one frame (the
/// world's, for the planner).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    centre: Point3,
    /// The box's x, y, z axes.
    axes: [Vector3; 3],
    half_extents_m: Vector3,
}

impl OrientedBox {
    /// The box of `half_extents_m` about the origin of its own frame, placed by
    /// `world_from_box`.
    pub fn new(world_from_box: &Isometry3, half_extents_m: Vector3) -> Self {
        let r = world_from_box.rotation;
        OrientedBox {
            centre: Point3::from(world_from_box.translation.vector),
            axes: [r * Vector3::x(), r * Vector3::y(), r * Vector3::z()],
            half_extents_m,
        }
    }

    /// `p` in the box's frame, relative to its centre.
    fn local(&self, p: &Point3) -> Vector3 {
        let d = p - self.centre;
        Vector3::new(
            d.dot(&self.axes[0]),
            d.dot(&self.axes[1]),
            d.dot(&self.axes[2]),
        )
    }

    /// False only when the box and the axis-aligned box `mins`–`maxs` are separated along a
    /// world axis or one of the box's own axes. Two boxes separated only along an edge
    /// cross-product still answer true: this is a pruning test for BVH nodes.
    pub fn may_overlap_aabb(&self, mins: &Point3, maxs: &Point3) -> bool {
        let aabb_centre = Point3::from((mins.coords + maxs.coords) / 2.0);
        let aabb_half = (maxs - mins) / 2.0;
        let d = self.centre - aabb_centre;
        let h = &self.half_extents_m;
        for k in 0..3 {
            // The box's extent along world axis k.
            let reach = h.x * self.axes[0][k].abs()
                + h.y * self.axes[1][k].abs()
                + h.z * self.axes[2][k].abs();
            if d[k].abs() > aabb_half[k] + reach {
                return false;
            }
        }
        for (i, axis) in self.axes.iter().enumerate() {
            let aabb_reach = aabb_half.x * axis.x.abs()
                + aabb_half.y * axis.y.abs()
                + aabb_half.z * axis.z.abs();
            if d.dot(axis).abs() > h[i] + aabb_reach {
                return false;
            }
        }
        true
    }

    /// True when the closed box and the triangle `a b c` share a point.
    pub fn overlaps_triangle(&self, a: &Point3, b: &Point3, c: &Point3) -> bool {
        let v = [self.local(a), self.local(b), self.local(c)];
        let h = &self.half_extents_m;
        // Does the projection of the triangle onto `axis` miss [−r, r]?
        let separated = |axis: &Vector3, r: f64| {
            let p = [v[0].dot(axis), v[1].dot(axis), v[2].dot(axis)];
            let lo = p[0].min(p[1]).min(p[2]);
            let hi = p[0].max(p[1]).max(p[2]);
            lo > r || hi < -r
        };
        // The box's face normals: the triangle's bounding box against the box.
        for k in 0..3 {
            let lo = v[0][k].min(v[1][k]).min(v[2][k]);
            let hi = v[0][k].max(v[1][k]).max(v[2][k]);
            if lo > h[k] || hi < -h[k] {
                return false;
            }
        }
        let edges = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
        // The triangle's plane.
        let normal = edges[0].cross(&edges[1]);
        let plane_reach = h.x * normal.x.abs() + h.y * normal.y.abs() + h.z * normal.z.abs();
        if normal.dot(&v[0]).abs() > plane_reach {
            return false;
        }
        // Each box axis crossed with each triangle edge. Parallel pairs give a zero axis,
        // which separates nothing and is skipped.
        for edge in &edges {
            for k in 0..3 {
                let axis = Vector3::ith(k, 1.0).cross(edge);
                if axis.norm_squared() < 1e-24 {
                    continue;
                }
                let r = h.x * axis.x.abs() + h.y * axis.y.abs() + h.z * axis.z.abs();
                if separated(&axis, r) {
                    return false;
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::UnitQuaternion;
    use parry3d_f64::query;
    use parry3d_f64::shape::{Cuboid, Triangle};
    use rand::{Rng, SeedableRng};

    fn random_pose(rng: &mut impl Rng) -> Isometry3 {
        let t = Vector3::new(
            rng.random_range(-0.03..0.03),
            rng.random_range(-0.03..0.03),
            rng.random_range(-0.03..0.03),
        );
        let r = UnitQuaternion::from_euler_angles(
            rng.random_range(-3.2..3.2),
            rng.random_range(-1.6..1.6),
            rng.random_range(-3.2..3.2),
        );
        Isometry3::from_parts(t.into(), r)
    }

    fn random_point(rng: &mut impl Rng) -> Point3 {
        Point3::new(
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.05..0.05),
            rng.random_range(-0.05..0.05),
        )
    }

    /// Agrees with parry's box–triangle test on random pairs, except where the two only
    /// touch (distance below a micrometre), where either answer is right.
    #[test]
    fn triangle_test_agrees_with_parry() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let (mut overlapping, mut apart) = (0, 0);
        for _ in 0..20_000 {
            let pose = random_pose(&mut rng);
            let half = Vector3::new(
                rng.random_range(0.002..0.03),
                rng.random_range(0.002..0.03),
                rng.random_range(0.002..0.03),
            );
            let [a, b, c] = [0; 3].map(|_| random_point(&mut rng));
            let ours = OrientedBox::new(&pose, half).overlaps_triangle(&a, &b, &c);
            let triangle = Triangle::new(a, b, c);
            let cuboid = Cuboid::new(half);
            let identity = Isometry3::identity();
            let theirs = query::intersection_test(&pose, &cuboid, &identity, &triangle)
                .expect("parry supports cuboid–triangle");
            if ours != theirs {
                let gap_m = query::distance(&pose, &cuboid, &identity, &triangle)
                    .expect("parry supports cuboid–triangle");
                assert!(gap_m < 1e-6, "ours {ours}, parry {theirs}, gap {gap_m} m");
            }
            if ours {
                overlapping += 1;
            } else {
                apart += 1;
            }
        }
        // Both outcomes are well represented, so the agreement means something.
        assert!(
            overlapping > 2000 && apart > 2000,
            "{overlapping} / {apart}"
        );
    }

    /// Never prunes a node the box actually overlaps (tested on random boxes against
    /// random axis-aligned boxes, via parry's exact cuboid–cuboid test).
    #[test]
    fn aabb_test_is_conservative_and_prunes() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let mut pruned = 0;
        for _ in 0..20_000 {
            let pose = random_pose(&mut rng);
            let half = Vector3::new(0.03, 0.01, 0.005);
            let centre = random_point(&mut rng);
            let aabb_half = Vector3::new(
                rng.random_range(0.001..0.02),
                rng.random_range(0.001..0.02),
                rng.random_range(0.001..0.02),
            );
            let (mins, maxs) = (centre - aabb_half, centre + aabb_half);
            let may = OrientedBox::new(&pose, half).may_overlap_aabb(&mins, &maxs);
            let overlaps = query::intersection_test(
                &pose,
                &Cuboid::new(half),
                &Isometry3::translation(centre.x, centre.y, centre.z),
                &Cuboid::new(aabb_half),
            )
            .expect("parry supports cuboid–cuboid");
            assert!(may || !overlaps, "pruned an overlapping node");
            if !may {
                pruned += 1;
            }
        }
        assert!(pruned > 2000, "prunes {pruned} of 20000");
    }
}
