//! What the planner indexes once per recovered surface: a kd-tree of the surface points and
//! the table-completed mesh with its BVHs (`support`). On a fused cup (24 k triangles,
//! 7 k surface points) building them costs about as much as closing all 135 candidates, and
//! it depends only on the surface and the table, not on the task, the model or the seed. A
//! session that plans several tasks on one perception, or an evaluation that plans every
//! model on one capture, builds it once.
//!
//! A scene built from cameras also carries the fused grid's known and unknown space
//! ([`PlanningScene::set_space`], `unknown`) and the completed surface: the fingers then
//! close against what is known, not against the table walls of `support`.

use super::mass::{
    shell_samples, volume_samples, DensitySource, MassEstimate, VolumeSample, UNIFORM_DENSITY_KG_M3,
};
use super::rim::Rim;
use super::support::ClosingMesh;
use super::unknown::{UnknownProbe, UnknownSpace};
use super::GraspError;
use crate::fusion::SpaceMap;
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{MeshError, Plane, Point3, Surface, TriMesh};

/// A surface's planning indexes and the table they were built against.
pub struct PlanningScene {
    /// Nearest surface points of a contact (task score, uncertainty, normals).
    pub(crate) index: PointIndex,
    /// What the fingers close on and the hand must not overlap.
    pub(crate) mesh: ClosingMesh,
    /// The support plane the mesh was completed down to.
    pub(crate) table: Plane,
    /// The fused grid's unknown space near the object (`None`: not from cameras, the table
    /// walls stand for the underside).
    unknown: Option<UnknownSpace>,
    /// An open vessel's rim, where rim pinches are tried (`rim`).
    pub(crate) rim: Option<Rim>,
    /// The completed shape as solid column pieces (for the mass estimate of P4).
    volume: Vec<VolumeSample>,
    /// The object's mass and centre of mass: uniform density until
    /// [`PlanningScene::set_densities`] is given the class's parts.
    pub(crate) mass: Option<MassEstimate>,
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
        Self::from_indexes(surface, index, closing?, table)
    }

    /// [`PlanningScene::new`] with the mesh already indexed against `table`: `closing` is
    /// what `ClosingMesh::new` returned for the extraction's mesh, built by a caller that
    /// had a core free while the surface was still being completed
    /// (`pipeline::ObjectSession`). The scene, and any error, are the ones `new` gives for
    /// the same mesh.
    pub fn with_closing(
        surface: &Surface,
        closing: Result<ClosingMesh, MeshError>,
        table: &Plane,
    ) -> Result<Self, GraspError> {
        surface.validate()?;
        Self::from_indexes(surface, PointIndex::new(&surface.points), closing?, table)
    }

    fn from_indexes(
        surface: &Surface,
        index: PointIndex,
        closing: ClosingMesh,
        table: &Plane,
    ) -> Result<Self, GraspError> {
        let volume = volume_samples(&closing, table);
        let mass =
            MassEstimate::from_samples(&volume, |_| UNIFORM_DENSITY_KG_M3, DensitySource::Uniform);
        // Vertices, triangles and ~2 BVH nodes per triangle (64 B each), and the kd-tree.
        let triangles = closing
            .parts()
            .map(|(m, _)| m.indices().len())
            .sum::<usize>();
        let vertices = closing
            .parts()
            .map(|(m, _)| m.vertices().len())
            .sum::<usize>();
        let memory_bytes = vertices * 24
            + triangles * (12 + 128)
            + surface.len() * 40
            + volume.len() * std::mem::size_of::<VolumeSample>();
        Ok(PlanningScene {
            index,
            mesh: closing,
            table: *table,
            unknown: None,
            rim: None,
            volume,
            mass,
            surface_points: surface.len(),
            memory_bytes,
        })
    }

    /// The table plane the scene was built against.
    pub fn table(&self) -> &Plane {
        &self.table
    }

    /// Removes the solid pieces of the mass estimate that lie in space a camera saw
    /// through (`is_free`, e.g. the fusion's `SpaceMap`), and re-estimates the mass with the
    /// uniform density (call before [`PlanningScene::set_densities`]).
    pub fn carve_free_space(&mut self, is_free: impl Fn(&Point3) -> bool) {
        self.volume.retain(|s| !is_free(&s.point));
        self.mass = MassEstimate::from_samples(
            &self.volume,
            |_| UNIFORM_DENSITY_KG_M3,
            DensitySource::Uniform,
        );
    }

    /// Closes against what the cameras established: `space` is the fused grid's map
    /// (`fusion::Extraction::space`) and `completed` the completed mesh
    /// (`completion::Completion::mesh`), whose points `surface` (the one the scene indexes)
    /// holds. From then on a finger closes on observed or completed surface and treats
    /// unknown space near the object as possibly solid (`unknown`), instead of closing on
    /// the table walls.
    pub fn set_space(
        &mut self,
        surface: &Surface,
        space: SpaceMap,
        completed: Option<&TriMesh>,
    ) -> Result<(), GraspError> {
        self.check_surface(surface)?;
        if let Some(mesh) = completed.filter(|m| !m.triangles.is_empty()) {
            self.memory_bytes += mesh.vertices.len() * 24 + mesh.triangles.len() * (12 + 128);
            self.mesh.completed = Some(mesh.to_parry()?);
        }
        self.memory_bytes += space.memory_bytes();
        self.unknown = Some(UnknownSpace::new(space, surface, &self.table));
        Ok(())
    }

    /// Gives the scene the completion's axis of revolution (`point`, `direction`, and the
    /// radius of the observed wall around it). Where it is an open vessel standing on the
    /// table, whose inside a camera saw (which needs the map of [`PlanningScene::set_space`],
    /// so call that first), the planner also tries rim pinches (`rim`). Returns whether a rim
    /// was found.
    pub fn set_revolution_axis(
        &mut self,
        surface: &Surface,
        point: &Point3,
        direction: &crate::geometry::Vector3,
        radius_m: f64,
    ) -> Result<bool, GraspError> {
        self.check_surface(surface)?;
        self.rim = self.unknown.as_ref().and_then(|u| {
            Rim::find(
                point,
                direction,
                radius_m,
                &self.table.normal.into_inner(),
                surface,
                u.map(),
            )
        });
        Ok(self.rim.is_some())
    }

    /// The rim found by [`PlanningScene::set_revolution_axis`], if any.
    pub fn rim(&self) -> Option<&Rim> {
        self.rim.as_ref()
    }

    /// The unknown-space rule over `surface` (the scene's), when the scene has a map.
    pub(crate) fn unknown_probe<'a>(&'a self, surface: &'a Surface) -> Option<UnknownProbe<'a>> {
        self.unknown.as_ref().map(|space| UnknownProbe {
            space,
            index: &self.index,
            surface,
        })
    }

    /// Re-estimates the mass with a density per point of the object (kg/m³), e.g. the
    /// class's parts by nearest skeleton link (`keypoints::ClassDef::density_at`).
    pub fn set_densities(&mut self, density_kg_m3: impl Fn(&Point3) -> f64) {
        self.mass =
            MassEstimate::from_samples(&self.volume, density_kg_m3, DensitySource::ClassParts);
    }

    /// Re-estimates the mass with `class`'s part densities placed by `keypoints` (each
    /// piece takes the part of its nearest link). The parts the class calls shells weigh
    /// their recovered surface times their wall thickness (`mass::shell_samples`) in place
    /// of their columns. A class without densities keeps the uniform estimate; returns
    /// whether the class's densities were used.
    pub fn set_class_densities(
        &mut self,
        class: &crate::keypoints::ClassDef,
        keypoints: &crate::keypoints::Keypoints3d,
    ) -> bool {
        if class.densities.is_none() {
            return false;
        }
        let density = |p: &Point3| {
            class
                .density_at(keypoints, p)
                .unwrap_or(UNIFORM_DENSITY_KG_M3)
        };
        let shells = shell_samples(&self.mesh, |p| class.shell_thickness_at(keypoints, p));
        if shells.is_empty() {
            self.set_densities(density);
            return true;
        }
        let samples: Vec<VolumeSample> = self
            .volume
            .iter()
            .filter(|s| class.shell_thickness_at(keypoints, &s.point).is_none())
            .copied()
            .chain(shells)
            .collect();
        self.mass = MassEstimate::from_samples(&samples, density, DensitySource::ClassParts);
        true
    }

    /// The mass estimate P4 uses; `None` when the completed shape has no volume.
    pub fn mass(&self) -> Option<&MassEstimate> {
        self.mass.as_ref()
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
