//! Memory budgeting of a frame before it is fused: how many blocks `integrate` would
//! allocate, counted without allocating them, so a caller with a memory limit can refuse a
//! frame instead of discovering its cost afterwards.
//!
//! The count walks the same truncation band as integration (every pixel's segment
//! `depth ± truncation`, see `grid.rs`) but over every masked pixel with a depth in range,
//! before the noise model drops grazing pixels: it is an upper bound, never an underestimate.
//! It stops as soon as the bound passes the caller's limit, so a frame that would allocate
//! millions of blocks costs no more to refuse than one over the limit by one.

use super::grid::{Block, BlockKey, KeyBuild, VoxelMask, BLOCK_SIDE};

/// Seen-free masks allowed for per new band block. The masks of neighbouring band blocks'
/// sweeps overlap, so a frame marks about one per band block in front of a surface; thin
/// parts seen edge-on mark more, which the after-fusion charge then counts.
pub const FREE_MASKS_PER_NEW_BLOCK: usize = 4;
use super::PsdfGrid;
use crate::camera::Frame;
use crate::geometry::Point3;
use std::collections::HashSet;

impl PsdfGrid {
    /// An upper bound on the blocks [`PsdfGrid::integrate`] would allocate for `frame`,
    /// counted up to `limit + 1` at most (any result above `limit` means "too many").
    /// A frame whose buffers do not match its size counts 0: integration rejects it anyway.
    pub fn new_blocks_bound(&self, frame: &Frame, limit: usize) -> usize {
        let k = &frame.intrinsics;
        let (width, height) = (k.width as usize, k.height as usize);
        let depth = &frame.depth.depth_m;
        if depth.len() != width * height {
            return 0;
        }
        let mask = frame
            .mask
            .as_ref()
            .map(|m| &m.object)
            .filter(|m| m.len() == depth.len());
        let config = self.config();
        let trunc = config.truncation_m;
        let block_m = config.voxel_size_m * BLOCK_SIDE as f64;
        let pose = frame.world_from_camera;
        let mut new: HashSet<BlockKey, KeyBuild> = HashSet::default();
        for y in 0..height {
            let mut last: Option<[BlockKey; 2]> = None;
            for x in 0..width {
                let i = y * width + x;
                let d = depth[i] as f64;
                let usable = mask.is_none_or(|m| m[i])
                    && d.is_finite()
                    && d >= config.min_depth_m
                    && d <= config.max_depth_m;
                if !usable {
                    continue;
                }
                let near = pose * k.backproject(x as f64, y as f64, (d - trunc).max(1e-3));
                let far = pose * k.backproject(x as f64, y as f64, d + trunc);
                let lo = block_of(&near.inf(&far), block_m);
                let hi = block_of(&near.sup(&far), block_m);
                if last == Some([lo, hi]) {
                    continue;
                }
                last = Some([lo, hi]);
                for bz in lo[2]..=hi[2] {
                    for by in lo[1]..=hi[1] {
                        for bx in lo[0]..=hi[0] {
                            let key = [bx, by, bz];
                            if self.block(&key).is_none() && new.insert(key) && new.len() > limit {
                                return new.len();
                            }
                        }
                    }
                }
            }
        }
        new.len()
    }

    /// Bytes that one more block adds to [`PsdfGrid::memory_bytes`], rounded up to cover
    /// the growth of the block index (its capacity stays within three times the count), plus
    /// an allowance for the seen-free masks that integration marks in front of the band
    /// ([`FREE_MASKS_PER_NEW_BLOCK`] of them). The masks are an estimate, not a bound: a
    /// caller that must hold a limit charges [`PsdfGrid::memory_bytes`] after fusing as well.
    pub fn bytes_per_new_block(&self) -> usize {
        let block = std::mem::size_of::<Block>() + std::mem::size_of::<Box<Block>>();
        let key = std::mem::size_of::<BlockKey>();
        let bucket = key + std::mem::size_of::<usize>() + 1;
        let free_bucket = key + std::mem::size_of::<VoxelMask>() + 1;
        block + key + 3 * bucket + FREE_MASKS_PER_NEW_BLOCK * 3 * free_bucket
    }
}

/// The block holding point `p` (saturating at the ends of the integer range).
fn block_of(p: &Point3, block_m: f64) -> BlockKey {
    [
        (p.x / block_m).floor() as i32,
        (p.y / block_m).floor() as i32,
        (p.z / block_m).floor() as i32,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{DepthImage, Intrinsics};
    use crate::fusion::FusionConfig;
    use crate::geometry::Isometry3;

    fn flat_frame(width: u32, height: u32, fx: f64, depth_m: f32) -> Frame {
        let intrinsics = Intrinsics {
            width,
            height,
            fx,
            fy: fx,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
        };
        Frame {
            intrinsics,
            depth: DepthImage::from_f32_m(width, height, vec![depth_m; (width * height) as usize])
                .unwrap(),
            mask: None,
            color: None,
            world_from_camera: Isometry3::identity(),
            keypoints_2d: Vec::new(),
        }
    }

    #[test]
    fn the_bound_covers_what_integration_allocates_and_nothing_once_fused() {
        let mut grid = PsdfGrid::new(FusionConfig::default()).unwrap();
        let frame = flat_frame(64, 48, 60.0, 0.5);
        let bound = grid.new_blocks_bound(&frame, usize::MAX);
        let stats = grid.integrate(&frame).unwrap();
        assert!(stats.blocks_allocated > 0);
        assert!(bound >= stats.blocks_allocated, "{bound} < {stats:?}");
        // The same view again allocates nothing new.
        assert_eq!(grid.new_blocks_bound(&frame, usize::MAX), 0);
        let per_block = grid.bytes_per_new_block();
        let held = grid.memory_bytes();
        assert!(
            held <= stats.blocks_allocated * per_block,
            "{held} bytes for {} blocks at {per_block} each",
            stats.blocks_allocated
        );
    }

    #[test]
    fn counting_stops_just_past_the_limit() {
        let grid = PsdfGrid::new(FusionConfig::default()).unwrap();
        // fx = 5 spreads 160×120 pixels over a huge field of view: a wide band.
        let frame = flat_frame(160, 120, 5.0, 1.5);
        assert_eq!(grid.new_blocks_bound(&frame, 100), 101);
        assert_eq!(grid.block_count(), 0);
    }
}
