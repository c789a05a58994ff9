//! Known and unknown space, as the fused grid's [`SpaceMap`] tells it: what completion may
//! not fill, and how much of the object's box no camera saw.

use super::FreeSpace;
use crate::fusion::{SpaceMap, SpaceState};
use crate::geometry::Point3;

impl FreeSpace for SpaceMap {
    fn is_observed_free(&self, point: &Point3) -> bool {
        self.state_at(point) == SpaceState::Free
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
