//! Projective integration of one frame into the pSDF grid (sec. III-A, eq. 1): σ²_sens per
//! object pixel (`pixels.rs`), allocation of the blocks along the truncation band of those
//! pixels, the Gaussian update of every voxel in them, and the seen-free marking of the
//! blocks in front of the band.
//!
//! Departure from the paper (which patched Open3D's TSDF): voxels are marked seen free up to
//! `free_space_m` in front of the band without an SDF update, so the planner can tell free
//! space from space no camera looked at.

use super::grid::{block_of, Block, BlockKey, IntegrationStats, PsdfGrid, VoxelMask};
use super::grid::{BLOCK_SIDE, MASK_WORDS};
use super::keyset::{bounds, KeySet};
use super::pixels::measure;
use super::updater::Updater;
use super::FusionError;
use crate::camera::{CameraError, Frame};
use crate::geometry::{Point3, Vector3};
use rayon::prelude::*;

impl PsdfGrid {
    /// Fuses one frame (eq. 1): validates it, computes σ²_sens per object pixel, allocates
    /// the blocks along the truncation band of those pixels, then updates every voxel of
    /// every touched block that projects onto a usable pixel.
    pub fn integrate(&mut self, frame: &Frame) -> Result<IntegrationStats, FusionError> {
        frame.validate()?;
        validate_buffers(frame)?;
        let pixels = measure(frame, &self.config);
        let band = self.band_blocks(frame, &pixels.variance_m2, &pixels.rows);
        let mut blocks_allocated = 0;
        let mut touched = vec![false; self.blocks.len()];
        for key in band.sorted() {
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
        let free_blocks_marked = self.mark_free_in_front(frame, &updater, &touched, &band);
        self.frames += 1;
        self.eyes
            .push(Point3::from(frame.world_from_camera.translation.vector));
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
    fn mark_free_in_front(
        &mut self,
        frame: &Frame,
        updater: &Updater,
        touched: &[bool],
        band: &KeySet,
    ) -> usize {
        let reach = self.config.free_space_m;
        if reach <= 0.0 {
            return 0;
        }
        let v = self.config.voxel_size_m;
        let block_m = v * BLOCK_SIDE as f64;
        let eye = Point3::from(frame.world_from_camera.translation.vector);
        let step = 0.5 * block_m;
        let steps = ((reach + self.config.truncation_m) / step).ceil() as usize;
        let touched_keys = || {
            self.keys
                .iter()
                .enumerate()
                .filter(|(slot, _)| touched[*slot])
                .map(|(_, key)| *key)
        };
        // Every swept key lies within the sweep's length (plus the margin) of a band block.
        let Some((lo, hi)) = bounds(touched_keys()) else {
            return 0;
        };
        let pad = (steps as f64 * step / block_m).ceil() as i32 + 2;
        let mut swept = KeySet::new(
            lo.map(|c| c.saturating_sub(pad)),
            hi.map(|c| c.saturating_add(pad)),
        );
        for key in touched_keys() {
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
                swept.insert_box(
                    block_of(&(lo + shift), block_m),
                    block_of(&(hi + shift), block_m),
                );
            }
        }
        let candidates: Vec<BlockKey> = swept
            .sorted()
            .into_iter()
            .filter(|key| !band.contains(key))
            .collect();
        let tiles = updater.depth_tiles(&candidates);
        let marked: Vec<(BlockKey, VoxelMask)> = candidates
            .into_par_iter()
            .filter_map(|key| {
                let mask = updater.free_mask(key, &tiles);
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

    /// The blocks crossed by the segments `depth ± truncation` of every usable pixel;
    /// `rows` is the range of image rows holding one.
    fn band_blocks(&self, frame: &Frame, variance_m2: &[f32], rows: &[usize; 2]) -> KeySet {
        let k = &frame.intrinsics;
        let width = k.width as usize;
        let trunc = self.config.truncation_m;
        let block_m = self.config.voxel_size_m * BLOCK_SIDE as f64;
        let pose = frame.world_from_camera;
        let depth = &frame.depth.depth_m;
        let [y0, y1] = *rows;
        let rows = variance_m2.get(y0 * width..y1 * width).unwrap_or(&[]);
        // Per row, the distinct runs of block boxes; neighbouring pixels nearly always hit
        // the same blocks, so runs are few.
        let ranges: Vec<[BlockKey; 2]> = rows
            .par_chunks(width)
            .enumerate()
            .fold(Vec::new, |mut acc: Vec<[BlockKey; 2]>, (dy, row)| {
                let y = y0 + dy;
                let mut last: Option<[BlockKey; 2]> = None;
                for (x, v) in row.iter().enumerate() {
                    if v.is_nan() {
                        continue;
                    }
                    let d = depth[y * width + x] as f64;
                    let near = pose * k.backproject(x as f64, y as f64, (d - trunc).max(1e-3));
                    let far = pose * k.backproject(x as f64, y as f64, d + trunc);
                    let pair = [
                        block_of(&near.inf(&far), block_m),
                        block_of(&near.sup(&far), block_m),
                    ];
                    if last != Some(pair) {
                        acc.push(pair);
                        last = Some(pair);
                    }
                }
                acc
            })
            .reduce(Vec::new, |mut a, b| {
                a.extend(b);
                a
            });
        let lo = bounds(ranges.iter().map(|r| r[0]));
        let hi = bounds(ranges.iter().map(|r| r[1]));
        let mut set = match (lo, hi) {
            (Some((lo, _)), Some((_, hi))) => KeySet::new(lo, hi),
            _ => KeySet::new([0; 3], [-1; 3]),
        };
        for [lo, hi] in ranges {
            set.insert_box(lo, hi);
        }
        set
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
