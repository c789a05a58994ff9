//! The URDF's primitive collision shapes (issue 4's "simple collision primitives"; the paper
//! has none) and the queries the arm needs of them: how far a shape's lowest point is above
//! a plane, and the signed distance of a point. Both are exact for spheres, boxes, cylinders
//! and capsules, so the table check needs no mesh.

use crate::geometry::{Isometry3, Plane, Point3, Vector3};
use nalgebra::Vector2;

/// A collision primitive in its own frame (URDF conventions: centred on the origin,
/// cylinders and capsules along z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    /// A sphere of the given radius.
    Sphere {
        /// Radius, metres.
        radius_m: f64,
    },
    /// A solid box.
    Box {
        /// Half the edge lengths along x, y, z, metres.
        half_extents_m: Vector3,
    },
    /// A solid cylinder along z.
    Cylinder {
        /// Radius, metres.
        radius_m: f64,
        /// Length along z, metres.
        length_m: f64,
    },
    /// A cylinder along z with hemispherical caps (length excludes the caps).
    Capsule {
        /// Radius, metres.
        radius_m: f64,
        /// Length of the cylindrical part along z, metres.
        length_m: f64,
    },
}

impl Primitive {
    /// Signed distance from `plane` to the shape's lowest point (along the plane normal):
    /// negative when the shape reaches through the plane. `plane_frame_from_shape` places the
    /// shape in the frame the plane is expressed in.
    pub fn clearance_to_plane_m(&self, plane_frame_from_shape: &Isometry3, plane: &Plane) -> f64 {
        let centre = plane_frame_from_shape.translation.vector;
        let centre_height_m = plane.normal.dot(&centre) - plane.offset_m;
        let normal_in_shape = plane_frame_from_shape
            .rotation
            .inverse_transform_vector(&plane.normal);
        centre_height_m - self.extent_along_m(&normal_in_shape)
    }

    /// How far the shape reaches from its centre along a unit direction given in the shape's
    /// frame (its support distance): the components of the direction are the cosines it needs.
    pub fn extent_along_m(&self, direction_in_shape: &Vector3) -> f64 {
        match *self {
            Primitive::Sphere { radius_m } => radius_m,
            Primitive::Box { half_extents_m } => half_extents_m.dot(&direction_in_shape.abs()),
            Primitive::Cylinder { radius_m, length_m } => {
                let along = direction_in_shape.z.abs();
                let across = (1.0 - along * along).max(0.0).sqrt();
                0.5 * length_m * along + radius_m * across
            }
            Primitive::Capsule { radius_m, length_m } => {
                0.5 * length_m * direction_in_shape.z.abs() + radius_m
            }
        }
    }

    /// Signed distance from a point (in the shape's frame) to the surface, metres:
    /// negative inside. Exact for all four shapes.
    pub fn signed_distance_m(&self, point_in_shape: &Point3) -> f64 {
        let p = point_in_shape.coords;
        // Distance to a region bounded by two slabs: outside part plus (negative) inside part.
        let rounded = |d: Vector2<f64>| d.sup(&Vector2::zeros()).norm() + d.x.max(d.y).min(0.0);
        match *self {
            Primitive::Sphere { radius_m } => p.norm() - radius_m,
            Primitive::Box { half_extents_m } => {
                let q = p.abs() - half_extents_m;
                q.sup(&Vector3::zeros()).norm() + q.max().min(0.0)
            }
            Primitive::Cylinder { radius_m, length_m } => rounded(Vector2::new(
                p.xy().norm() - radius_m,
                p.z.abs() - 0.5 * length_m,
            )),
            Primitive::Capsule { radius_m, length_m } => {
                let half = 0.5 * length_m;
                Vector3::new(p.x, p.y, p.z - p.z.clamp(-half, half)).norm() - radius_m
            }
        }
    }

