//! The recovered object surface (sec. III-A): the lowest level of the paper's three-level
//! representation, and what every later stage (keypoints, task model, planner) reads.

use super::{Point3, Vector3};

/// Why a surface is unusable.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SurfaceError {
    /// The per-point arrays differ in length.
    #[error("surface arrays differ in length: {points} points, {normals} normals, {uncertainty} uncertainties, {variation} variations, {origin} origins")]
    LengthMismatch {
        /// Number of points.
        points: usize,
        /// Number of normals.
        normals: usize,
        /// Number of uncertainties.
        uncertainty: usize,
        /// Number of variations.
        variation: usize,
        /// Number of origin flags.
        origin: usize,
    },
    /// No points at all.
    #[error("surface is empty: no points were recovered")]
    Empty,
}

/// Where a surface point comes from.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum PointOrigin {
    /// Extracted from the fused field: a camera saw it.
    #[default]
    Observed,
    /// Predicted by shape completion (symmetry or support plane): nobody saw it.
    Completed,
}

impl PointOrigin {
    /// The value written to files (PLY `completed` property): 0 observed, 1 completed.
    pub fn as_flag(self) -> u8 {
        match self {
            PointOrigin::Observed => 0,
            PointOrigin::Completed => 1,
        }
    }
}

/// A uniformly sampled surface point cloud in the world frame, with per-point quality.
///
/// All five vectors have one entry per point.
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
    /// Whether each point was observed or completed.
    pub origin: Vec<PointOrigin>,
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

    /// An all-observed surface from its four per-point arrays (origin filled in).
    pub fn observed(
        points: Vec<Point3>,
        normals: Vec<Vector3>,
        uncertainty_m: Vec<f64>,
        variation: Vec<f64>,
    ) -> Self {
        let origin = vec![PointOrigin::Observed; points.len()];
        Surface {
            points,
            normals,
            uncertainty_m,
            variation,
            origin,
        }
    }

    /// Number of points flagged [`PointOrigin::Completed`].
    pub fn completed_count(&self) -> usize {
        self.origin
            .iter()
            .filter(|o| **o == PointOrigin::Completed)
            .count()
    }

    /// Appends every point of `other` (its origin flags kept).
    pub fn append(&mut self, other: &Surface) {
        self.points.extend_from_slice(&other.points);
        self.normals.extend_from_slice(&other.normals);
        self.uncertainty_m.extend_from_slice(&other.uncertainty_m);
        self.variation.extend_from_slice(&other.variation);
        self.origin.extend_from_slice(&other.origin);
    }

    /// Checks that the arrays agree in length and that there is at least one point.
    pub fn validate(&self) -> Result<(), SurfaceError> {
        let n = self.points.len();
        if self.normals.len() != n
            || self.uncertainty_m.len() != n
            || self.variation.len() != n
            || self.origin.len() != n
        {
            return Err(SurfaceError::LengthMismatch {
                points: n,
                normals: self.normals.len(),
                uncertainty: self.uncertainty_m.len(),
                variation: self.variation.len(),
                origin: self.origin.len(),
            });
        }
        if n == 0 {
            return Err(SurfaceError::Empty);
        }
        Ok(())
    }
}
