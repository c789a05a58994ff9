//! The sparse pSDF grid of sec. III-A: 8³-voxel blocks in a hash map keyed by block
//! coordinate, allocated only along the truncation band of observed pixels. Integration
//! (eq. 1) is in `integrate.rs`, the per-voxel projection in `updater.rs`, analytic seeding
//! in `seed.rs`.
//!
//! Voxel `g = (i, j, k)` (global integer coordinates) samples the signed distance at the
//! world point `g · voxel_size_m`; block `b` holds voxels `8b … 8b + 7` on each axis.

use super::{FusionConfig, FusionError};
use crate::geometry::Point3;
use rayon::prelude::*;
use std::collections::HashMap;

/// Voxels along one edge of a block.
pub const BLOCK_SIDE: i32 = 8;
pub(crate) const BLOCK_VOXELS: usize = (BLOCK_SIDE * BLOCK_SIDE * BLOCK_SIDE) as usize;

/// Words of a per-block voxel bit set.
pub(crate) const MASK_WORDS: usize = BLOCK_VOXELS / 64;

/// One bit per voxel of a block, voxel `local_index` at bit `i % 64` of word `i / 64`.
pub(crate) type VoxelMask = [u64; MASK_WORDS];

/// Flag of [`PsdfGrid::block_signs`]: an observed voxel with d̄ < 0.
pub(crate) const SIGN_NEGATIVE: u8 = 1;
/// Flag of [`PsdfGrid::block_signs`]: an observed voxel with d̄ ≥ 0.
pub(crate) const SIGN_POSITIVE: u8 = 2;

/// Integer coordinate of a block.
pub(crate) type BlockKey = [i32; 3];

/// A multiplicative hash for the grid's small integer keys: SipHash (std's default) resists
/// adversarial keys we never see and costs several times more per lookup, which adds up
/// over hundreds of thousands of block and vertex lookups per frame.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct KeyHasher(u64);

impl std::hash::Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(4) {
            let mut word = [0u8; 4];
            word[..chunk.len()].copy_from_slice(chunk);
            self.0 = (self.0.rotate_left(5) ^ u32::from_le_bytes(word) as u64)
                .wrapping_mul(0x517c_c1b7_2722_0a95);
        }
    }
}

/// Builds [`KeyHasher`]s.
pub(crate) type KeyBuild = std::hash::BuildHasherDefault<KeyHasher>;

/// One voxel's Gaussian belief about the signed distance at its centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Voxel {
    /// Mean signed distance d̄, metres (positive in front of the surface).
    pub mean_m: f32,
    /// Its variance σ², m².
    pub variance_m2: f32,
    /// Number of measurements merged; 0 = never observed.
    pub count: u32,
}

pub(super) const UNOBSERVED: Voxel = Voxel {
    mean_m: 0.0,
    variance_m2: 0.0,
    count: 0,
};

/// 512 voxels, x fastest.
pub(crate) struct Block {
    pub voxels: [Voxel; BLOCK_VOXELS],
    /// Voxels a ray crossed more than the truncation in front of a measured depth, bit
    /// `local_index`: free space that has no SDF measurement (its pixel was not an object
    /// pixel, or the voxel lies beyond the band).
    pub seen_free: VoxelMask,
}

impl Block {
    pub(super) fn new() -> Box<Self> {
        Box::new(Block {
            voxels: [UNOBSERVED; BLOCK_VOXELS],
            seen_free: [0; MASK_WORDS],
        })
    }
}

/// Index of local voxel `(x, y, z)` (each in `0..8`) inside a block.
#[inline]
pub(crate) fn local_index(x: i32, y: i32, z: i32) -> usize {
    (x + BLOCK_SIDE * (y + BLOCK_SIDE * z)) as usize
}

/// What one call to [`PsdfGrid::integrate`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IntegrationStats {
    /// Object pixels whose measurement was fused.
    pub pixels_used: usize,
    /// Of `pixels_used`, those seen beyond the noise model's sensor incidence limit
    /// (`max_incidence_rad`): fused with eq. 9's large variance, not dropped.
    pub pixels_grazing: usize,
    /// Object pixels with a depth in range that were not fused: too few object neighbours
    /// to estimate a normal (isolated specks).
    pub pixels_dropped: usize,
    /// Blocks newly allocated by this frame.
    pub blocks_allocated: usize,
    /// Blocks in front of the band whose voxels this frame marked as seen free (no SDF is
    /// stored there, only one bit per voxel).
    pub free_blocks_marked: usize,
}

/// A probabilistic signed distance function on a sparse voxel grid (sec. III-A).
pub struct PsdfGrid {
    pub(super) config: FusionConfig,
    /// Block storage; indices are stable (blocks are never freed).
    pub(super) blocks: Vec<Box<Block>>,
    /// Key of each stored block, same order as `blocks`.
    pub(super) keys: Vec<BlockKey>,
    pub(super) index: HashMap<BlockKey, usize, KeyBuild>,
    /// Seen-free bits of blocks that hold no SDF (in front of the band), by key.
    pub(super) free_only: HashMap<BlockKey, VoxelMask, KeyBuild>,
    pub(super) frames: usize,
    /// Where each integrated frame's camera stood (world frame): the map of known space
    /// says from where it was seen (`SpaceMap::eyes`).
    pub(super) eyes: Vec<crate::geometry::Point3>,
}

