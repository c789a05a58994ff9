//! Keypoint-anchored shape completion: predicts the surface no camera saw from the class's
//! symmetries, so the planner closes its fingers on a whole object rather than on the half
//! one view shows.
//!
//! The paper (sec. III-A) plans on the fused surface alone and has no completion. This module
//! is a departure from it, after Bohg et al., "Mind the gap — robotic grasping under
//! incomplete observation" (ICRA 2011), which mirrors the observed cloud about a plane found
//! by searching over candidate planes. Here there is no search: the class file says which
//! symmetry each link has (`keypoints::CompletionPriors`), and the triangulated keypoints give
//! its plane or axis directly.
//!
//! - **Revolution** about a link's line (a cup's bottom → top, a screwdriver's handle): the
//!   observed mesh near the axis is rotated about it in steps of `360° / revolution_steps`.
//!   The axis direction comes from the keypoints; when the class rests on its support plane
//!   and the axis is within [`UPRIGHT_SNAP_RAD`] of the plane's normal it is taken as the
//!   normal (a body of revolution standing on a table stands on its base). Its position is
//!   then re-centred by an algebraic circle fit of the observed points around it: a keypoint
//!   lifted from one view sits on the visible surface, not on the axis, and the circle fit
//!   is closed-form, not a search. Points far outside the radius profile (a handle) are not
//!   revolved.
//! - **Mirror** about the x–y plane of a link's keypoint frame (`keypoints::link_frame`):
//!   the observed triangles nearest the link are reflected, with their winding reversed so
//!   the normals still point out.
//! - **Support plane**: nothing is completed below the table, and where the object touches it
//!   the footprint is closed by a base on the plane (facing down).
//!
//! A predicted triangle is kept only where nothing observed or already predicted lies within
//! `covered_factor` × the observed mesh's median edge, and outside observed free space
//! ([`FreeSpace`], which the fused grid's `SpaceMap` implements): a prediction a camera ray
//! passed through contradicts a measurement. Completed points carry the
//! flag `PointOrigin::Completed` and an uncertainty `c_i` from `0.5 c_max` next to observed
//! surface to `0.9 c_max` at [`CompletionConfig::saturation_distance_m`] and beyond, so P2
//! (eq. 4) discounts them without zeroing them.

mod assemble;
pub mod metrics;
mod mirror;
mod revolution;
mod space;
mod support;

pub use revolution::UPRIGHT_SNAP_RAD;
pub use space::{unknown_fraction, SeenFree};

use crate::fusion::Extraction;
use crate::geometry::{Plane, Point3, Surface, TriMesh, Vector3};
use crate::keypoints::{ClassDef, Keypoints3d, Symmetry, SymmetryKind};
use assemble::Assembler;

/// Why completion could not run.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CompletionError {
    /// A configuration value is out of range.
    #[error("completion config: {0}")]
    Config(String),
    /// The observed surface is unusable (empty mesh, lengths disagree).
    #[error("completion input: {0}")]
    Input(String),
}

/// Observed free space: the voxels a camera ray crossed in front of a surface. A predicted
/// triangle inside it contradicts a measurement and is dropped.
pub trait FreeSpace {
    /// True when `point` lies in space a camera saw to be empty.
    fn is_observed_free(&self, point: &Point3) -> bool;
}

/// Settings of [`complete`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompletionConfig {
    /// Rotated copies per full turn for a surface of revolution.
    pub revolution_steps: usize,
    /// A predicted triangle is already covered when observed (or earlier predicted) surface
    /// lies within this many median edge lengths of the observed mesh.
    pub covered_factor: f64,
    /// c_max of eq. 4, metres: set it to the planner's (`PlannerConfig::c_max_m`).
    pub c_max_m: f64,
    /// Distance from observed surface at which `c_i` reaches `0.9 c_max`, metres.
    pub saturation_distance_m: f64,
    /// Mean spacing of the completed surface points, metres.
    pub point_spacing_m: f64,
    /// Neighbours for the completed points' surface variation `u_i`.
    pub variation_k: usize,
    /// Seed of the point sampling.
    pub seed: u64,
}

impl Default for CompletionConfig {
    /// 18 steps (20°): at a mug's 40 mm radius a step moves the surface 14 mm, several
    /// covered radii, so each copy adds a strip and the strips meet without large overlaps.
    /// 2 median edges ≈ 3 mm at 2 mm voxels, the width of the fused surface's own noise band.
    /// 3 mm spacing and k = 20 as for the observed surface (`ExtractConfig`); c_max as the
    /// planner's default; 30 mm saturation, about a fingertip's length.
    fn default() -> Self {
        CompletionConfig {
            revolution_steps: 18,
            covered_factor: 2.0,
            c_max_m: 0.005,
            saturation_distance_m: 0.03,
            point_spacing_m: 0.003,
            variation_k: 20,
            seed: 0,
        }
    }
}

impl CompletionConfig {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), CompletionError> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(CompletionError::Config(format!(
                    "{name} = {v} must be positive"
                )))
            }
        };
        positive("covered_factor", self.covered_factor)?;
        positive("c_max_m", self.c_max_m)?;
        positive("saturation_distance_m", self.saturation_distance_m)?;
        positive("point_spacing_m", self.point_spacing_m)?;
        if !(2..=360).contains(&self.revolution_steps) {
            return Err(CompletionError::Config(format!(
                "revolution_steps = {} must be in 2..=360",
                self.revolution_steps
            )));
        }
        if self.variation_k < 3 {
            return Err(CompletionError::Config(format!(
                "variation_k = {} must be at least 3",
                self.variation_k
            )));
        }
        Ok(())
    }
}

