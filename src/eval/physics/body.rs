//! The object as the rigid-body engine sees it: convex pieces for contact, and the true mass,
//! centre of mass and inertia tensor of the solid for dynamics.
//!
//! The contact geometry and the inertia come from different places on purpose. The pieces are
//! an approximation of the surface (a convex hull is never smaller than what it wraps), while
//! mass, centre of mass and inertia are integrated exactly over the closed solids of the
//! mesh with their parts' densities, as [`crate::sim::mass_properties`] does for the mass.
//!
//! Decomposition: a sim object is a union of closed solids. A solid whose convex hull is
//! within [`CONVEX_VOLUME_SLACK`] of its own volume (a straight handle, a hammer head, a
//! plate) is its hull, exactly. Any other (a hollow cup, a curved handle, a spoon's bowl) is
//! split by parry's V-HACD, and each part's hull is taken over the original triangles it
//! covers, not over voxels, so hull faces lie on the true surface.

use super::PhysicsError;
use crate::geometry::{Point3, TriMesh, Vector3};
type Matrix3 = nalgebra::Matrix3<f64>;
use crate::sim::SimObject;
use parry3d_f64::transformation::vhacd::{VHACDParameters, VHACD};
use std::collections::BTreeMap;
use std::path::Path;

/// A solid whose convex hull exceeds its volume by no more than this fraction is its hull.
pub const CONVEX_VOLUME_SLACK: f64 = 0.02;

/// Voxels along a non-convex solid's longest side for V-HACD.
const VHACD_RESOLUTION: u32 = 64;

/// Largest number of hulls V-HACD may split one solid into.
const VHACD_MAX_HULLS: u32 = 24;

/// A rigid object ready for the engine, world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidObject {
    /// Convex pieces (point sets whose hulls are the colliders), world frame, metres.
    pub pieces: Vec<Vec<Point3>>,
    /// Total mass, kg.
    pub mass_kg: f64,
    /// Centre of mass, world frame.
    pub centre_of_mass: Point3,
    /// Inertia tensor about the centre of mass, world axes, kg·m².
    pub inertia_kg_m2: Matrix3,
}

/// Mass, centre of mass and inertia about the centre of mass of a mesh of closed,
/// outward-wound components, each triangle carrying its component's density (signed
/// tetrahedra from the origin; exact for closed components of uniform density).
pub fn solid_inertia(
    mesh: &TriMesh,
    density_kg_m3: impl Fn(usize) -> f64,
) -> (f64, Point3, Matrix3) {
    let mut mass_kg = 0.0;
    let mut moment = Vector3::zeros();
    // ∫ρ x xᵀ dV over each tetrahedron (0, a, b, c): ρ·det/120·(Σ vvᵀ + s sᵀ).
    let mut second = Matrix3::zeros();
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let (a, b, c) = (a.coords, b.coords, c.coords);
        let rho = density_kg_m3(t);
        let det = a.dot(&b.cross(&c));
        let m = rho * det / 6.0;
        mass_kg += m;
        moment += (a + b + c) * (m / 4.0);
        let s = a + b + c;
        second += (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose())
            * (rho * det / 120.0);
    }
    if mass_kg.abs() <= 0.0 {
        return (0.0, Point3::origin(), Matrix3::zeros());
    }
    let com = moment / mass_kg;
    // Second moment about the centre of mass, then I = tr(C)·1 − C.
    let central = second - com * com.transpose() * mass_kg;
    let inertia = Matrix3::identity() * central.trace() - central;
    (mass_kg, Point3::from(com), inertia)
}

/// The closed components of a mesh (triangles that share vertex indices), as triangle lists.
fn components(mesh: &TriMesh) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..mesh.vertices.len()).collect();
    fn root(parent: &mut [usize], mut v: usize) -> usize {
        while parent[v] != v {
            parent[v] = parent[parent[v]];
            v = parent[v];
        }
        v
    }
    for tri in &mesh.triangles {
        let r0 = root(&mut parent, tri[0] as usize);
        for &v in &tri[1..] {
            let r = root(&mut parent, v as usize);
            if r != r0 {
                parent[r] = r0;
            }
        }
    }
    let mut by_root: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        by_root
            .entry(root(&mut parent, tri[0] as usize))
            .or_default()
            .push(t);
    }
    by_root.into_values().collect()
}

/// One component as its own compact mesh.
fn submesh(mesh: &TriMesh, triangles: &[usize]) -> (Vec<Point3>, Vec<[u32; 3]>) {
    let mut index: BTreeMap<u32, u32> = BTreeMap::new();
    let mut vertices = Vec::new();
    let mut tris = Vec::with_capacity(triangles.len());
    for &t in triangles {
        let mut out = [0u32; 3];
        for (k, &v) in mesh.triangles[t].iter().enumerate() {
            out[k] = *index.entry(v).or_insert_with(|| {
                vertices.push(mesh.vertices[v as usize]);
                (vertices.len() - 1) as u32
            });
        }
        tris.push(out);
    }
    (vertices, tris)
}