impl std::fmt::Debug for PsdfGrid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PsdfGrid")
            .field("config", &self.config)
            .field("blocks", &self.blocks.len())
            .field("frames", &self.frames)
            .finish()
    }
}

impl PsdfGrid {
    /// An empty grid; fails on an invalid configuration.
    pub fn new(config: FusionConfig) -> Result<Self, FusionError> {
        config.validate()?;
        Ok(PsdfGrid {
            config,
            blocks: Vec::new(),
            keys: Vec::new(),
            index: HashMap::default(),
            free_only: HashMap::default(),
            frames: 0,
            eyes: Vec::new(),
        })
    }

    /// The configuration the grid was built with.
    pub fn config(&self) -> &FusionConfig {
        &self.config
    }

    /// Number of frames integrated so far.
    pub fn frames_integrated(&self) -> usize {
        self.frames
    }

    /// Number of allocated 8³ blocks.
    pub fn block_count(&self) -> usize {
        self.blocks.len()
    }

    /// Approximate heap memory held by the grid, bytes.
    pub fn memory_bytes(&self) -> usize {
        let block = std::mem::size_of::<Block>() + std::mem::size_of::<Box<Block>>();
        let key = std::mem::size_of::<BlockKey>();
        // The hash map stores key + index per bucket at a load factor of at most 7/8.
        let bucket = key + std::mem::size_of::<usize>() + 1;
        let free_bucket = key + std::mem::size_of::<VoxelMask>() + 1;
        self.blocks.len() * (block + key)
            + self.index.capacity() * bucket
            + self.free_only.capacity() * free_bucket
    }

    /// The voxel at global coordinate `g`, if its block exists.
    pub(crate) fn voxel(&self, g: [i32; 3]) -> Option<&Voxel> {
        let key = [
            g[0].div_euclid(BLOCK_SIDE),
            g[1].div_euclid(BLOCK_SIDE),
            g[2].div_euclid(BLOCK_SIDE),
        ];
        let block = &self.blocks[*self.index.get(&key)?];
        Some(
            &block.voxels[local_index(
                g[0].rem_euclid(BLOCK_SIDE),
                g[1].rem_euclid(BLOCK_SIDE),
                g[2].rem_euclid(BLOCK_SIDE),
            )],
        )
    }

    /// Every key holding an SDF block or seen-free bits, sorted.
    pub(crate) fn space_keys(&self) -> Vec<BlockKey> {
        let mut keys: Vec<BlockKey> = self
            .keys
            .iter()
            .chain(self.free_only.keys())
            .copied()
            .collect();
        keys.sort_unstable();
        keys.dedup();
        keys
    }

    /// Known voxels (fused, or seen free) and occupied voxels (fused with d̄ ≤ 0) of block
    /// `key`, one bit each; a fused voxel's state comes from its SDF, whatever the bits say.
    pub(crate) fn block_states(&self, key: &BlockKey) -> (VoxelMask, VoxelMask) {
        let mut known = self.free_only.get(key).copied().unwrap_or([0; MASK_WORDS]);
        let mut occupied = [0u64; MASK_WORDS];
        if let Some(block) = self.block(key) {
            for (w, word) in known.iter_mut().enumerate() {
                *word |= block.seen_free[w];
            }
            for (i, voxel) in block.voxels.iter().enumerate() {
                if voxel.count > 0 {
                    known[i / 64] |= 1 << (i % 64);
                    if voxel.mean_m <= 0.0 {
                        occupied[i / 64] |= 1 << (i % 64);
                    }
                }
            }
        }
        (known, occupied)
    }

    /// Slot of the block stored under `key` (its index in block order).
    pub(crate) fn slot(&self, key: &BlockKey) -> Option<usize> {
        self.index.get(key).copied()
    }

    /// Per block slot, which signs its observed voxels' means take: [`SIGN_NEGATIVE`]
    /// (d̄ < 0) and [`SIGN_POSITIVE`] (d̄ ≥ 0), or'ed.
    pub(crate) fn block_signs(&self) -> Vec<u8> {
        self.blocks
            .par_iter()
            .map(|block| {
                block
                    .voxels
                    .iter()
                    .filter(|v| v.count > 0)
                    .fold(0u8, |acc, v| {
                        acc | if v.mean_m < 0.0 {
                            SIGN_NEGATIVE
                        } else {
                            SIGN_POSITIVE
                        }
                    })
            })
            .collect()
    }

    /// The block stored under `key`.
    pub(crate) fn block(&self, key: &BlockKey) -> Option<&Block> {
        self.index.get(key).map(|&slot| &*self.blocks[slot])
    }

    /// All block keys, sorted (a deterministic traversal order).
    pub(crate) fn sorted_keys(&self) -> Vec<BlockKey> {
        let mut keys = self.keys.clone();
        keys.sort_unstable();
        keys
    }
}

/// The block holding point `p`.
pub(crate) fn block_of(p: &Point3, block_m: f64) -> BlockKey {
    [
        (p.x / block_m).floor() as i32,
        (p.y / block_m).floor() as i32,
        (p.z / block_m).floor() as i32,
    ]
}