/// What one prior contributed.
#[derive(Debug, Clone, PartialEq)]
pub struct AppliedPrior {
    /// "revolution", "mirror" or "support_plane".
    pub kind: &'static str,
    /// The link, `from -> to` (empty for the support plane).
    pub link: String,
    /// Triangles it added to the completed mesh.
    pub triangles_added: usize,
    /// How its plane or axis was found, or why it added nothing.
    pub note: String,
    /// For a revolution: the axis and radius it used.
    pub axis: Option<RevolutionAxis>,
}

/// The axis a surface of revolution was completed about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RevolutionAxis {
    /// A point on the axis (world frame).
    pub point: Point3,
    /// Unit direction, from the link's `from` toward its `to` keypoint.
    pub direction: Vector3,
    /// Radius of the circle fit of the observed surface around it, metres (`None`: no
    /// usable fit, the axis runs through the keypoints).
    pub fitted_radius_m: Option<f64>,
}

/// The predicted, unseen surface.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Completion {
    /// Completed triangles only (the observed mesh is not repeated), outward winding.
    pub mesh: TriMesh,
    /// Points sampled on `mesh`, all flagged `PointOrigin::Completed`.
    pub surface: Surface,
    /// Per prior, what it did.
    pub applied: Vec<AppliedPrior>,
}

/// The fitted axis, and the observed triangles off its profile, of a revolution whose link
/// shares a keypoint with `mirror`'s link: a mirror plane of an appendage (a cup's handle)
/// then contains that axis (see `mirror::reflect_about_axis`).
fn shared_axis<'a>(
    revolved: &'a [(&Symmetry, RevolutionAxis, Vec<[Point3; 3]>)],
    mirror: &Symmetry,
) -> Option<(&'a RevolutionAxis, &'a [[Point3; 3]])> {
    revolved.iter().find_map(|(s, axis, appendage)| {
        let shares = [&s.from, &s.to]
            .iter()
            .any(|k| **k == mirror.from || **k == mirror.to);
        (shares && !appendage.is_empty()).then_some((axis, appendage.as_slice()))
    })
}

/// Predicts the unseen surface of `class` from the observed `extraction`, the 3-D
/// `keypoints` and the support plane `table` (used when the class rests on it). A symmetry
/// whose keypoints are missing adds nothing and says why in `applied`; an error only means
/// unusable input or configuration.
pub fn complete(
    extraction: &Extraction,
    keypoints: &Keypoints3d,
    class: &ClassDef,
    table: Option<&Plane>,
    free_space: Option<&dyn FreeSpace>,
    config: &CompletionConfig,
) -> Result<Completion, CompletionError> {
    config.validate()?;
    let observed = &extraction.mesh;
    if observed.triangles.is_empty() {
        return Err(CompletionError::Input("the observed mesh is empty".into()));
    }
    extraction
        .surface
        .validate()
        .map_err(|e| CompletionError::Input(e.to_string()))?;
    let support = if class.completion.support_plane {
        table
    } else {
        None
    };
    let mut assembler = Assembler::new(observed, support, free_space, config);
    let mut applied = Vec::new();
    let mut revolved: Vec<(&Symmetry, RevolutionAxis, Vec<[Point3; 3]>)> = Vec::new();
    // Revolved vertices may mark where the object touches the table; mirrored ones may not
    // (see `support::close_base`).
    let mut revolved_vertices: Vec<Point3> = Vec::new();
    for symmetry in &class.completion.symmetries {
        let link_name = format!("{} -> {}", symmetry.from, symmetry.to);
        let (added, note, axis) = match symmetry.kind {
            SymmetryKind::Revolution => {
                let start = assembler.vertex_count();
                let r = revolution::revolve(
                    &mut assembler,
                    observed,
                    keypoints,
                    symmetry,
                    support,
                    config,
                );
                revolved_vertices.extend_from_slice(assembler.vertices_since(start));
                if let Some(axis) = r.axis {
                    revolved.push((symmetry, axis, r.appendage));
                }
                (r.added, r.note, r.axis)
            }
            SymmetryKind::Mirror if shared_axis(&revolved, symmetry).is_some() => {
                let Some((axis, appendage)) = shared_axis(&revolved, symmetry) else {
                    continue;
                };
                let (added, note) = mirror::reflect_about_axis(
                    &mut assembler,
                    appendage,
                    keypoints,
                    symmetry,
                    axis,
                );
                (added, note, None)
            }
            SymmetryKind::Mirror => {
                let (added, note) = mirror::reflect(
                    &mut assembler,
                    observed,
                    &extraction.surface.points,
                    keypoints,
                    class,
                    symmetry,
                );
                (added, note, None)
            }
        };
        applied.push(AppliedPrior {
            kind: match symmetry.kind {
                SymmetryKind::Revolution => "revolution",
                SymmetryKind::Mirror => "mirror",
            },
            link: link_name,
            triangles_added: added,
            note,
            axis,
        });
    }
    if let Some(plane) = support {
        let (added, note) =
            support::close_base(&mut assembler, observed, &revolved_vertices, plane);
        applied.push(AppliedPrior {
            kind: "support_plane",
            link: String::new(),
            triangles_added: added,
            note,
            axis: None,
        });
    }
    let mesh = assembler.into_mesh();
    let surface = assemble::sample_completed(&mesh, &extraction.surface.points, config);
    Ok(Completion {
        mesh,
        surface,
        applied,
    })
}
