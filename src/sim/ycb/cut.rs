//! Splitting a closed scan into closed solids at material boundaries, and finding the pose
//! in which a scan rests on the table.
//!
//! A scan is one closed surface, but a hammer is a steel head on a wooden handle. The mass
//! properties of `sim` (divergence theorem, one density per closed solid) are exact only
//! for closed solids of one material each, so the surface is cut by a plane at each
//! material boundary and each side is closed with a cap in that plane: the cut loop
//! triangulated by ear clipping, a true cross-section. Caps lie inside the object, where no
//! camera ray and no finger reaches them first.

use crate::geometry::{Point3, TriMesh, Vector3};
use std::collections::HashMap;

/// Where a cut could not be made, in words for the data file's author.
pub(super) type CutError = String;

/// Vertices closer to the plane than this count as on its positive side, so every vertex
/// has one side and the cut loops stay manifold.
const ON_PLANE_M: f64 = 1e-9;

/// The two closed halves of `mesh` cut by the plane through `point` with unit `normal`:
/// `(below, above)`, below being the side `normal` points away from. Each half has its own
/// vertices, and its caps come after its scan triangles.
pub(super) struct Halves {
    /// The side against the normal, then the side along it.
    pub meshes: [TriMesh; 2],
}

/// Cuts a closed, consistently wound mesh in two; errors if a side is empty or a cut loop
/// does not close or cannot be fanned.
pub(super) fn cut(mesh: &TriMesh, point: &Point3, normal: &Vector3) -> Result<Halves, CutError> {
    let side: Vec<f64> = mesh
        .vertices
        .iter()
        .map(|v| {
            let d = (v - point).dot(normal);
            if d.abs() < ON_PLANE_M {
                ON_PLANE_M
            } else {
                d
            }
        })
        .collect();
    // Both halves index into one shared vertex list first; they are separated at the end.
    let mut vertices = mesh.vertices.clone();
    let mut crossing: HashMap<(u32, u32), u32> = HashMap::new();
    let mut on_edge = |a: u32, b: u32, vertices: &mut Vec<Point3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *crossing.entry(key).or_insert_with(|| {
            let (pa, pb) = (vertices[key.0 as usize], vertices[key.1 as usize]);
            let (da, db) = (side[key.0 as usize], side[key.1 as usize]);
            let t = da / (da - db);
            vertices.push(pa + (pb - pa) * t);
            (vertices.len() - 1) as u32
        })
    };
    let mut halves: [Vec<[u32; 3]>; 2] = [Vec::new(), Vec::new()];
    // Boundary edges of each half, as that half's triangles traverse them.
    let mut boundary: [Vec<(u32, u32)>; 2] = [Vec::new(), Vec::new()];
    for tri in &mesh.triangles {
        let above = tri.map(|v| side[v as usize] > 0.0);
        let count = above.iter().filter(|&&a| a).count();
        if count == 0 || count == 3 {
            halves[usize::from(count == 3)].push(*tri);
            continue;
        }
        // Rotate so the lone vertex comes first; the cyclic order (the winding) is kept.
        let lone_above = count == 1;
        let k = (0..3)
            .find(|&k| above[k] == lone_above)
            .ok_or("a split triangle has no lone vertex")?;
        let (a, b, c) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
        let ab = on_edge(a, b, &mut vertices);
        let ac = on_edge(a, c, &mut vertices);
        let (lone, pair) = (usize::from(lone_above), usize::from(!lone_above));
        halves[lone].push([a, ab, ac]);
        boundary[lone].push((ab, ac));
        halves[pair].push([ab, b, c]);
        halves[pair].push([ab, c, ac]);
        boundary[pair].push((ac, ab));
    }
    let mut meshes: Vec<TriMesh> = Vec::with_capacity(2);
    for h in 0..2 {
        if halves[h].is_empty() {
            return Err(format!(
                "the cut leaves nothing on its {} side",
                if h == 0 { "lower" } else { "upper" }
            ));
        }
        // The cap traverses each boundary edge the other way round.
        let outward = if h == 0 { *normal } else { -*normal };
        let caps = close_loops(&boundary[h], &vertices, &outward)?;
        halves[h].extend(caps);
        meshes.push(compact(&vertices, &halves[h]));
    }
    let above = meshes.pop().ok_or("no upper half")?;
    let below = meshes.pop().ok_or("no lower half")?;
    Ok(Halves {
        meshes: [below, above],
    })
}