    /// Builds a primitive from a URDF geometry; `Ok(None)` for a mesh (not a primitive),
    /// `Err` with a description when a size is not a positive finite number.
    pub(crate) fn from_urdf(geometry: &urdf_rs::Geometry) -> Result<Option<Primitive>, String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(format!("{name} {v} is not a positive finite length"))
            }
        };
        Ok(Some(match geometry {
            urdf_rs::Geometry::Sphere { radius } => Primitive::Sphere {
                radius_m: positive("sphere radius", *radius)?,
            },
            urdf_rs::Geometry::Box { size } => Primitive::Box {
                half_extents_m: Vector3::new(
                    positive("box size x", size[0])?,
                    positive("box size y", size[1])?,
                    positive("box size z", size[2])?,
                ) * 0.5,
            },
            urdf_rs::Geometry::Cylinder { radius, length } => Primitive::Cylinder {
                radius_m: positive("cylinder radius", *radius)?,
                length_m: positive("cylinder length", *length)?,
            },
            urdf_rs::Geometry::Capsule { radius, length } => Primitive::Capsule {
                radius_m: positive("capsule radius", *radius)?,
                length_m: positive("capsule length", *length)?,
            },
            urdf_rs::Geometry::Mesh { .. } => return Ok(None),
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::UnitQuaternion;
    use nalgebra::Translation3;
    use std::f64::consts::FRAC_PI_2;

    fn at(x: f64, y: f64, z: f64, rotation: UnitQuaternion) -> Isometry3 {
        Isometry3::from_parts(Translation3::new(x, y, z), rotation)
    }

    #[test]
    fn lowest_points_above_the_table() {
        let table = Plane::table_z0();
        let upright = UnitQuaternion::identity();
        let lying = UnitQuaternion::from_euler_angles(FRAC_PI_2, 0.0, 0.0);
        let sphere = Primitive::Sphere { radius_m: 0.05 };
        assert!(
            (sphere.clearance_to_plane_m(&at(1.0, 2.0, 0.2, upright), &table) - 0.15).abs() < 1e-12
        );
        let cylinder = Primitive::Cylinder {
            radius_m: 0.05,
            length_m: 0.3,
        };
        // Standing: half its length below the centre; lying: its radius.
        assert!(
            (cylinder.clearance_to_plane_m(&at(0.0, 0.0, 0.2, upright), &table) - 0.05).abs()
                < 1e-12
        );
        assert!(
            (cylinder.clearance_to_plane_m(&at(0.0, 0.0, 0.2, lying), &table) - 0.15).abs() < 1e-12
        );
        let capsule = Primitive::Capsule {
            radius_m: 0.05,
            length_m: 0.3,
        };
        assert!(
            (capsule.clearance_to_plane_m(&at(0.0, 0.0, 0.2, upright), &table) - 0.0).abs() < 1e-12
        );
        let cube = Primitive::Box {
            half_extents_m: Vector3::new(0.1, 0.1, 0.1),
        };
        // A cube balanced on an edge reaches down by half its face diagonal.
        let on_edge = UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_4, 0.0, 0.0);
        let expected = 0.3 - 0.1 * 2f64.sqrt();
        assert!(
            (cube.clearance_to_plane_m(&at(0.0, 0.0, 0.3, on_edge), &table) - expected).abs()
                < 1e-12
        );
        assert!(cube.clearance_to_plane_m(&at(0.0, 0.0, 0.05, upright), &table) < 0.0);
    }

    #[test]
    fn signed_distances_inside_and_out() {
        let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
        let cylinder = Primitive::Cylinder {
            radius_m: 0.05,
            length_m: 0.3,
        };
        assert!((cylinder.signed_distance_m(&p(0.0, 0.0, 0.0)) + 0.05).abs() < 1e-12);
        assert!((cylinder.signed_distance_m(&p(0.08, 0.0, 0.1)) - 0.03).abs() < 1e-12);
        assert!((cylinder.signed_distance_m(&p(0.08, 0.0, 0.19)) - 0.05).abs() < 1e-12);
        let cube = Primitive::Box {
            half_extents_m: Vector3::new(0.1, 0.2, 0.3),
        };
        assert!((cube.signed_distance_m(&p(0.0, 0.15, 0.0)) + 0.05).abs() < 1e-12);
        assert!((cube.signed_distance_m(&p(0.13, 0.24, 0.0)) - 0.05).abs() < 1e-12);
        let capsule = Primitive::Capsule {
            radius_m: 0.05,
            length_m: 0.3,
        };
        assert!((capsule.signed_distance_m(&p(0.0, 0.0, 0.25)) - 0.05).abs() < 1e-12);
        assert!(
            (Primitive::Sphere { radius_m: 0.1 }.signed_distance_m(&p(0.0, 0.3, 0.4)) - 0.4).abs()
                < 1e-12
        );
    }
}
