//! Known and unknown space of the fused grid, as far as the truncated field tells it.

use crate::fusion::PsdfGrid;
use crate::geometry::Point3;

/// Most voxels visited; beyond it the box is sampled on a coarser lattice.
const MAX_VOXELS: f64 = 4.0e6;

/// Fraction of the voxels in the axis-aligned bounding box of `points` that no measurement
/// updated (fused count 0). In a truncated field only voxels within the truncation of a
/// measured surface are updated, so this counts unseen space and empty space far from any
/// surface alike: an upper bound on what is truly unknown. NaN when `points` is empty.
pub fn unknown_fraction(grid: &PsdfGrid, points: &[Point3]) -> f64 {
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
    if !lo[0].is_finite() {
        return f64::NAN;
    }
    let voxel = grid.config().voxel_size_m;
    let cells: Vec<f64> = (0..3)
        .map(|a| ((hi[a] - lo[a]) / voxel).ceil() + 1.0)
        .collect();
    let total = cells.iter().product::<f64>();
    let stride = (total / MAX_VOXELS).cbrt().ceil().max(1.0) as usize;
    let start: Vec<i32> = (0..3).map(|a| (lo[a] / voxel).floor() as i32).collect();
    let (mut unknown, mut visited) = (0usize, 0usize);
    for i in (0..cells[0] as i32).step_by(stride) {
        for j in (0..cells[1] as i32).step_by(stride) {
            for k in (0..cells[2] as i32).step_by(stride) {
                visited += 1;
                let g = [start[0] + i, start[1] + j, start[2] + k];
                if grid.voxel(g).is_none_or(|v| v.count == 0) {
                    unknown += 1;
                }
            }
        }
    }
    unknown as f64 / visited.max(1) as f64
}
