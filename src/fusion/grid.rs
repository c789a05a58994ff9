//! The sparse pSDF grid: 8³-voxel blocks in a hash map keyed by block coordinate, allocated
//! only along the truncation band of observed pixels, and the projective integration of one
//! frame with the Gaussian update of eq. 1.
//!
//! Voxel `g = (i, j, k)` (global integer coordinates) samples the signed distance at the
//! world point `g · voxel_size_m`; block `b` holds voxels `8b … 8b + 7` on each axis.

use super::pixels::measure;
use super::{FusionConfig, FusionError};
use crate::camera::{CameraError, Frame};
use crate::geometry::{Point3, Vector3};
use rayon::prelude::*;
use std::collections::{HashMap, HashSet};

/// Voxels along one edge of a block.
pub const BLOCK_SIDE: i32 = 8;
pub(crate) const BLOCK_VOXELS: usize = (BLOCK_SIDE * BLOCK_SIDE * BLOCK_SIDE) as usize;

/// Words of a per-block voxel bit set.
pub(crate) const MASK_WORDS: usize = BLOCK_VOXELS / 64;

/// One bit per voxel of a block, voxel `local_index` at bit `i % 64` of word `i / 64`.
pub(crate) type VoxelMask = [u64; MASK_WORDS];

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

const UNOBSERVED: Voxel = Voxel {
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
    fn new() -> Box<Self> {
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
    config: FusionConfig,
    /// Block storage; indices are stable (blocks are never freed).
    blocks: Vec<Box<Block>>,
    /// Key of each stored block, same order as `blocks`.
    keys: Vec<BlockKey>,
    index: HashMap<BlockKey, usize, KeyBuild>,
    /// Seen-free bits of blocks that hold no SDF (in front of the band), by key.
    free_only: HashMap<BlockKey, VoxelMask, KeyBuild>,
    frames: usize,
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

    /// Fuses one frame (eq. 1): validates it, computes σ²_sens per object pixel, allocates
    /// the blocks along the truncation band of those pixels, then updates every voxel of
    /// every touched block that projects onto a usable pixel.
    pub fn integrate(&mut self, frame: &Frame) -> Result<IntegrationStats, FusionError> {
        frame.validate()?;
        validate_buffers(frame)?;
        let pixels = measure(frame, &self.config);
        let touched_keys = self.band_blocks(frame, &pixels.variance_m2);
        let mut blocks_allocated = 0;
        let mut touched = vec![false; self.blocks.len()];
        for key in touched_keys {
            let slot = match self.index.get(&key) {
                Some(&slot) => slot,
                None => {
                    let slot = self.blocks.len();
                    self.blocks.push(Block::new());
                    self.keys.push(key);
                    self.index.insert(key, slot);
                    touched.push(false);
                    blocks_allocated += 1;
                    slot
                }
            };
            touched[slot] = true;
        }
        let updater = Updater::new(frame, &self.config, &pixels.variance_m2);
        let keys = &self.keys;
        self.blocks
            .par_iter_mut()
            .enumerate()
            .filter(|(slot, _)| touched[*slot])
            .for_each(|(slot, block)| updater.update_block(keys[slot], block));
        let free_blocks_marked = self.mark_free_in_front(frame, &updater, &touched);
        self.frames += 1;
        Ok(IntegrationStats {
            pixels_used: pixels.used,
            pixels_grazing: pixels.grazing,
            pixels_dropped: pixels.dropped,
            blocks_allocated,
            free_blocks_marked,
        })
    }

    /// Marks seen-free voxels in the blocks between this frame's band and the camera, up to
    /// `free_space_m` in front of it, without SDF storage: blocks swept from every touched
    /// block towards the camera (its rays through one 16 mm block are within 2° of each
    /// other at tabletop range, so the sweep covers them). Returns how many blocks outside
    /// this frame's band gained a bit.
    fn mark_free_in_front(&mut self, frame: &Frame, updater: &Updater, touched: &[bool]) -> usize {
        let reach = self.config.free_space_m;
        if reach <= 0.0 {
            return 0;
        }
        let v = self.config.voxel_size_m;
        let block_m = v * BLOCK_SIDE as f64;
        let eye = Point3::from(frame.world_from_camera.translation.vector);
        let step = 0.5 * block_m;
        let steps = ((reach + self.config.truncation_m) / step).ceil() as usize;
        let mut swept: HashSet<BlockKey, KeyBuild> = HashSet::default();
        for (slot, key) in self.keys.iter().enumerate() {
            if !touched[slot] {
                continue;
            }
            // Widened by half a block: the space beside a silhouette, which only rays that
            // missed the object crossed, lies next to the band, not in front of it.
            let margin = 0.5 * block_m;
            let lo = Point3::new(key[0] as f64, key[1] as f64, key[2] as f64) * block_m
                - Vector3::repeat(margin);
            let hi = lo + Vector3::repeat(block_m + 2.0 * margin);
            let towards_eye = (eye - Point3::from((lo.coords + hi.coords) * 0.5))
                .try_normalize(1e-9)
                .unwrap_or_else(Vector3::zeros);
            for k in 0..=steps {
                let shift = towards_eye * (k as f64 * step);
                let (a, b) = (
                    block_of(&(lo + shift), block_m),
                    block_of(&(hi + shift), block_m),
                );
                for bz in a[2]..=b[2] {
                    for by in a[1]..=b[1] {
                        for bx in a[0]..=b[0] {
                            let candidate = [bx, by, bz];
                            let in_band = self
                                .index
                                .get(&candidate)
                                .is_some_and(|&s| touched.get(s).copied().unwrap_or(false));
                            if !in_band {
                                swept.insert(candidate);
                            }
                        }
                    }
                }
            }
        }
        let mut candidates: Vec<BlockKey> = swept.into_iter().collect();
        candidates.sort_unstable();
        let marked: Vec<(BlockKey, VoxelMask)> = candidates
            .into_par_iter()
            .filter_map(|key| {
                let mask = updater.free_mask(key);
                mask.iter().any(|&w| w != 0).then_some((key, mask))
            })
            .collect();
        let count = marked.len();
        for (key, mask) in marked {
            let target = match self.index.get(&key) {
                Some(&slot) => &mut self.blocks[slot].seen_free,
                None => self.free_only.entry(key).or_insert([0; MASK_WORDS]),
            };
            for (t, m) in target.iter_mut().zip(mask) {
                *t |= m;
            }
        }
        count
    }

    /// Sorted, unique keys of the blocks crossed by the segments `depth ± truncation` of
    /// every usable pixel.
    fn band_blocks(&self, frame: &Frame, variance_m2: &[f32]) -> Vec<BlockKey> {
        let k = &frame.intrinsics;
        let width = k.width as usize;
        let trunc = self.config.truncation_m;
        let block_m = self.config.voxel_size_m * BLOCK_SIDE as f64;
        let pose = frame.world_from_camera;
        let depth = &frame.depth.depth_m;
        let keys: HashSet<BlockKey, KeyBuild> = variance_m2
            .par_chunks(width)
            .enumerate()
            .fold(
                HashSet::default,
                |mut acc: HashSet<BlockKey, KeyBuild>, (y, row)| {
                    let mut last: Option<[BlockKey; 2]> = None;
                    for (x, v) in row.iter().enumerate() {
                        if v.is_nan() {
                            continue;
                        }
                        let d = depth[y * width + x] as f64;
                        let near = pose * k.backproject(x as f64, y as f64, (d - trunc).max(1e-3));
                        let far = pose * k.backproject(x as f64, y as f64, d + trunc);
                        let lo = block_of(&near.inf(&far), block_m);
                        let hi = block_of(&near.sup(&far), block_m);
                        // Neighbouring pixels nearly always hit the same blocks: skip repeats
                        // before they reach the set.
                        if last == Some([lo, hi]) {
                            continue;
                        }
                        last = Some([lo, hi]);
                        for bz in lo[2]..=hi[2] {
                            for by in lo[1]..=hi[1] {
                                for bx in lo[0]..=hi[0] {
                                    acc.insert([bx, by, bz]);
                                }
                            }
                        }
                    }
                    acc
                },
            )
            .reduce(HashSet::default, |mut a, b| {
                a.extend(b);
                a
            });
        // Sorted so block slots are assigned in the same order whatever the thread count.
        let mut keys: Vec<BlockKey> = keys.into_iter().collect();
        keys.sort_unstable();
        keys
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

    /// Seeds the grid from an analytic signed distance `sdf_m` over the box `[min, max]`
    /// with a uniform standard deviation `sigma_m`, as if a perfect sensor had observed
    /// every voxel within the truncation band once. For testing and benchmarking the
    /// extraction independently of cameras.
    pub fn fill_from_sdf(
        &mut self,
        min: &Point3,
        max: &Point3,
        sigma_m: f64,
        sdf_m: impl Fn(&Point3) -> f64 + Sync,
    ) -> Result<(), FusionError> {
        if !(min
            .coords
            .iter()
            .chain(max.coords.iter())
            .all(|c| c.is_finite())
            && sigma_m.is_finite()
            && sigma_m > 0.0)
        {
            return Err(FusionError::Config(
                "fill_from_sdf needs a finite box and a positive sigma".into(),
            ));
        }
        let v = self.config.voxel_size_m;
        let block_m = v * BLOCK_SIDE as f64;
        let (lo, hi) = (block_of(min, block_m), block_of(max, block_m));
        let trunc = self.config.truncation_m;
        let mut keys = Vec::new();
        for bz in lo[2]..=hi[2] {
            for by in lo[1]..=hi[1] {
                for bx in lo[0]..=hi[0] {
                    keys.push([bx, by, bz]);
                }
            }
        }
        let filled: Vec<(BlockKey, Box<Block>)> = keys
            .into_par_iter()
            .filter_map(|key| {
                let mut block = Block::new();
                let mut any = false;
                for z in 0..BLOCK_SIDE {
                    for y in 0..BLOCK_SIDE {
                        for x in 0..BLOCK_SIDE {
                            let g = Vector3::new(
                                (key[0] * BLOCK_SIDE + x) as f64,
                                (key[1] * BLOCK_SIDE + y) as f64,
                                (key[2] * BLOCK_SIDE + z) as f64,
                            );
                            let d = sdf_m(&Point3::from(g * v));
                            if d.abs() <= trunc {
                                any = true;
                            }
                            block.voxels[local_index(x, y, z)] = Voxel {
                                mean_m: d.clamp(-trunc, trunc) as f32,
                                variance_m2: (sigma_m * sigma_m) as f32,
                                count: 1,
                            };
                        }
                    }
                }
                any.then_some((key, block))
            })
            .collect();
        for (key, block) in filled {
            match self.index.get(&key) {
                Some(&slot) => self.blocks[slot] = block,
                None => {
                    self.index.insert(key, self.blocks.len());
                    self.blocks.push(block);
                    self.keys.push(key);
                }
            }
        }
        Ok(())
    }
}

/// Checks what `Frame::validate` leaves to the consumer: buffer lengths (the fields are
/// public, so a frame can be built around a wrong-sized vector), an empty mask, and the pose.
fn validate_buffers(frame: &Frame) -> Result<(), FusionError> {
    let k = &frame.intrinsics;
    let expected = k.pixel_count();
    let wrong = |what: &'static str, got: usize| {
        FusionError::Camera(CameraError::BufferSize {
            what,
            got,
            width: k.width,
            height: k.height,
            expected,
        })
    };
    if frame.depth.depth_m.len() != expected {
        return Err(wrong("depth", frame.depth.depth_m.len()));
    }
    if let Some(mask) = &frame.mask {
        if mask.object.len() != expected {
            return Err(wrong("mask", mask.object.len()));
        }
        if !mask.object.iter().any(|&b| b) {
            return Err(FusionError::Camera(CameraError::EmptyMask));
        }
    }
    let pose = &frame.world_from_camera;
    let q = pose.rotation.quaternion();
    let finite = pose.translation.vector.iter().all(|v| v.is_finite())
        && q.coords.iter().all(|v| v.is_finite());
    if !finite {
        return Err(FusionError::BadPose);
    }
    // A `UnitQuaternion` built unchecked can hold any quaternion; its rotation matrix is
    // then not orthonormal and every voxel would be projected wrongly.
    if (q.norm() - 1.0).abs() > 1e-6 {
        return Err(FusionError::NotOrthonormal { norm: q.norm() });
    }
    Ok(())
}

fn block_of(p: &Point3, block_m: f64) -> BlockKey {
    [
        (p.x / block_m).floor() as i32,
        (p.y / block_m).floor() as i32,
        (p.z / block_m).floor() as i32,
    ]
}

/// Everything the per-block update needs from one frame, in f32 camera-space form.
struct Updater<'a> {
    /// Rows of camera_from_world rotation, scaled by the voxel size.
    rotation_voxel: [[f32; 3]; 3],
    translation: [f32; 3],
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    width: i32,
    height: i32,
    truncation_m: f32,
    min_depth_m: f32,
    max_depth_m: f32,
    depth_m: &'a [f32],
    variance_m2: &'a [f32],
}

