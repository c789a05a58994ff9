//! The recovered object surface (sec. III-A): the lowest level of the paper's three-level
//! representation, and what every later stage (keypoints, task model, planner) reads.

use super::{Point3, Vector3};

/// Why a surface is unusable.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SurfaceError {
    /// The per-point arrays differ in length.
    #[error("surface arrays differ in length: {points} points, {normals} normals, {uncertainty} uncertainties, {variation} variations")]
    LengthMismatch {
        /// Number of points.
        points: usize,
        /// Number of normals.
        normals: usize,
        /// Number of uncertainties.
        uncertainty: usize,
        /// Number of variations.
        variation: usize,
    },
    /// No points at all.
    #[error("surface is empty: no points were recovered")]
    Empty,
}

/// A uniformly sampled surface point cloud in the world frame, with per-point quality.
///
/// All four vectors have one entry per point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Surface {
    /// Positions, world frame, metres.
    pub points: Vec<Point3>,
    /// Outward unit normals (from the SDF gradient), world frame.
    pub normals: Vec<Vector3>,
    /// `c_i` of eq. 4: standard deviation of the fused signed distance at the point, metres.
    pub uncertainty_m: Vec<f64>,
    /// `u_i` of eq. 4: surface variation λ₀/(λ₀+λ₁+λ₂) of the k nearest neighbours,
    /// 0 on a plane, 1/3 for isotropic scatter.
    pub variation: Vec<f64>,
}

impl Surface {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Checks that the arrays agree in length and that there is at least one point.
    pub fn validate(&self) -> Result<(), SurfaceError> {
        let n = self.points.len();
        if self.normals.len() != n || self.uncertainty_m.len() != n || self.variation.len() != n {
            return Err(SurfaceError::LengthMismatch {
                points: n,
                normals: self.normals.len(),
                uncertainty: self.uncertainty_m.len(),
                variation: self.variation.len(),
            });
        }
        if n == 0 {
            return Err(SurfaceError::Empty);
        }
        Ok(())
    }
}
