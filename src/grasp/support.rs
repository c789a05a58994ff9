//! Table-supported completion of an open reconstruction, for closing and collision only.
//!
//! A pSDF fused from views above the table never sees the object's underside, so the mesh of
//! marching cubes ends in an open lower rim (on a lying screwdriver, a few millimetres below
//! the handle's widest line). A finger ray that enters through that gap meets the inside of
//! the far wall and finds no contact, and a finger box that dips under the rim overlaps
//! nothing. Departure from the paper (which closes GraspIt's hand on the mesh as it is): we
//! assume what a robot engineer assumes of an object resting on a table, that the space
//! between an unobserved lower rim and the table is solid, and close the mesh by dropping a
//! wall from every such rim edge straight down onto the table plane.
//!
//! A boundary edge is a lower rim when the triangle it bounds lies above it and nothing of
//! the observed mesh lies straight below it. The second test leaves holes in a side wall
//! alone: a wall dropped from a hole's upper edge would stand proud of a tapered cup's lower
//! body and catch the finger first. Contacts on a wall are not observed data: the planner
//! rejects them.

use crate::geometry::{Plane, Point3, TriMesh};
use parry3d_f64::query::Ray;
use parry3d_f64::shape::CompositeShapeRef;
use std::collections::HashMap;

/// Rim edges lower than this above the table already touch it, metres.
const ON_TABLE_M: f64 = 0.001;

/// Start of the downward probe below a rim edge, metres: clear of the edge's own triangles.
const PROBE_START_M: f64 = 0.0005;

/// `mesh` with walls from its lower rims down to `table`. A closed mesh is returned as it is.
pub fn complete_to_table(mesh: &TriMesh, table: &Plane) -> TriMesh {
    let Ok(parry) = mesh.to_parry() else {
        return mesh.clone();
    };
    let down = -table.normal.into_inner();
    let observed_below = |a: &Point3, b: &Point3, height_m: f64| {
        let start = Point3::from((a.coords + b.coords) / 2.0) + down * PROBE_START_M;
        let ray = Ray::new(start, down);
        CompositeShapeRef(&parry)
            .cast_local_ray(&ray, height_m, false)
            .is_some()
    };
    let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
    for tri in &mesh.triangles {
        for k in 0..3 {
            *directed.entry((tri[k], tri[(k + 1) % 3])).or_default() += 1;
        }
    }
    let height = |i: u32| table.signed_distance_m(&mesh.vertices[i as usize]);
    let mut vertices = mesh.vertices.clone();
    let mut triangles = mesh.triangles.clone();
    let mut dropped: HashMap<u32, u32> = HashMap::new();
    let mut foot = |i: u32, vertices: &mut Vec<Point3>| -> u32 {
        *dropped.entry(i).or_insert_with(|| {
            let v = mesh.vertices[i as usize];
            vertices.push(v - table.normal.into_inner() * table.signed_distance_m(&v));
            (vertices.len() - 1) as u32
        })
    };
    for tri in &mesh.triangles {
        for k in 0..3 {
            let (a, b, c) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
            if directed.contains_key(&(b, a)) {
                continue; // an interior edge
            }
            let edge_height_m = (height(a) + height(b)) / 2.0;
            if height(c) <= edge_height_m || edge_height_m < ON_TABLE_M {
                continue;
            }
            let (pa, pb) = (mesh.vertices[a as usize], mesh.vertices[b as usize]);
            if observed_below(&pa, &pb, edge_height_m) {
                continue;
            }
            // The wall traverses the rim edge b → a, opposite to its triangle, so that the
            // completed surface stays consistently wound (outward normals).
            let (a_foot, b_foot) = (foot(a, &mut vertices), foot(b, &mut vertices));
            triangles.push([b, a, a_foot]);
            triangles.push([b, a_foot, b_foot]);
        }
    }
    TriMesh {
        vertices,
        triangles,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vector3;

    /// A square tube 20 mm wide from z = 10 mm to 30 mm, outward wound, open at both ends.
    fn open_tube() -> TriMesh {
        let h = 0.01;
        let corners = [(-h, -h), (h, -h), (h, h), (-h, h)];
        let mut vertices = Vec::new();
        for z in [0.01, 0.03] {
            for (x, y) in corners {
                vertices.push(Point3::new(x, y, z));
            }
        }
        let mut triangles = Vec::new();
        for k in 0..4u32 {
            let (a, b) = (k, (k + 1) % 4);
            triangles.push([a, b, b + 4]);
            triangles.push([a, b + 4, a + 4]);
        }
        TriMesh {
            vertices,
            triangles,
        }
    }

    #[test]
    fn drops_walls_from_the_lower_rim_only() {
        let tube = open_tube();
        let done = complete_to_table(&tube, &Plane::table_z0());
        // Four lower rim edges, two wall triangles each; the upper rim is left open.
        assert_eq!(done.triangles.len(), tube.triangles.len() + 8);
        assert_eq!(done.vertices.len(), tube.vertices.len() + 4);
        let lowest = done.vertices.iter().map(|v| v.z).fold(f64::MAX, f64::min);
        assert!(lowest.abs() < 1e-12);
        // Walls face outward like the tube's sides.
        for t in tube.triangles.len()..done.triangles.len() {
            let [a, b, c] = done.corners(t);
            let centre = (a.coords + b.coords + c.coords) / 3.0;
            let outward = Vector3::new(centre.x, centre.y, 0.0);
            assert!(done.triangle_normal(t).dot(&outward) > 0.0, "triangle {t}");
        }
        // Completing twice adds nothing: the old rim is now interior, the feet are on the table.
        assert_eq!(
            complete_to_table(&done, &Plane::table_z0()).triangles.len(),
            done.triangles.len()
        );
    }
}
