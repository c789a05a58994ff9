//! The synthetic world every test and the evaluation stand on (issue 2, "Synthetic
//! scenes"): procedural instances of the paper's six classes (sec. IV-A b, Fig. 1 and
//! 2(a)) with part labels, densities and ground-truth keypoints; the ground truth of where
//! each task wants the hand (sec. III-C, the expert's region); and ray-cast RGB-D views
//! from the paper's four predefined wrist-camera poses (sec. III-D) with the D415 noise
//! model of sec. IV-A (eq. 7–9).
//!
//! Departures from the paper: the objects are procedural (the paper used real ones), so
//! each class has parametric instances that vary in size, proportions and handle shape as
//! in Fig. 1 and 2(a); instance 0 trains the shipped models, 1–3 are unseen, and 4–99 are
//! further unseen blends of 1–3. Each object is a union of closed solids in its own frame:
//! resting on z = 0, its bounding box centred on x = y = 0; tools lie along x with the
//! handle toward −x. Where each keypoint sits is written in the headers of `cup.rs` and
//! `tools.rs`. Walls are at least 4 mm thick (a real spoon's 1–2 mm would not survive 2 mm
//! voxels), which makes the steel spoons heavier (90–180 g) than real ones.
//!
//! [`ycb`] turns real scanned objects (the YCB scans) into the same [`SimObject`], so every
//! renderer, judge and evaluation above also runs on real shapes.

mod cup;
mod render;
mod scene;
mod shapes;
mod tools;
pub mod ycb;

pub use render::{camera_poses, camera_poses_at, render_frame, RenderConfig, VIEW_DISTANCE_M};
pub use scene::{render_object_scene, render_scene, Scene, SceneSpec};

use crate::geometry::{Isometry3, MeshError, Point3, TriMesh, Vector3};
use std::collections::BTreeMap;

/// The paper's six object classes.
pub const CLASSES: [&str; 6] = ["cup", "hammer", "screwdriver", "brush", "dustpan", "spoon"];

/// The instance whose exemplars train the shipped task models; evaluation uses 1, 2, 3.
pub const TRAINING_INSTANCE: u32 = 0;

/// Instances 0..INSTANCES of every class are hand-tabled (0 trains, 1–3 evaluate).
pub const INSTANCES: u32 = 4;

/// Instances INSTANCES..MAX_INSTANCES are further unseen ones, each a blend of two of the
/// evaluation instances 1–3 (every dimension interpolated with one weight in [0.2, 0.8],
/// materials taken from the nearer of the two), chosen deterministically from the class
/// and the instance number.
pub const MAX_INSTANCES: u32 = 100;

/// Gives a parameter struct `blend(a, b, w)`: the listed fields interpolated, the `keep`
/// fields (materials) copied from `a`.
macro_rules! blendable {
    ($t:ident { $($f:ident),* $(,)? } keep { $($k:ident),* $(,)? }) => {
        impl $t {
            pub(super) fn blend(a: &Self, b: &Self, w: f64) -> Self {
                Self { $($f: a.$f + (b.$f - a.$f) * w,)* $($k: a.$k,)* }
            }
        }
    };
}
pub(crate) use blendable;

/// Parameters of `instance` from a class's table: the row itself for tabled instances,
/// beyond them a blend of two evaluation rows (see [`MAX_INSTANCES`]).
fn pick<T: Clone>(table: &[T], class: &str, instance: u32, blend: impl Fn(&T, &T, f64) -> T) -> T {
    if let Some(row) = table.get(instance as usize) {
        return row.clone();
    }
    use rand::{Rng, SeedableRng};
    let salt = class.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(salt ^ u64::from(instance));
    let first = rng.random_range(1..table.len());
    let second = 1 + (first - 1 + rng.random_range(1..table.len() - 1)) % (table.len() - 1);
    let w: f64 = rng.random_range(0.2..0.8);
    // materials come from the row the blend is nearer to
    let (a, b, w) = if w <= 0.5 {
        (first, second, w)
    } else {
        (second, first, 1.0 - w)
    };
    blend(&table[a], &table[b], w)
}

