//! Perception: from fused frames to the two lower levels of the paper's representation
//! (sec. III-A) — the surface point cloud with per-point uncertainty, and the object's
//! semantic keypoints in 3-D.
//!
//! The pSDF grid is fused by the caller (the service fuses frame by frame as they stream
//! in); here the surface is extracted and the keypoints triangulated from every frame's 2-D
//! detections, with keypoints given directly in 3-D taking precedence. Missing keypoints are
//! reported in `keypoints.missing`, not guessed and not an error here: whether they matter
//! depends on the task model that is applied next.

use crate::camera::Frame;
use crate::fusion::{ExtractConfig, Extraction, FusionConfig, FusionError, PsdfGrid};
use crate::keypoints::{
    triangulate, ClassDef, KeypointSource, Keypoints3d, Triangulation, TriangulationConfig,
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
}

/// The recovered surface and keypoints of one object.
#[derive(Debug, Clone)]
pub struct Perception {
    /// Mesh, per-vertex sigma and the sampled surface.
    pub extraction: Extraction,
    /// Triangulated (or given) 3-D keypoints, and what is missing.
    pub keypoints: Triangulation,
}

/// Extracts the surface from a fused grid and triangulates `class`'s keypoints from the
/// views' 2-D detections (`given_3d` are used as they are).
pub fn perceive<V: KeypointSource>(
    grid: &PsdfGrid,
    frames_keypoints: &[V],
    class: &ClassDef,
    given_3d: &Keypoints3d,
    extract: &ExtractConfig,
) -> Result<Perception, PerceiveError> {
    if grid.frames_integrated() == 0 {
        return Err(PerceiveError::NoFrames);
    }
    let extraction = grid.extract(extract)?;
    if extraction.surface.is_empty() {
        return Err(PerceiveError::EmptySurface);
    }
    let keypoints = triangulate(
        frames_keypoints,
        &class.keypoints,
        given_3d,
        &TriangulationConfig::default(),
    );
    Ok(Perception {
        extraction,
        keypoints,
    })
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
    if frames.is_empty() {
        return Err(PerceiveError::NoFrames);
    }
    let mut grid = PsdfGrid::new(*fusion)?;
    for frame in frames {
        grid.integrate(frame)?;
    }
    perceive(&grid, frames, class, given_3d, extract)
}