/// Closes the loops formed by `edges` (reversed), each triangulated by ear clipping.
fn close_loops(
    edges: &[(u32, u32)],
    vertices: &[Point3],
    outward: &Vector3,
) -> Result<Vec<[u32; 3]>, CutError> {
    let mut next: HashMap<u32, u32> = HashMap::new();
    for &(a, b) in edges {
        // reversed: the cap walks b → a
        if next.insert(b, a).is_some() {
            return Err("the cut passes through a vertex where the surface is not manifold".into());
        }
    }
    let mut caps = Vec::new();
    let mut seen: HashMap<u32, ()> = HashMap::new();
    for &(start, _) in edges {
        if seen.contains_key(&start) {
            continue;
        }
        let mut ring = vec![start];
        seen.insert(start, ());
        let mut at = start;
        loop {
            at = *next
                .get(&at)
                .ok_or("a cut loop does not close: is the scan watertight?")?;
            if at == start {
                break;
            }
            if seen.insert(at, ()).is_some() || ring.len() > edges.len() {
                return Err("cut loops cross each other".into());
            }
            ring.push(at);
        }
        caps.extend(ear_clip(&ring, vertices, outward)?);
    }
    Ok(caps)
}

/// Triangulates a planar loop (ring order seen from `outward` counter-clockwise) by ear
/// clipping: an ear is a convex corner whose triangle holds no other loop vertex.
fn ear_clip(
    ring: &[u32],
    vertices: &[Point3],
    outward: &Vector3,
) -> Result<Vec<[u32; 3]>, CutError> {
    let u = outward.cross(&Vector3::x());
    let u = if u.norm() > 0.1 {
        u
    } else {
        outward.cross(&Vector3::y())
    }
    .normalize();
    let v = outward.cross(&u);
    let flat: HashMap<u32, (f64, f64)> = ring
        .iter()
        .map(|&i| {
            let p = vertices[i as usize].coords;
            (i, (p.dot(&u), p.dot(&v)))
        })
        .collect();
    let at = |i: u32| flat[&i];
    let cross = |a: (f64, f64), b: (f64, f64), c: (f64, f64)| {
        (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)
    };
    let mut left: Vec<u32> = ring.to_vec();
    let mut triangles = Vec::with_capacity(ring.len().saturating_sub(2));
    while left.len() > 3 {
        let n = left.len();
        let ear = (0..n).find(|&k| {
            let (a, b, c) = (left[(k + n - 1) % n], left[k], left[(k + 1) % n]);
            let (pa, pb, pc) = (at(a), at(b), at(c));
            if cross(pa, pb, pc) <= 0.0 {
                return false;
            }
            left.iter().all(|&o| {
                if o == a || o == b || o == c {
                    return true;
                }
                let p = at(o);
                // strictly inside the triangle: not an ear
                !(cross(pa, pb, p) > 0.0 && cross(pb, pc, p) > 0.0 && cross(pc, pa, p) > 0.0)
            })
        });
        let Some(k) = ear else {
            return Err(format!(
                "a cut loop of {} edges has no ear left to clip (it crosses itself); move the cut",
                ring.len()
            ));
        };
        triangles.push([left[(k + n - 1) % n], left[k], left[(k + 1) % n]]);
        left.remove(k);
    }
    if left.len() == 3 {
        triangles.push([left[0], left[1], left[2]]);
    }
    Ok(triangles)
}