/// Why a synthetic object or scene could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The class is not one of [`CLASSES`].
    #[error("unknown object class {0:?} (known: cup, hammer, screwdriver, brush, dustpan, spoon)")]
    UnknownClass(String),
    /// The class has no such instance.
    #[error("class {class:?} has no instance {instance} (instances 0..{MAX_INSTANCES})")]
    UnknownInstance {
        /// The class.
        class: String,
        /// The instance asked for.
        instance: u32,
    },
    /// A scene parameter is out of range.
    #[error("bad scene parameter: {0}")]
    BadParameter(String),
    /// The object's mesh is unusable for ray casting.
    #[error("object mesh: {0}")]
    Mesh(#[from] MeshError),
    /// The render configuration is invalid.
    #[error("render configuration: {0}")]
    Camera(#[from] crate::camera::CameraError),
}

pub use crate::geometry::Part;

/// Mass and centre of mass of a solid object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// Total mass, kg.
    pub mass_kg: f64,
    /// Centre of mass, in the object's current frame.
    pub centre_of_mass: Point3,
}

/// A procedural object: its surface, part labels, densities and true keypoints, in the
/// frame stated by the function that returns it.
#[derive(Debug, Clone, PartialEq)]
pub struct SimObject {
    /// Class name, one of [`CLASSES`].
    pub class: String,
    /// Instance number.
    pub instance: u32,
    /// Union of closed, outward-wound solids (vertices are not shared between solids).
    pub mesh: TriMesh,
    /// Index into `parts` of each triangle.
    pub triangle_part: Vec<u16>,
    /// The object's parts.
    pub parts: Vec<Part>,
    /// Ground-truth semantic keypoints (names as in INTERFACES.md).
    pub keypoints: BTreeMap<String, Point3>,
}

impl SimObject {
    /// The part label of a triangle. Panics if `triangle` is not a triangle of the mesh.
    pub fn part_name(&self, triangle: usize) -> &str {
        &self.parts[self.triangle_part[triangle] as usize].name
    }

    /// The part label of every triangle, as the capture's ground truth stores it.
    pub fn triangle_part_names(&self) -> Vec<String> {
        (0..self.triangle_part.len())
            .map(|t| self.part_name(t).to_string())
            .collect()
    }

    /// A copy scaled by `scale` about the object origin, then moved by `world_from_object`.
    pub fn placed(&self, world_from_object: &Isometry3, scale: f64) -> SimObject {
        let map = |p: &Point3| world_from_object * Point3::from(p.coords * scale);
        SimObject {
            class: self.class.clone(),
            instance: self.instance,
            mesh: TriMesh {
                vertices: self.mesh.vertices.iter().map(map).collect(),
                triangles: self.mesh.triangles.clone(),
            },
            triangle_part: self.triangle_part.clone(),
            parts: self.parts.clone(),
            keypoints: self
                .keypoints
                .iter()
                .map(|(n, p)| (n.clone(), map(p)))
                .collect(),
        }
    }

    /// Mass and centre of mass from the closed solids and their parts' densities.
    pub fn mass_properties(&self) -> MassProperties {
        mass_properties(&self.mesh, |t| {
            self.parts[self.triangle_part[t] as usize].density_kg_m3
        })
    }
}

/// Mass properties of a mesh whose closed components each have one density, given per
/// triangle (divergence theorem: each triangle spans a signed tetrahedron with the origin).
/// Exact for closed components of uniform density, whatever the origin; a component whose
/// triangles carry different densities gets a blend (none of the sim objects has one).
/// Where solids overlap, the overlap counts twice.
pub fn mass_properties(mesh: &TriMesh, density_kg_m3: impl Fn(usize) -> f64) -> MassProperties {
    let mut mass_kg = 0.0;
    let mut moment = Vector3::zeros();
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let m = density_kg_m3(t) * a.coords.dot(&b.coords.cross(&c.coords)) / 6.0;
        mass_kg += m;
        moment += (a.coords + b.coords + c.coords) * (m / 4.0);
    }
    let centre_of_mass = if mass_kg.abs() > 0.0 {
        Point3::from(moment / mass_kg)
    } else {
        Point3::origin()
    };
    MassProperties {
        mass_kg,
        centre_of_mass,
    }
}

