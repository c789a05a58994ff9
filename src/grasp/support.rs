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
//! accepts them only in the wall's top band, right under a seen rim.

use crate::geometry::neighbours::PointIndex;
use crate::geometry::{MeshError, Plane, Point3, TriMesh};
use parry3d_f64::shape::TriMesh as ParryMesh;
use std::collections::HashMap;

/// Rim edges lower than this above the table already touch it, metres.
const ON_TABLE_M: f64 = 0.001;

/// Radius of the balls stacked below a rim edge to look for observed surface, metres. Wide
/// enough to find the wall below a hole in a tapered side, which is set in from the hole's
/// upper edge by the taper.
const PROBE_RADIUS_M: f64 = 0.004;

/// Observed vertices at least this far below a rim edge count as surface under it, metres.
const BELOW_MARGIN_M: f64 = 0.0015;

/// How far below a rim edge the probe looks, metres: an unobserved band taller than this is
/// taken for the underside rather than a hole.
const PROBE_DEPTH_M: f64 = 0.012;

/// What the fingers close on: the observed reconstruction, the completed (predicted) surface
/// when there is one, and, apart, the walls that complete the observed mesh down to the
/// table. Kept as separate BVHs so the large observed mesh is indexed once, and so every hit
/// says whether it touched something observed or completed.
pub struct ClosingMesh {
    /// The reconstruction's mesh.
    pub observed: ParryMesh,
    /// The completed surface; `None` without completion.
    pub completed: Option<ParryMesh>,
    /// The walls from its lower rims to the table; `None` when there are none.
    pub walls: Option<ParryMesh>,
}

impl ClosingMesh {
    /// Indexes `mesh` and completes it down to `table`.
    pub fn new(mesh: &TriMesh, table: &Plane) -> Result<Self, MeshError> {
        // The two are independent and each takes ~10 ms on a cup: build them side by side.
        let (observed, walls) = rayon::join(|| mesh.to_parry(), || table_walls(mesh, table));
        let observed = observed?;
        let walls = if walls.triangles.is_empty() {
            None
        } else {
            Some(walls.to_parry()?)
        };
        Ok(ClosingMesh {
            observed,
            completed: None,
            walls,
        })
    }

    /// The observed mesh and its walls, with a flag that says which is the walls: the
    /// solid the mass estimate weighs.
    pub fn parts(&self) -> impl Iterator<Item = (&ParryMesh, bool)> {
        std::iter::once((&self.observed, false)).chain(self.walls.iter().map(|w| (w, true)))
    }

    /// The meshes a finger closes on and the hand must not overlap, with the walls' flag:
    /// with `known_space` (the fused grid's unknown space stands for the unseen side) the
    /// observed and the completed mesh; without, the observed mesh and its walls.
    pub fn closing_parts(&self, known_space: bool) -> impl Iterator<Item = (&ParryMesh, bool)> {
        let (completed, walls) = if known_space {
            (self.completed.as_ref(), None)
        } else {
            (None, self.walls.as_ref())
        };
        std::iter::once((&self.observed, false))
            .chain(completed.map(|c| (c, false)))
            .chain(walls.map(|w| (w, true)))
    }
}

/// The walls from the lower rims of `mesh` down to `table`, as a mesh of their own. Empty for
/// a closed mesh.
pub fn table_walls(mesh: &TriMesh, table: &Plane) -> TriMesh {
    // An edge a → b is on a boundary when b → a is absent.
    let directed = DirectedEdges::new(mesh);
    let down = -table.normal.into_inner();
    let index = PointIndex::new(&mesh.vertices);
    let height = |p: &Point3| table.signed_distance_m(p);
    // Is any observed vertex under the edge, in a stack of balls from just below it down to
    // the table?
    let observed_below = |a: &Point3, b: &Point3, edge_height_m: f64| {
        let mid = Point3::from((a.coords + b.coords) / 2.0);
        let mut depth_m = PROBE_RADIUS_M;
        while depth_m < (edge_height_m + PROBE_RADIUS_M).min(PROBE_DEPTH_M + PROBE_RADIUS_M) {
            let centre = mid + down * depth_m;
            if index.any_within(&centre, PROBE_RADIUS_M, |j| {
                height(&mesh.vertices[j]) < edge_height_m - BELOW_MARGIN_M
            }) {
                return true;
            }
            depth_m += PROBE_RADIUS_M;
        }
        false
    };
    let vertex_height = |i: u32| height(&mesh.vertices[i as usize]);
    let mut vertices: Vec<Point3> = Vec::new();
    let mut triangles = Vec::new();
    // Original vertex → (its copy, its foot on the table) in the walls' own vertex list.
    let mut copied: HashMap<u32, (u32, u32)> = HashMap::new();
    let mut pair = |i: u32, vertices: &mut Vec<Point3>| -> (u32, u32) {
        *copied.entry(i).or_insert_with(|| {
            let v = mesh.vertices[i as usize];
            vertices.push(v);
            vertices.push(v + down * table.signed_distance_m(&v));
            let top = (vertices.len() - 2) as u32;
            (top, top + 1)
        })
    };
    for tri in &mesh.triangles {
        for k in 0..3 {
            let (a, b, c) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
            if directed.contains(b, a) {
                continue; // an interior edge
            }
            let edge_height_m = (vertex_height(a) + vertex_height(b)) / 2.0;
            if vertex_height(c) <= edge_height_m || edge_height_m < ON_TABLE_M {
                continue;
            }
            let (pa, pb) = (mesh.vertices[a as usize], mesh.vertices[b as usize]);
            if observed_below(&pa, &pb, edge_height_m) {
                continue;
            }
            // The wall traverses the rim edge b → a, opposite to its triangle, so that the
            // completed surface stays consistently wound (outward normals).
            let ((a_top, a_foot), (b_top, b_foot)) =
                (pair(a, &mut vertices), pair(b, &mut vertices));
            triangles.push([b_top, a_top, a_foot]);
            triangles.push([b_top, a_foot, b_foot]);
        }
    }
    TriMesh {
        vertices,
        triangles,
    }
}