fn signed_volume(vertices: &[Point3], triangles: &[[u32; 3]]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize].coords);
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

/// Convex pieces of one closed solid (see the module header).
pub fn decompose_solid(vertices: &[Point3], triangles: &[[u32; 3]]) -> Vec<Vec<Point3>> {
    let volume = signed_volume(vertices, triangles);
    let (hull_vertices, hull_triangles) = parry3d_f64::transformation::convex_hull(vertices);
    let hull_volume = signed_volume(&hull_vertices, &hull_triangles);
    if volume > 0.0 && hull_volume <= volume * (1.0 + CONVEX_VOLUME_SLACK) {
        return vec![hull_vertices];
    }
    let params = VHACDParameters {
        resolution: VHACD_RESOLUTION,
        max_convex_hulls: VHACD_MAX_HULLS,
        ..VHACDParameters::default()
    };
    let vhacd = VHACD::decompose(&params, vertices, triangles, true);
    let hulls: Vec<Vec<Point3>> = vhacd
        .compute_exact_convex_hulls(vertices, triangles)
        .into_iter()
        .map(|(points, _)| points)
        .filter(|points| points.len() >= 4)
        .collect();
    if hulls.is_empty() {
        // Too thin for the voxel grid: its hull is the honest fallback.
        vec![hull_vertices]
    } else {
        hulls
    }
}

impl RigidObject {
    /// Decomposes a sim object (world frame) and integrates its true mass properties.
    pub fn from_sim(object: &SimObject) -> Result<Self, PhysicsError> {
        if object.triangle_part.len() != object.mesh.triangles.len() {
            return Err(PhysicsError::BadObject(format!(
                "{} part labels for {} triangles",
                object.triangle_part.len(),
                object.mesh.triangles.len()
            )));
        }
        let density = |t: usize| {
            object
                .parts
                .get(object.triangle_part[t] as usize)
                .map_or(f64::NAN, |p| p.density_kg_m3)
        };
        let (mass_kg, centre_of_mass, inertia_kg_m2) = solid_inertia(&object.mesh, density);
        let mut pieces = Vec::new();
        for triangles in components(&object.mesh) {
            let (vertices, tris) = submesh(&object.mesh, &triangles);
            pieces.extend(decompose_solid(&vertices, &tris));
        }
        RigidObject {
            pieces,
            mass_kg,
            centre_of_mass,
            inertia_kg_m2,
        }
        .validated()
    }

    /// An object from convex hulls in a Wavefront OBJ (one `o`/`g` group per hull, as V-HACD
    /// tools write them; `v` lines only are read), with mass properties given by the caller
    /// (a scan's hulls overlap, so they cannot give the mass).
    pub fn from_obj_hulls(
        path: &Path,
        mass_kg: f64,
        centre_of_mass: Point3,
        inertia_kg_m2: Matrix3,
    ) -> Result<Self, PhysicsError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| PhysicsError::BadObject(format!("{}: {e}", path.display())))?;
        let mut pieces: Vec<Vec<Point3>> = Vec::new();
        let mut current: Vec<Point3> = Vec::new();
        for (line_no, line) in text.lines().enumerate() {
            let mut words = line.split_whitespace();
            match words.next() {
                Some("o") | Some("g") if !current.is_empty() => {
                    pieces.push(std::mem::take(&mut current));
                }
                Some("v") => {
                    let xyz: Vec<f64> = words.take(3).filter_map(|w| w.parse().ok()).collect();
                    match xyz[..] {
                        [x, y, z] if x.is_finite() && y.is_finite() && z.is_finite() => {
                            current.push(Point3::new(x, y, z))
                        }
                        _ => {
                            return Err(PhysicsError::BadObject(format!(
                                "{} line {}: a vertex needs three finite numbers",
                                path.display(),
                                line_no + 1
                            )))
                        }
                    }
                }
                _ => {}
            }
        }
        if !current.is_empty() {
            pieces.push(current);
        }
        RigidObject {
            pieces,
            mass_kg,
            centre_of_mass,
            inertia_kg_m2,
        }
        .validated()
    }

    fn validated(self) -> Result<Self, PhysicsError> {
        if self.pieces.is_empty() {
            return Err(PhysicsError::BadObject("no convex piece".into()));
        }
        if !(self.mass_kg.is_finite() && self.mass_kg > 0.0) {
            return Err(PhysicsError::BadObject(format!(
                "object mass {} kg (is the mesh closed and outward-wound, every part known?)",
                self.mass_kg
            )));
        }
        let finite = self.centre_of_mass.coords.iter().all(|v| v.is_finite())
            && self.inertia_kg_m2.iter().all(|v| v.is_finite());
        let eigen = self.inertia_kg_m2.symmetric_eigenvalues();
        if !finite || eigen.iter().any(|&e| e <= 0.0) {
            return Err(PhysicsError::BadObject(format!(
                "inertia tensor is not positive definite (principal moments {:?} kg·m²)",
                eigen.as_slice()
            )));
        }
        Ok(self)
    }
}
