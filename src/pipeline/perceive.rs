//! Perception: from fused frames to the two lower levels of the paper's representation
//! (sec. III-A) — the surface point cloud with per-point uncertainty, and the object's
//! semantic keypoints in 3-D.
//!
//! The pSDF grid is fused by the caller (the service fuses frame by frame as they stream
//! in); here the surface is extracted and the keypoints triangulated from every frame's 2-D
//! detections, with keypoints given directly in 3-D taking precedence. Missing keypoints are
//! reported in `keypoints.missing`, not guessed and not an error here: whether they matter
//! depends on the task model that is applied next.
//!
//! Completion (`crate::completion`) runs last, on by default ([`PerceiveOptions`]): the
//! completed points are appended to the surface (flagged `PointOrigin::Completed`, so every
//! later stage scores them too) and the completed mesh is kept beside the observed one.
//! With a single frame, 2-D keypoints are lifted with the depth under them instead of
//! triangulated (`keypoints::lift_single_view`).

use crate::camera::{Frame, Silhouette};
use crate::completion::{complete, Completion, CompletionConfig, CompletionError, SeenFree};
use crate::fusion::{ExtractConfig, Extraction, FusionConfig, FusionError, PsdfGrid};
use crate::geometry::{Plane, TriMesh};
use crate::keypoints::{
    lift_single_view, triangulate, ClassDef, KeypointError, KeypointSource, Keypoints3d,
    LiftConfig, Triangulation, TriangulationConfig,
};