/// Every directed edge of a mesh's triangles, grouped by first vertex (compressed rows): a
/// lookup scans the few edges that leave one vertex.
struct DirectedEdges {
    /// Edges leaving vertex `v` are `to[start[v]..start[v + 1]]`.
    start: Vec<u32>,
    to: Vec<u32>,
}

impl DirectedEdges {
    fn new(mesh: &TriMesh) -> Self {
        let n = mesh.vertices.len();
        let mut start = vec![0u32; n + 1];
        for tri in &mesh.triangles {
            for &a in tri {
                start[a as usize + 1] += 1;
            }
        }
        for v in 0..n {
            start[v + 1] += start[v];
        }
        let mut next = start.clone();
        let mut to = vec![0u32; start[n] as usize];
        for tri in &mesh.triangles {
            for k in 0..3 {
                let a = tri[k] as usize;
                to[next[a] as usize] = tri[(k + 1) % 3];
                next[a] += 1;
            }
        }
        DirectedEdges { start, to }
    }

    /// True when some triangle has the edge a → b.
    fn contains(&self, a: u32, b: u32) -> bool {
        let a = a as usize;
        self.to[self.start[a] as usize..self.start[a + 1] as usize].contains(&b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vector3;

    /// A square tube 20 mm wide from z = 10 mm to 30 mm, outward wound, open at both ends,
    /// with a vertex every 2 mm around (as dense as a marching-cubes mesh).
    fn open_tube() -> TriMesh {
        let h = 0.01;
        let corners = [(-h, -h), (h, -h), (h, h), (-h, h)];
        let mut ring = Vec::new();
        for k in 0..4 {
            let (x0, y0) = corners[k];
            let (x1, y1) = corners[(k + 1) % 4];
            for s in 0..10 {
                let t = s as f64 / 10.0;
                ring.push((x0 + (x1 - x0) * t, y0 + (y1 - y0) * t));
            }
        }
        let n = ring.len() as u32;
        let mut vertices = Vec::new();
        for z in [0.01, 0.03] {
            for &(x, y) in &ring {
                vertices.push(Point3::new(x, y, z));
            }
        }
        let mut triangles = Vec::new();
        for k in 0..n {
            let (a, b) = (k, (k + 1) % n);
            triangles.push([a, b, b + n]);
            triangles.push([a, b + n, a + n]);
        }
        TriMesh {
            vertices,
            triangles,
        }
    }

    #[test]
    fn drops_walls_from_the_lower_rim_only() {
        let tube = open_tube();
        let walls = table_walls(&tube, &Plane::table_z0());
        // 40 lower rim edges, two wall triangles each; the upper rim is left open.
        assert_eq!(walls.triangles.len(), 80);
        let lowest = walls.vertices.iter().map(|v| v.z).fold(f64::MAX, f64::min);
        assert!(lowest.abs() < 1e-12);
        let highest = walls.vertices.iter().map(|v| v.z).fold(f64::MIN, f64::max);
        assert!(
            (highest - 0.01).abs() < 1e-12,
            "walls start at the lower rim"
        );
        // Walls face outward like the tube's sides.
        for t in 0..walls.triangles.len() {
            let [a, b, c] = walls.corners(t);
            let centre = (a.coords + b.coords + c.coords) / 3.0;
            let outward = Vector3::new(centre.x, centre.y, 0.0);
            assert!(walls.triangle_normal(t).dot(&outward) > 0.0, "triangle {t}");
        }
    }

    #[test]
    fn a_hole_in_a_side_gets_no_wall() {
        // The tube above a second, slightly narrower tube 8 mm lower (a tapered side with a
        // band unobserved between them): the upper tube's rim has observed mesh under it,
        // so only the bottom tube's rim is dropped.
        let mut tube = open_tube();
        let mut lower = open_tube();
        for v in &mut lower.vertices {
            *v = Point3::new(v.x * 0.9, v.y * 0.9, v.z - 0.008);
        }
        tube.append(&lower);
        let walls = table_walls(&tube, &Plane::table_z0());
        assert_eq!(walls.triangles.len(), 80);
        let highest = walls.vertices.iter().map(|v| v.z).fold(f64::MIN, f64::max);
        assert!(
            (highest - 0.002).abs() < 1e-12,
            "walls start at the lowest rim, got {highest}"
        );
    }
}