/// The connected components of a mesh (triangles sharing vertices), each with its own
/// vertices, in order of their first triangle.
pub(super) fn components(mesh: &TriMesh) -> Vec<TriMesh> {
    let mut parent: Vec<u32> = (0..mesh.vertices.len() as u32).collect();
    fn root(parent: &mut [u32], mut v: u32) -> u32 {
        while parent[v as usize] != v {
            let up = parent[parent[v as usize] as usize];
            parent[v as usize] = up;
            v = up;
        }
        v
    }
    for t in &mesh.triangles {
        for k in 1..3 {
            let (a, b) = (root(&mut parent, t[0]), root(&mut parent, t[k]));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
    }
    let mut groups: Vec<(u32, Vec<[u32; 3]>)> = Vec::new();
    let mut slot: HashMap<u32, usize> = HashMap::new();
    for t in &mesh.triangles {
        let r = root(&mut parent, t[0]);
        let i = *slot.entry(r).or_insert_with(|| {
            groups.push((r, Vec::new()));
            groups.len() - 1
        });
        groups[i].1.push(*t);
    }
    groups
        .iter()
        .map(|(_, tris)| compact(&mesh.vertices, tris))
        .collect()
}

/// The triangles with only the vertices they use, renumbered.
fn compact(vertices: &[Point3], triangles: &[[u32; 3]]) -> TriMesh {
    let mut map: HashMap<u32, u32> = HashMap::new();
    let mut kept = Vec::new();
    let triangles = triangles
        .iter()
        .map(|t| {
            t.map(|v| {
                *map.entry(v).or_insert_with(|| {
                    kept.push(vertices[v as usize]);
                    (kept.len() - 1) as u32
                })
            })
        })
        .collect();
    TriMesh {
        vertices: kept,
        triangles,
    }
}

/// The small tilt (rotation about x, then y, within ±15°) that brings the object to rest on
/// a horizontal table: the nearest local minimum, from the scan's own pose, of the height of
/// the centre of mass above the object's lowest point — a rigid body on a plane is in
/// stable equilibrium exactly there. Returns (roll, pitch) in radians.
pub(super) fn resting_tilt(vertices: &[Point3], centre_of_mass: &Point3) -> (f64, f64) {
    let height = |roll: f64, pitch: f64| {
        let r = nalgebra::Rotation3::from_euler_angles(roll, pitch, 0.0);
        let up = r.inverse() * Vector3::z();
        let lowest = vertices
            .iter()
            .map(|v| v.coords.dot(&up))
            .fold(f64::INFINITY, f64::min);
        centre_of_mass.coords.dot(&up) - lowest
    };
    let limit = 15f64.to_radians();
    let (mut roll, mut pitch) = (0.0, 0.0);
    let mut best = height(roll, pitch);
    let mut step = 1f64.to_radians();
    while step > 0.01f64.to_radians() {
        let mut moved = false;
        for (dr, dp) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            let (r, p) = (roll + dr * step, pitch + dp * step);
            if r.abs() > limit || p.abs() > limit {
                continue;
            }
            let h = height(r, p);
            if h < best - 1e-12 {
                (roll, pitch, best, moved) = (r, p, h, true);
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    (roll, pitch)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed, outward-wound box [0, lx] × [0, ly] × [0, lz] with subdivided faces.
    fn cuboid(lx: f64, ly: f64, lz: f64) -> TriMesh {
        let v: Vec<Point3> = (0..8)
            .map(|i| {
                Point3::new(
                    lx * (i & 1) as f64,
                    ly * ((i >> 1) & 1) as f64,
                    lz * ((i >> 2) & 1) as f64,
                )
            })
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let t = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        TriMesh::new(v, t).unwrap()
    }

    #[test]
    fn a_cut_box_gives_two_closed_boxes_with_the_right_volumes() {
        let mesh = cuboid(0.3, 0.1, 0.05);
        let halves = cut(&mesh, &Point3::new(0.1, 0.0, 0.0), &Vector3::x()).unwrap();
        let [below, above] = &halves.meshes;
        assert!(below.is_closed() && above.is_closed());
        assert!((below.signed_volume_m3() - 0.1 * 0.1 * 0.05).abs() < 1e-12);
        assert!((above.signed_volume_m3() - 0.2 * 0.1 * 0.05).abs() < 1e-12);
    }

    #[test]
    fn a_cut_u_shape_falls_into_three_components() {
        // A U of three boxes cut across both arms: the base and two arm ends.
        let mut u = cuboid(0.1, 0.03, 0.02);
        let arm = |dx: f64| {
            let b = cuboid(0.02, 0.03, 0.08);
            TriMesh {
                vertices: b
                    .vertices
                    .iter()
                    .map(|v| v + Vector3::new(dx, 0.0, 0.02))
                    .collect(),
                triangles: b.triangles,
            }
        };
        u.append(&arm(0.0));
        u.append(&arm(0.08));
        let halves = cut(&u, &Point3::new(0.0, 0.0, 0.06), &Vector3::z()).unwrap();
        let [below, above] = &halves.meshes;
        assert_eq!(
            components(below).len(),
            3,
            "base and the two arm stumps are separate solids here"
        );
        let tops = components(above);
        assert_eq!(tops.len(), 2);
        for top in &tops {
            assert!(top.is_closed());
            assert!((top.signed_volume_m3() - 0.02 * 0.03 * 0.04).abs() < 1e-12);
        }
    }

    #[test]
    fn a_cut_through_nothing_is_an_error() {
        let mesh = cuboid(0.3, 0.1, 0.05);
        assert!(cut(&mesh, &Point3::new(0.5, 0.0, 0.0), &Vector3::x()).is_err());
    }

    #[test]
    fn a_tilted_box_comes_to_rest_flat() {
        let mesh = cuboid(0.2, 0.1, 0.02);
        let r = nalgebra::Rotation3::from_euler_angles(0.08, -0.05, 0.0);
        let tilted: Vec<Point3> = mesh.vertices.iter().map(|v| r * v).collect();
        let com = r * Point3::new(0.1, 0.05, 0.01);
        let (roll, pitch) = resting_tilt(&tilted, &com);
        let back = nalgebra::Rotation3::from_euler_angles(roll, pitch, 0.0) * r;
        // the box's own z axis is vertical again
        let z = back * Vector3::z();
        assert!(z.z > (0.2f64.to_radians()).cos(), "z axis {z:?}");
    }
}