/// Why perception failed.
#[derive(Debug, thiserror::Error)]
pub enum PerceiveError {
    /// No frame has been fused.
    #[error("no frames have been fused: nothing to extract")]
    NoFrames,
    /// Fusion or extraction failed.
    #[error("fusion: {0}")]
    Fusion(#[from] FusionError),
    /// Extraction gave no surface points.
    #[error("the extracted surface is empty (is the object in view and inside the depth range?)")]
    EmptySurface,
    /// A keypoint of a single view could not be lifted to 3-D.
    #[error("keypoints: {0}")]
    Keypoints(#[from] KeypointError),
    /// Shape completion failed.
    #[error("completion: {0}")]
    Completion(#[from] CompletionError),
}

/// Perception settings beyond fusion and extraction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerceiveOptions {
    /// Shape completion; `None` switches it off.
    pub completion: Option<CompletionConfig>,
    /// The support plane the object rests on (world frame).
    pub table: Plane,
    /// Lifting of 2-D keypoints when there is a single frame.
    pub lift: LiftConfig,
}

impl Default for PerceiveOptions {
    /// Completion on, the table at z = 0 (the world convention of `geometry`).
    fn default() -> Self {
        PerceiveOptions {
            completion: Some(CompletionConfig::default()),
            table: Plane::table_z0(),
            lift: LiftConfig::default(),
        }
    }
}

/// The recovered surface and keypoints of one object.
#[derive(Debug, Clone)]
pub struct Perception {
    /// Mesh, per-vertex sigma and the sampled surface.
    pub extraction: Extraction,
    /// Triangulated (or given) 3-D keypoints, and what is missing.
    pub keypoints: Triangulation,
    /// The predicted unseen surface (its points are also in `extraction.surface`); `None`
    /// when completion is off.
    pub completion: Option<Completion>,
}

impl Perception {
    /// The observed mesh with the completed one appended: what a finger can close on.
    pub fn mesh_with_completion(&self) -> TriMesh {
        let mut mesh = self.extraction.mesh.clone();
        if let Some(c) = &self.completion {
            mesh.append(&c.mesh);
        }
        mesh
    }
}

/// Extracts the surface from a fused grid and triangulates `class`'s keypoints from the
/// views' 2-D detections (`given_3d` are used as they are), then completes the surface,
/// with the default [`PerceiveOptions`].
pub fn perceive<V: KeypointSource>(
    grid: &PsdfGrid,
    frames_keypoints: &[V],
    class: &ClassDef,
    given_3d: &Keypoints3d,
    extract: &ExtractConfig,
) -> Result<Perception, PerceiveError> {
    perceive_with(
        grid,
        frames_keypoints,
        class,
        given_3d,
        extract,
        &PerceiveOptions::default(),
    )
}

/// [`perceive`] with explicit options.
pub fn perceive_with<V: KeypointSource>(
    grid: &PsdfGrid,
    frames_keypoints: &[V],
    class: &ClassDef,
    given_3d: &Keypoints3d,
    extract: &ExtractConfig,
    options: &PerceiveOptions,
) -> Result<Perception, PerceiveError> {
    let (extraction, keypoints) =
        extract_and_locate(grid, frames_keypoints, class, given_3d, extract, options)?;
    let completion =
        complete_extraction(&extraction, frames_keypoints, &keypoints, class, options)?;
    Ok(finish(extraction, keypoints, completion))
}

/// [`perceive_with`], running `beside` on the extraction (before completion has added to
/// it) on another core while the surface is completed: work that needs only the observed
/// surface, such as indexing its mesh for the planner, then costs no latency. The
/// perception is the one `perceive_with` returns.
pub fn perceive_with_beside<V, R, F>(
    grid: &PsdfGrid,
    frames_keypoints: &[V],
    class: &ClassDef,
    given_3d: &Keypoints3d,
    extract: &ExtractConfig,
    options: &PerceiveOptions,
    beside: F,
) -> Result<(Perception, R), PerceiveError>
where
    V: KeypointSource + Sync,
    R: Send,
    F: FnOnce(&Extraction) -> R + Send,
{
    let (extraction, keypoints) =
        extract_and_locate(grid, frames_keypoints, class, given_3d, extract, options)?;
    let observed = &extraction;
    let (completion, beside) = rayon::join(
        || complete_extraction(observed, frames_keypoints, &keypoints, class, options),
        || beside(observed),
    );
    Ok((finish(extraction, keypoints, completion?), beside))
}

/// The extraction (a non-empty surface) and the 3-D keypoints.
fn extract_and_locate<V: KeypointSource>(
    grid: &PsdfGrid,
    frames_keypoints: &[V],
    class: &ClassDef,
    given_3d: &Keypoints3d,
    extract: &ExtractConfig,
    options: &PerceiveOptions,
) -> Result<(Extraction, Triangulation), PerceiveError> {
    if grid.frames_integrated() == 0 {
        return Err(PerceiveError::NoFrames);
    }
    let extraction = grid.extract(extract)?;
    if extraction.surface.is_empty() {
        return Err(PerceiveError::EmptySurface);
    }
    let keypoints = match frames_keypoints {
        [single] => lift_single_view(single, &class.keypoints, given_3d, &options.lift)?,
        _ => triangulate(
            frames_keypoints,
            &class.keypoints,
            given_3d,
            &TriangulationConfig::default(),
        ),
    };
    Ok((extraction, keypoints))
}

/// Completion of the observed surface, `None` when it is switched off.
fn complete_extraction<V: KeypointSource>(
    extraction: &Extraction,
    frames_keypoints: &[V],
    keypoints: &Triangulation,
    class: &ClassDef,
    options: &PerceiveOptions,
) -> Result<Option<Completion>, PerceiveError> {
    let Some(config) = &options.completion else {
        return Ok(None);
    };
    let silhouettes: Vec<_> = frames_keypoints
        .iter()
        .filter_map(KeypointSource::silhouette)
        .collect();
    let silhouettes: Vec<&Silhouette> = silhouettes.iter().map(|s| s.as_ref()).collect();
    let seen_free = SeenFree {
        space: &extraction.space,
        silhouettes: &silhouettes,
    };
    Ok(Some(complete(
        extraction,
        &keypoints.keypoints,
        class,
        Some(&options.table),
        Some(&seen_free),
        config,
    )?))
}

/// The completed points appended to the surface the later stages read.
fn finish(
    mut extraction: Extraction,
    keypoints: Triangulation,
    completion: Option<Completion>,
) -> Perception {
    if let Some(completion) = &completion {
        extraction.surface.append(&completion.surface);
    }
    Perception {
        extraction,
        keypoints,
        completion,
    }
}

/// Fuses `frames` into a new grid, then [`perceive`]s: the offline path of the CLI and the
/// evaluation.
pub fn perceive_frames(
    frames: &[Frame],
    fusion: &FusionConfig,
    class: &ClassDef,
    given_3d: &Keypoints3d,
    extract: &ExtractConfig,
) -> Result<Perception, PerceiveError> {
    perceive_frames_with(
        frames,
        fusion,
        class,
        given_3d,
        extract,
        &PerceiveOptions::default(),
    )
}

/// [`perceive_frames`] with explicit options.
pub fn perceive_frames_with(
    frames: &[Frame],
    fusion: &FusionConfig,
    class: &ClassDef,
    given_3d: &Keypoints3d,
    extract: &ExtractConfig,
    options: &PerceiveOptions,
) -> Result<Perception, PerceiveError> {
    if frames.is_empty() {
        return Err(PerceiveError::NoFrames);
    }
    let mut grid = PsdfGrid::new(*fusion)?;
    for frame in frames {
        grid.integrate(frame)?;
    }
    perceive_with(&grid, frames, class, given_3d, extract, options)
}