impl<'a> Updater<'a> {
    fn new(frame: &'a Frame, config: &FusionConfig, variance_m2: &'a [f32]) -> Self {
        let camera_from_world = frame.world_from_camera.inverse();
        let r = camera_from_world.rotation.to_rotation_matrix();
        let m = r.matrix();
        let v = config.voxel_size_m;
        let t = camera_from_world.translation.vector;
        let k = &frame.intrinsics;
        Updater {
            rotation_voxel: [
                [
                    (m[(0, 0)] * v) as f32,
                    (m[(0, 1)] * v) as f32,
                    (m[(0, 2)] * v) as f32,
                ],
                [
                    (m[(1, 0)] * v) as f32,
                    (m[(1, 1)] * v) as f32,
                    (m[(1, 2)] * v) as f32,
                ],
                [
                    (m[(2, 0)] * v) as f32,
                    (m[(2, 1)] * v) as f32,
                    (m[(2, 2)] * v) as f32,
                ],
            ],
            translation: [t.x as f32, t.y as f32, t.z as f32],
            fx: k.fx as f32,
            fy: k.fy as f32,
            cx: k.cx as f32,
            cy: k.cy as f32,
            width: k.width as i32,
            height: k.height as i32,
            truncation_m: config.truncation_m as f32,
            min_depth_m: config.min_depth_m as f32,
            max_depth_m: config.max_depth_m as f32,
            depth_m: &frame.depth.depth_m,
            variance_m2,
        }
    }

