//! Known and unknown space, as the fused grid's [`SpaceMap`] and the views' silhouettes tell
//! it: what completion may not fill, and how much of the object's box no camera saw.

use super::FreeSpace;
use crate::camera::Silhouette;
use crate::fusion::{SpaceMap, SpaceState};
use crate::geometry::Point3;

impl FreeSpace for SpaceMap {
    fn is_observed_free(&self, point: &Point3) -> bool {
        self.state_at(point) == SpaceState::Free
    }
}

/// Space known to be empty: free in the fused grid (in front of the object), or off a view's
/// object mask and in front of the table or background that view saw there.
pub struct SeenFree<'a> {
    /// The fused grid's known and unknown space.
    pub space: &'a SpaceMap,
    /// The silhouette of every fused view that had a mask.
    pub silhouettes: &'a [&'a Silhouette],
}

impl FreeSpace for SeenFree<'_> {
    fn is_observed_free(&self, point: &Point3) -> bool {
        self.space.is_observed_free(point) || self.silhouettes.iter().any(|s| s.saw_past(point))
    }
}

/// Fraction of the voxels in the axis-aligned bounding box of `points` that no camera saw,
/// neither as surface nor as free space in front of one. NaN when `points` holds no finite
/// point.
pub fn unknown_fraction(space: &SpaceMap, points: &[Point3]) -> f64 {
    let finite = points
        .iter()
        .filter(|p| p.coords.iter().all(|c| c.is_finite()));
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in finite {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    space
        .unknown_fraction(&Point3::from(lo), &Point3::from(hi))
        .unwrap_or(f64::NAN)
}
