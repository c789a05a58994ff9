//! The hand's collision geometry placed at a TCP pose and opening: boxes against the table
//! plane (exactly, by their corners) and against the reconstructed mesh (its BVH, with the
//! box–triangle test of `geometry::OrientedBox`).

use super::gripper::{BoxSpec, Gripper};
use crate::geometry::{Isometry3, OrientedBox, Plane, Point3, Vector3};
use nalgebra::Translation3;
use parry3d_f64::shape::{Cuboid, TriMesh as ParryMesh};

/// The gripper's boxes as parry shapes with their poses in the TCP frame.
#[derive(Debug, Clone)]
pub struct HandGeometry {
    palm: Vec<(Isometry3, Cuboid)>,
    /// The +y finger's boxes at zero opening (the pad's box first) as (centre, shape).
    finger: Vec<(Vector3, Cuboid)>,
}

fn cuboid(b: &BoxSpec) -> Cuboid {
    Cuboid::new(b.half_extents())
}

impl HandGeometry {
    /// Builds the shapes of a (validated) gripper.
    pub fn new(gripper: &Gripper) -> Self {
        HandGeometry {
            palm: gripper
                .palm_boxes
                .iter()
                .map(|b| (Isometry3::from(Translation3::from(b.centre())), cuboid(b)))
                .collect(),
            finger: std::iter::once(&gripper.finger_box)
                .chain(&gripper.finger_links)
                .map(|b| (b.centre(), cuboid(b)))
                .collect(),
        }
    }

    /// Every box as (`tcp_from_box`, shape) at the given opening: palm boxes, then the +y
    /// and −y fingers (each finger's pad box first).
    pub fn boxes_at(&self, opening_m: f64) -> Vec<(Isometry3, Cuboid)> {
        let mut boxes = self.palm.clone();
        let half = opening_m / 2.0;
        for side in [1.0, -1.0] {
            for (c, shape) in &self.finger {
                let centre = Vector3::new(c.x, side * (c.y + half), c.z);
                boxes.push((Isometry3::from(Translation3::from(centre)), *shape));
            }
        }
        boxes
    }

    /// Lowest signed distance (m) of any box corner above the table plane.
    pub fn table_clearance_m(
        &self,
        world_from_tcp: &Isometry3,
        opening_m: f64,
        table: &Plane,
    ) -> f64 {
        let mut lowest = f64::INFINITY;
        for (tcp_from_box, shape) in self.boxes_at(opening_m) {
            let world_from_box = world_from_tcp * tcp_from_box;
            let h = shape.half_extents;
            for corner in 0..8 {
                let local = Point3::new(
                    if corner & 1 == 0 { -h.x } else { h.x },
                    if corner & 2 == 0 { -h.y } else { h.y },
                    if corner & 4 == 0 { -h.z } else { h.z },
                );
                lowest = lowest.min(table.signed_distance_m(&(world_from_box * local)));
            }
        }
        lowest
    }

    /// True when any box overlaps the mesh surface. A box entirely inside a closed mesh is
    /// not detected; the closing rays reject poses that start inside the object. The
    /// fingers are tested before the palm: they are the boxes next to the surface.
    pub fn hits_mesh(&self, world_from_tcp: &Isometry3, opening_m: f64, mesh: &ParryMesh) -> bool {
        self.boxes_at(opening_m)
            .iter()
            .rev()
            .any(|(tcp_from_box, shape)| {
                let obb = OrientedBox::new(&(world_from_tcp * tcp_from_box), shape.half_extents);
                mesh.bvh()
                    .leaves(|node| obb.may_overlap_aabb(&node.mins(), &node.maxs()))
                    .any(|leaf| {
                        let t = mesh.triangle(leaf);
                        obb.overlaps_triangle(&t.a, &t.b, &t.c)
                    })
            })
    }
}