    /// Calls `visit(local index, pixel, depth of the pixel, camera z of the voxel)` for every
    /// voxel of block `key` that projects onto a pixel with a depth in range.
    #[inline]
    fn for_each_voxel(&self, key: BlockKey, mut visit: impl FnMut(usize, usize, f32, f32)) {
        let r = &self.rotation_voxel;
        // Camera-frame position of the block's first voxel, in f64 to keep far-from-origin
        // blocks exact, then stepped in f32 (steps are a few millimetres).
        let g0 = [
            (key[0] * BLOCK_SIDE) as f64,
            (key[1] * BLOCK_SIDE) as f64,
            (key[2] * BLOCK_SIDE) as f64,
        ];
        let base: [f32; 3] = std::array::from_fn(|row| {
            (r[row][0] as f64 * g0[0]
                + r[row][1] as f64 * g0[1]
                + r[row][2] as f64 * g0[2]
                + self.translation[row] as f64) as f32
        });
        for z in 0..BLOCK_SIDE {
            for y in 0..BLOCK_SIDE {
                let (zf, yf) = (z as f32, y as f32);
                let row_start: [f32; 3] =
                    std::array::from_fn(|c| base[c] + r[c][1] * yf + r[c][2] * zf);
                for x in 0..BLOCK_SIDE {
                    let xf = x as f32;
                    let pc = [
                        row_start[0] + r[0][0] * xf,
                        row_start[1] + r[1][0] * xf,
                        row_start[2] + r[2][0] * xf,
                    ];
                    if pc[2] <= 1e-4 {
                        continue;
                    }
                    let inv_z = 1.0 / pc[2];
                    let u = (self.fx * pc[0] * inv_z + self.cx).round();
                    let v = (self.fy * pc[1] * inv_z + self.cy).round();
                    if !(u >= 0.0 && v >= 0.0 && u < self.width as f32 && v < self.height as f32) {
                        continue;
                    }
                    let pixel = v as usize * self.width as usize + u as usize;
                    let depth = self.depth_m[pixel];
                    // NaN fails both.
                    if !(depth >= self.min_depth_m && depth <= self.max_depth_m) {
                        continue;
                    }
                    visit(local_index(x, y, z), pixel, depth, pc[2]);
                }
            }
        }
    }

