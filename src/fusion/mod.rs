//! Probabilistic signed distance fusion (pSDF, sec. III-A, eq. 1) and surface extraction.
//!
//! Every masked depth pixel is a measurement `d_sens` of the signed distance of the voxels
//! on its ray, with variance σ²_sens from the RealSense noise model (sec. IV-A, eq. 7–9,
//! [`crate::camera::NoiseModel`]); each voxel keeps a Gaussian N(d̄, σ²) and merges new
//! measurements with the update of eq. 1. Marching cubes then gives a mesh, and from it a
//! uniformly sampled point cloud with per-point uncertainty `c_i` (the fused σ) and surface
//! variation `u_i` (eq. 4), which is what the planner scores.
//!
//! Where this departs from the paper (which patched Open3D's TSDF):
//! - The first measurement of a voxel initialises it (an infinite prior variance), so eq. 1
//!   applies from the second measurement on; a count is kept alongside.
//! - Signed distance is projective (along the optical axis), as in Open3D and KinectFusion;
//!   free space in front of the surface is clamped to `+truncation_m` and voxels further
//!   than `truncation_m` behind the surface are left alone (they are occluded, not
//!   observed).
//! - The incidence angle θ of eq. 9 comes from the depth image itself (neighbouring pixels
//!   back-projected, normal by cross product). No pixel is dropped for its incidence: θ is
//!   clamped just short of π/2, as the paper does, so grazing pixels give shape where
//!   nothing better was measured and are outvoted where something was (see
//!   [`crate::camera::noise`]); the sensor's own dropout near grazing stays the sensor's.
//! - Marching cubes only runs in cells whose eight corners were all observed, so the mesh is
//!   open where the cameras never looked (under the object, on the table) instead of
//!   closing with invented faces at the edge of the truncation band.

mod budget;
mod extract;
mod grid;
mod integrate;
mod keyset;
mod marching;
mod mc_table;
pub mod metrics;
mod normals;
mod pixels;
mod seed;
mod space;
mod updater;
mod variation;

pub use extract::{ExtractConfig, Extraction};
pub use grid::{IntegrationStats, PsdfGrid, BLOCK_SIDE};
pub use space::{SpaceMap, SpaceState};

use crate::camera::{CameraError, Frame, NoiseModel};

/// Why fusion or extraction failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FusionError {
    /// A configuration value is out of range.
    #[error("invalid fusion configuration: {0}")]
    Config(String),
    /// The frame's images or intrinsics are inconsistent.
    #[error("invalid frame: {0}")]
    Camera(#[from] CameraError),
    /// The camera pose has a non-finite value.
    #[error("invalid frame: camera pose world_from_camera is not finite")]
    BadPose,
    /// The camera rotation is not a unit quaternion (not orthonormal).
    #[error("invalid frame: camera rotation is not orthonormal (quaternion norm {norm:.6})")]
    NotOrthonormal {
        /// The norm found.
        norm: f64,
    },
    /// `reconstruct` was given no frame.
    #[error("no frames to fuse")]
    NoFrames,
    /// Nothing was observed well enough to extract a surface.
    #[error("no surface could be extracted: {0}")]
    EmptySurface(String),
}

/// Parameters of the pSDF grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionConfig {
    /// Edge length of a voxel, metres.
    pub voxel_size_m: f64,
    /// Truncation distance of the signed distance, metres.
    pub truncation_m: f64,
    /// Depth noise model (eq. 7–9).
    pub noise: NoiseModel,
    /// Depths nearer than this are ignored, metres (the D415 minimum range).
    pub min_depth_m: f64,
    /// Depths further than this are ignored, metres.
    pub max_depth_m: f64,
    /// How far in front of the truncation band each frame marks the voxels its rays
    /// crossed as seen free (no SDF is stored there), metres; 0 = only the band.
    pub free_space_m: f64,
}

impl Default for FusionConfig {
    /// 2 mm voxels for tabletop objects; truncation 3 voxels (6 mm). The truncation must
    /// exceed the depth noise (≈ 0.4 mm at 0.5 m; ≈ 10 mm at 70° incidence and more beyond,
    /// but those pixels weigh little in eq. 1) and a couple of voxels so marching
    /// cubes sees the zero crossing. Behind the surface the band is shallower (1.5 voxels,
    /// or 3 σ of a noisy pixel; `updater.rs`), since a band deeper than a thin part (a spoon
    /// handle, a dustpan's pan, a cup's wall) overwrites the other side's free space. Free space is marked 3 cm beyond
    /// the band: the planner reads unknown space within 1 cm of a surface as possibly solid,
    /// and 3 cm along a ray is still 1 cm along the normal at 70° incidence.
    fn default() -> Self {
        FusionConfig {
            voxel_size_m: 0.002,
            truncation_m: 0.006,
            noise: NoiseModel::d415(),
            min_depth_m: 0.1,
            max_depth_m: 2.0,
            free_space_m: 0.03,
        }
    }
}

impl FusionConfig {
    /// Checks the values are finite and in range.
    pub fn validate(&self) -> Result<(), FusionError> {
        let v = self.voxel_size_m;
        if !(v.is_finite() && (1e-4..=0.1).contains(&v)) {
            return Err(FusionError::Config(format!(
                "voxel_size_m = {v} must be within [0.0001, 0.1] m"
            )));
        }
        let t = self.truncation_m;
        if !(t.is_finite() && t >= v && t <= 4.0 * BLOCK_SIDE as f64 * v) {
            return Err(FusionError::Config(format!(
                "truncation_m = {t} must be between one voxel ({v}) and four blocks"
            )));
        }
        let f = self.free_space_m;
        if !(f.is_finite() && f >= 0.0 && f <= 4.0 * BLOCK_SIDE as f64 * v) {
            return Err(FusionError::Config(format!(
                "free_space_m = {f} must be between 0 and four blocks ({} m)",
                4.0 * BLOCK_SIDE as f64 * v
            )));
        }
        if !(self.min_depth_m.is_finite()
            && self.max_depth_m.is_finite()
            && self.min_depth_m >= 0.0
            && self.max_depth_m > self.min_depth_m)
        {
            return Err(FusionError::Config(format!(
                "depth range [{}, {}] m is empty or not finite",
                self.min_depth_m, self.max_depth_m
            )));
        }
        let n = &self.noise;
        if !(n.x_res_px.is_finite()
            && n.x_res_px > 0.0
            && n.hfov_rad.is_finite()
            && n.hfov_rad > 0.0
            && n.hfov_rad < std::f64::consts::PI
            && n.max_incidence_rad.is_finite()
            && n.max_incidence_rad > 0.0
            && n.max_incidence_rad < std::f64::consts::FRAC_PI_2)
        {
            return Err(FusionError::Config(format!(
                "noise model {n:?} is out of range (x_res > 0, 0 < hfov < π, 0 < max_incidence < π/2)"
            )));
        }
        Ok(())
    }
}

/// Fuses every frame into a new grid and extracts the surface.
pub fn reconstruct(
    frames: &[Frame],
    fusion: &FusionConfig,
    extract: &ExtractConfig,
) -> Result<Extraction, FusionError> {
    if frames.is_empty() {
        return Err(FusionError::NoFrames);
    }
    let mut grid = PsdfGrid::new(*fusion)?;
    for frame in frames {
        grid.integrate(frame)?;
    }
    grid.extract(extract)
}