/// What a class builder returns before it is put in the object frame.
struct Built {
    assembly: shapes::Assembly,
    parts: Vec<Part>,
    keypoints: BTreeMap<String, Point3>,
}

/// Builds instance `instance` of `class` in its object frame: resting on z = 0, bounding
/// box centred on x = y = 0.
pub fn make_instance(class: &str, instance: u32) -> Result<SimObject, SimError> {
    if !CLASSES.contains(&class) {
        return Err(SimError::UnknownClass(class.to_string()));
    }
    if instance >= MAX_INSTANCES {
        return Err(SimError::UnknownInstance {
            class: class.to_string(),
            instance,
        });
    }
    let built = match class {
        "cup" => cup::build(instance),
        "hammer" => tools::hammer(instance),
        "screwdriver" => tools::screwdriver(instance),
        "brush" => tools::brush(instance),
        "dustpan" => tools::dustpan(instance),
        _ => tools::spoon(instance),
    };
    let mesh = built.assembly.mesh;
    let (lo, hi) = mesh.bounds().ok_or(MeshError::Empty)?;
    let shift = Vector3::new(-0.5 * (lo.x + hi.x), -0.5 * (lo.y + hi.y), -lo.z);
    let mesh = TriMesh::new(
        mesh.vertices.iter().map(|v| v + shift).collect(),
        mesh.triangles,
    )?;
    Ok(SimObject {
        class: class.to_string(),
        instance,
        mesh,
        triangle_part: built.assembly.labels,
        parts: built.parts,
        keypoints: built
            .keypoints
            .into_iter()
            .map(|(n, p)| (n, p + shift))
            .collect(),
    })
}

/// Which parts a task wants the contacts on, and which the hand must leave clear.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskRegion {
    /// Parts the fingers should touch.
    pub grasp_parts: Vec<String>,
    /// Parts no finger may touch (the receiver's handle, the working end, the rim).
    pub keep_clear_parts: Vec<String>,
}

/// The ground truth of "where the task wants it": handover leaves the handle free for the
/// receiver; tool use grasps the handle and leaves the working end free; pour (cup) grasps
/// the handle and leaves the rim and inside free. `None` for an unknown (class, task).
/// Parts in neither list (a screwdriver's tip at handover) are neutral.
pub fn task_region(class: &str, task: &str) -> Option<TaskRegion> {
    let (grasp, clear): (&[&str], &[&str]) = match (class, task) {
        ("cup", "handover") => (&["body", "rim", "inside"], &["handle"]),
        ("cup", "pour") => (&["handle"], &["rim", "inside"]),
        ("screwdriver", "handover") => (&["shaft"], &["handle"]),
        ("screwdriver", "tool_use") => (&["handle"], &["shaft", "tip"]),
        ("hammer" | "brush", "handover") => (&["head"], &["handle"]),
        ("hammer" | "brush", "tool_use") => (&["handle"], &["head"]),
        ("dustpan", "handover") => (&["pan"], &["handle"]),
        ("dustpan", "tool_use") => (&["handle"], &["pan"]),
        ("spoon", "handover") => (&["bowl"], &["handle"]),
        ("spoon", "tool_use") => (&["handle"], &["bowl"]),
        _ => return None,
    };
    let owned = |list: &[&str]| list.iter().map(|s| s.to_string()).collect();
    Some(TaskRegion {
        grasp_parts: owned(grasp),
        keep_clear_parts: owned(clear),
    })
}