    /// Eq. 1 for every voxel of one block that projects onto a usable pixel; voxels more
    /// than the truncation in front of any measured depth (object or not) are marked seen
    /// free as well.
    fn update_block(&self, key: BlockKey, block: &mut Block) {
        let trunc = self.truncation_m;
        let variance_m2 = self.variance_m2;
        let Block { voxels, seen_free } = block;
        self.for_each_voxel(key, |i, pixel, depth, z| {
            let sdf = depth - z;
            if sdf > trunc {
                seen_free[i / 64] |= 1 << (i % 64);
            }
            let sensor_var = variance_m2[pixel];
            if sensor_var.is_nan() || sdf < -trunc {
                return;
            }
            let measured = sdf.min(trunc);
            let voxel = &mut voxels[i];
            if voxel.count == 0 {
                *voxel = Voxel {
                    mean_m: measured,
                    variance_m2: sensor_var,
                    count: 1,
                };
            } else {
                // Eq. 1: precision-weighted mean, product-over-sum variance.
                let prior = voxel.variance_m2;
                let total = prior + sensor_var;
                voxel.mean_m = (voxel.mean_m * sensor_var + measured * prior) / total;
                voxel.variance_m2 = prior * sensor_var / total;
                voxel.count = voxel.count.saturating_add(1);
            }
        });
    }

    /// The voxels of block `key` more than the truncation in front of a measured depth.
    fn free_mask(&self, key: BlockKey) -> VoxelMask {
        let trunc = self.truncation_m;
        let mut mask = [0u64; MASK_WORDS];
        self.for_each_voxel(key, |i, _, depth, z| {
            if depth - z > trunc {
                mask[i / 64] |= 1 << (i % 64);
            }
        });
        mask
    }
}
