//! Indexed triangle meshes: the ground truth of synthetic objects, the output of marching
//! cubes, and the shape the planner closes its fingers on. Ray casts and distance queries go
//! through parry (`to_parry`), which builds a BVH once per mesh.

use super::{Isometry3, Point3, Vector3};
use rand::Rng;
use std::collections::HashMap;

/// Why a mesh was rejected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MeshError {
    /// A triangle refers to a vertex that does not exist.
    #[error("triangle {triangle} refers to vertex {index}, but the mesh has {vertices} vertices")]
    IndexOutOfRange {
        /// Triangle number.
        triangle: usize,
        /// The bad index.
        index: u32,
        /// Number of vertices.
        vertices: usize,
    },
    /// The mesh has no triangles.
    #[error("mesh has no triangles")]
    Empty,
    /// A vertex is NaN or infinite.
    #[error("vertex {0} is not finite")]
    NotFinite(usize),
}

/// An indexed triangle mesh with counter-clockwise (outward-facing) winding.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<Point3>,
    /// Vertex indices of each triangle, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Builds a mesh, checking indices and finiteness.
    pub fn new(vertices: Vec<Point3>, triangles: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        if triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        if let Some(i) = vertices
            .iter()
            .position(|v| !v.coords.iter().all(|c| c.is_finite()))
        {
            return Err(MeshError::NotFinite(i));
        }
        for (t, tri) in triangles.iter().enumerate() {
            for &index in tri {
                if index as usize >= vertices.len() {
                    return Err(MeshError::IndexOutOfRange {
                        triangle: t,
                        index,
                        vertices: vertices.len(),
                    });
                }
            }
        }
        Ok(TriMesh {
            vertices,
            triangles,
        })
    }

    /// The three corners of triangle `t`.
    pub fn corners(&self, t: usize) -> [Point3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Area of triangle `t`, m².
    pub fn triangle_area_m2(&self, t: usize) -> f64 {
        let [a, b, c] = self.corners(t);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    /// Outward unit normal of triangle `t` (zero for a degenerate triangle).
    pub fn triangle_normal(&self, t: usize) -> Vector3 {
        let [a, b, c] = self.corners(t);
        (b - a)
            .cross(&(c - a))
            .try_normalize(1e-30)
            .unwrap_or_default()
    }

    /// Total surface area, m².
    pub fn area_m2(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| self.triangle_area_m2(t))
            .sum()
    }

    /// Signed enclosed volume (m³) by the divergence theorem; positive for a closed mesh
    /// with outward winding. Meaningless for an open mesh.
    pub fn signed_volume_m3(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
            })
            .sum()
    }

    /// True when every edge is shared by exactly two triangles with opposite orientation:
    /// a closed, consistently oriented, manifold surface with no cracks.
    pub fn is_closed(&self) -> bool {
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        for tri in &self.triangles {
            for k in 0..3 {
                *directed.entry((tri[k], tri[(k + 1) % 3])).or_default() += 1;
            }
        }
        directed
            .iter()
            .all(|(&(a, b), &count)| count == 1 && directed.get(&(b, a)) == Some(&1))
    }

    /// Axis-aligned bounds `(min, max)`; `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<(Point3, Point3)> {
        let first = *self.vertices.first()?;
        Some(
            self.vertices
                .iter()
                .fold((first, first), |(lo, hi), v| (lo.inf(v), hi.sup(v))),
        )
    }

    /// The mesh with every vertex mapped by `to_from_mesh`.
    pub fn transformed(&self, to_from_mesh: &Isometry3) -> TriMesh {
        TriMesh {
            vertices: self.vertices.iter().map(|v| to_from_mesh * v).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// The mesh uniformly scaled about the origin.
    pub fn scaled(&self, factor: f64) -> TriMesh {
        TriMesh {
            vertices: self.vertices.iter().map(|v| v * factor).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// Appends another mesh, returning the index of its first triangle in `self`.
    pub fn append(&mut self, other: &TriMesh) -> usize {
        let offset = self.vertices.len() as u32;
        let first_triangle = self.triangles.len();
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]),
        );
        first_triangle
    }

    /// `count` points drawn uniformly over the surface area, each with the triangle it lies
    /// on. Deterministic for a given `rng` state.
    pub fn sample_uniform<R: Rng>(&self, count: usize, rng: &mut R) -> Vec<(Point3, usize)> {
        let mut cumulative = Vec::with_capacity(self.triangles.len());
        let mut total = 0.0;
        for t in 0..self.triangles.len() {
            total += self.triangle_area_m2(t);
            cumulative.push(total);
        }
        if total <= 0.0 {
            return Vec::new();
        }
        (0..count)
            .map(|_| {
                let target = rng.random::<f64>() * total;
                let t = cumulative
                    .partition_point(|&c| c < target)
                    .min(self.triangles.len() - 1);
                let [a, b, c] = self.corners(t);
                let (mut r1, mut r2) = (rng.random::<f64>(), rng.random::<f64>());
                if r1 + r2 > 1.0 {
                    r1 = 1.0 - r1;
                    r2 = 1.0 - r2;
                }
                (a + (b - a) * r1 + (c - a) * r2, t)
            })
            .collect()
    }

    /// The parry mesh (with its BVH) for ray casts, distance and collision queries.
    /// Fails on an empty mesh.
    pub fn to_parry(&self) -> Result<parry3d_f64::shape::TriMesh, MeshError> {
        if self.triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        parry3d_f64::shape::TriMesh::new(self.vertices.clone(), self.triangles.clone())
            .map_err(|_| MeshError::Empty)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_tetrahedron() -> TriMesh {
        let v = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
        ];
        TriMesh::new(v, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).unwrap()
    }

    #[test]
    fn tetrahedron_is_closed_with_known_volume() {
        let mesh = unit_tetrahedron();
        assert!(mesh.is_closed());
        assert!((mesh.signed_volume_m3() - 1.0 / 6.0).abs() < 1e-12);
        let mut open = mesh.clone();
        open.triangles.pop();
        assert!(!open.is_closed());
    }

    #[test]
    fn rejects_bad_indices() {
        let err = TriMesh::new(vec![Point3::origin()], vec![[0, 1, 2]]).unwrap_err();
        assert!(matches!(err, MeshError::IndexOutOfRange { .. }));
    }
}
