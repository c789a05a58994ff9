//! What the planner indexes once per recovered surface: a kd-tree of the surface points and
//! the table-completed mesh with its BVHs (`support`). On a fused cup (24 k triangles,
//! 7 k surface points) building them costs about as much as closing all 135 candidates, and
//! it depends only on the surface and the table, not on the task, the model or the seed. A
//! session that plans several tasks on one perception, or an evaluation that plans every
//! model on one capture, builds it once.

use super::support::ClosingMesh;
use super::GraspError;
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{Plane, Surface, TriMesh};

/// A surface's planning indexes and the table they were built against.
pub struct PlanningScene {
    /// Nearest surface points of a contact (task score, uncertainty, normals).
    pub(crate) index: PointIndex,
    /// What the fingers close on and the hand must not overlap.
    pub(crate) mesh: ClosingMesh,
    /// The support plane the mesh was completed down to.
    pub(crate) table: Plane,
    /// How many surface points the index was built over: a check that the scene and the
    /// surface handed to the planner belong together.
    surface_points: usize,
    /// Rough bytes held, for memory accounting.
    memory_bytes: usize,
}

impl PlanningScene {
    /// Validates `surface` and builds its indexes; `mesh` is the extraction's mesh the
    /// fingers close on. The kd-tree, the walls and the observed mesh's BVH are independent
    /// and built side by side.
    pub fn new(surface: &Surface, mesh: &TriMesh, table: &Plane) -> Result<Self, GraspError> {
        surface.validate()?;
        let (index, closing) = rayon::join(
            || PointIndex::new(&surface.points),
            || ClosingMesh::new(mesh, table),
        );
        let closing = closing?;
        // Vertices, triangles and ~2 BVH nodes per triangle (64 B each), and the kd-tree.
        let triangles = closing
            .parts()
            .map(|(m, _)| m.indices().len())
            .sum::<usize>();
        let vertices = closing
            .parts()
            .map(|(m, _)| m.vertices().len())
            .sum::<usize>();
        let memory_bytes = vertices * 24 + triangles * (12 + 128) + surface.len() * 40;
        Ok(PlanningScene {
            index,
            mesh: closing,
            table: *table,
            surface_points: surface.len(),
            memory_bytes,
        })
    }

    /// The table plane the scene was built against.
    pub fn table(&self) -> &Plane {
        &self.table
    }

    /// Approximate bytes held by the indexes.
    pub fn memory_bytes(&self) -> usize {
        self.memory_bytes
    }

    /// An error unless this scene was built over `surface`'s points.
    pub(crate) fn check_surface(&self, surface: &Surface) -> Result<(), GraspError> {
        if surface.len() == self.surface_points {
            Ok(())
        } else {
            Err(GraspError::InvalidConfig(format!(
                "the planning scene indexes {} surface points, the surface has {}",
                self.surface_points,
                surface.len()
            )))
        }
    }
}
