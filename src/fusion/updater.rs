//! The per-voxel projection of integration (sec. III-A, eq. 1): a block's voxels are carried
//! into the camera frame in f32, projected to their pixel, and updated with the pixel's
//! measurement; the same projection gives the seen-free bits in front of the band.

use super::grid::{local_index, Block, BlockKey, Voxel, VoxelMask, BLOCK_SIDE, MASK_WORDS};
use super::FusionConfig;
use crate::camera::Frame;
use rayon::prelude::*;

/// The band a measurement updates behind its surface is at least this many voxels deep, so
/// marching cubes always finds the zero crossing between two updated voxels.
///
/// Departure from the symmetric `±truncation` band of eq. 1's usual implementations (Open3D's
/// among them): a view's band behind a thin wall (a cup's wall seen from inside, a spoon's
/// bowl) reaches through it into the free space on the far side and drags that side's zero
/// crossing outward, by up to the truncation minus the wall's thickness. On the YCB mug the
/// symmetric 6 mm band put a third of the observed points 2–5 mm outside the true wall, with
/// exact depth as well as with noise.
const BEHIND_MIN_VOXELS: f32 = 1.5;

/// … and this many of the pixel's depth standard deviations (eq. 9) deep, up to the
/// truncation: a grazing pixel's noise spans more than the minimum band.
const BEHIND_SIGMAS: f32 = 3.0;

/// Everything the per-block update needs from one frame, in f32 camera-space form.
pub(super) struct Updater<'a> {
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
    /// Voxel edge, metres.
    voxel_m: f32,
    min_depth_m: f32,
    max_depth_m: f32,
    depth_m: &'a [f32],
    variance_m2: &'a [f32],
}

impl<'a> Updater<'a> {
    pub(super) fn new(frame: &'a Frame, config: &FusionConfig, variance_m2: &'a [f32]) -> Self {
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
            voxel_m: v as f32,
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
                    // Nearest pixel: truncating u + ½ rounds (the negative side is
                    // rejected first), without a call to libm's roundf per voxel.
                    let u = self.fx * pc[0] * inv_z + self.cx + 0.5;
                    let v = self.fy * pc[1] * inv_z + self.cy + 0.5;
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

    /// Eq. 1 for every voxel of one block that projects onto a usable pixel, from the
    /// truncation in front of the measured depth to the behind band ([`BEHIND_MIN_VOXELS`],
    /// [`BEHIND_SIGMAS`]) after it; voxels more than the truncation in front of any measured
    /// depth (object or not) are marked seen free as well.
    pub(super) fn update_block(&self, key: BlockKey, block: &mut Block) {
        let trunc = self.truncation_m;
        let variance_m2 = self.variance_m2;
        let min_behind_m = BEHIND_MIN_VOXELS * self.voxel_m;
        // A band at least as deep as the measurement's own noise: a shallower one would drop
        // the far tail of a noisy pixel's errors and bias the mean toward the camera.
        let behind_m = |var: f32| (BEHIND_SIGMAS * var.sqrt()).clamp(min_behind_m, trunc);
        let Block { voxels, seen_free } = block;
        self.for_each_voxel(key, |i, pixel, depth, z| {
            let sdf = depth - z;
            if sdf > trunc {
                seen_free[i / 64] |= 1 << (i % 64);
            }
            let sensor_var = variance_m2[pixel];
            if sensor_var.is_nan() || sdf < -behind_m(sensor_var) {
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
    /// Most blocks in front of the band are decided whole from `tiles` (every voxel free, or
    /// none); only the rest project voxel by voxel. The whole-block tests are conservative,
    /// so the mask is the one the voxel-by-voxel test gives.
    pub(super) fn free_mask(&self, key: BlockKey, tiles: &DepthTiles) -> VoxelMask {
        match self.decide_whole(key, tiles) {
            Some(true) => return [u64::MAX; MASK_WORDS],
            Some(false) => return [0; MASK_WORDS],
            None => {}
        }
        let trunc = self.truncation_m;
        let mut mask = [0u64; MASK_WORDS];
        self.for_each_voxel(key, |i, _, depth, z| {
            if depth - z > trunc {
                mask[i / 64] |= 1 << (i % 64);
            }
        });
        mask
    }

    /// Camera-frame depth range and pixel rectangle `[u0, v0, u1, v1]` (inclusive, not
    /// clipped) that every voxel of block `key` lies in; `None` when a corner is not in
    /// front of the camera.
    fn footprint(&self, key: BlockKey) -> Option<([f64; 2], [i64; 4])> {
        let r = &self.rotation_voxel;
        let (mut z_range, mut u_range, mut v_range) = (
            [f64::MAX, f64::MIN],
            [f64::MAX, f64::MIN],
            [f64::MAX, f64::MIN],
        );
        for c in 0..8 {
            let g = [
                (key[0] * BLOCK_SIDE + (BLOCK_SIDE - 1) * (c & 1)) as f64,
                (key[1] * BLOCK_SIDE + (BLOCK_SIDE - 1) * ((c >> 1) & 1)) as f64,
                (key[2] * BLOCK_SIDE + (BLOCK_SIDE - 1) * ((c >> 2) & 1)) as f64,
            ];
            let pc: [f64; 3] = std::array::from_fn(|row| {
                r[row][0] as f64 * g[0]
                    + r[row][1] as f64 * g[1]
                    + r[row][2] as f64 * g[2]
                    + self.translation[row] as f64
            });
            if pc[2] <= 2e-4 {
                return None;
            }
            let u = self.fx as f64 * pc[0] / pc[2] + self.cx as f64;
            let v = self.fy as f64 * pc[1] / pc[2] + self.cy as f64;
            for (range, value) in [(&mut z_range, pc[2]), (&mut u_range, u), (&mut v_range, v)] {
                range[0] = range[0].min(value);
                range[1] = range[1].max(value);
            }
        }
        // A box projects inside the hull of its projected corners; a pixel of slack covers
        // the rounding of the voxels' own (f32) projections.
        let rect = [
            u_range[0].floor() as i64 - 1,
            v_range[0].floor() as i64 - 1,
            u_range[1].ceil() as i64 + 1,
            v_range[1].ceil() as i64 + 1,
        ];
        Some((z_range, rect))
    }

    /// `Some(true)` when every voxel of block `key` is seen free, `Some(false)` when none
    /// is, `None` when the tiles cannot tell.
    fn decide_whole(&self, key: BlockKey, tiles: &DepthTiles) -> Option<bool> {
        // Slack for the f32 stepping of the voxel-by-voxel test.
        const SLACK_M: f64 = 5e-5;
        let (z, rect) = self.footprint(key)?;
        let (w, h) = (self.width as i64, self.height as i64);
        let clipped = [
            rect[0].max(0),
            rect[1].max(0),
            rect[2].min(w - 1),
            rect[3].min(h - 1),
        ];
        if clipped[0] > clipped[2] || clipped[1] > clipped[3] {
            return Some(false);
        }
        let inside = clipped == rect;
        let summary = tiles.summary(clipped)?;
        let trunc = self.truncation_m as f64;
        if summary.max_m as f64 - z[0] <= trunc - SLACK_M {
            return Some(false);
        }
        if inside && summary.full && summary.min_m as f64 - z[1] > trunc + SLACK_M {
            return Some(true);
        }
        None
    }

    /// Depth tiles over the pixels the blocks `keys` project onto.
    pub(super) fn depth_tiles(&self, keys: &[BlockKey]) -> DepthTiles {
        let (w, h) = (self.width as i64, self.height as i64);
        let mut area = [i64::MAX, i64::MAX, i64::MIN, i64::MIN];
        for key in keys {
            let Some((_, rect)) = self.footprint(*key) else {
                continue;
            };
            area = [
                area[0].min(rect[0].max(0)),
                area[1].min(rect[1].max(0)),
                area[2].max(rect[2].min(w - 1)),
                area[3].max(rect[3].min(h - 1)),
            ];
        }
        DepthTiles::build(self, area)
    }
}

/// Pixels along one side of a depth tile.
const TILE_PX: usize = 8;

/// What a rectangle of tiles holds.
pub(super) struct TileSummary {
    /// Smallest usable depth, metres (+∞ when none).
    min_m: f32,
    /// Largest usable depth, metres (−∞ when none).
    max_m: f32,
    /// Every pixel of the tiles has a usable depth.
    full: bool,
}

/// Minimum and maximum of the usable depths (within the depth range, any pixel, object or
/// not) over square tiles of a rectangle of the frame: enough to decide most blocks in front
/// of the band whole.
pub(super) struct DepthTiles {
    /// Pixel of the first tile's corner.
    origin: [usize; 2],
    /// Tiles per row and column.
    count: [usize; 2],
    tiles: Vec<TileSummary>,
}

impl DepthTiles {
    /// Tiles covering the inclusive pixel rectangle `area` (clipped to the frame; an empty
    /// rectangle gives no tiles).
    fn build(updater: &Updater, area: [i64; 4]) -> Self {
        let (w, h) = (updater.width as usize, updater.height as usize);
        if area[0] > area[2] || area[1] > area[3] {
            return DepthTiles {
                origin: [0, 0],
                count: [0, 0],
                tiles: Vec::new(),
            };
        }
        let origin = [
            area[0] as usize / TILE_PX * TILE_PX,
            area[1] as usize / TILE_PX * TILE_PX,
        ];
        let end = [(area[2] as usize + 1).min(w), (area[3] as usize + 1).min(h)];
        let count = [
            (end[0] - origin[0]).div_ceil(TILE_PX),
            (end[1] - origin[1]).div_ceil(TILE_PX),
        ];
        let (lo, hi) = (updater.min_depth_m, updater.max_depth_m);
        let depth = updater.depth_m;
        let tiles: Vec<TileSummary> = (0..count[1])
            .into_par_iter()
            .flat_map_iter(|ty| {
                let y_lo = origin[1] + ty * TILE_PX;
                let y_hi = (y_lo + TILE_PX).min(end[1]);
                (0..count[0]).map(move |tx| {
                    let x_lo = origin[0] + tx * TILE_PX;
                    let x_hi = (x_lo + TILE_PX).min(end[0]);
                    let mut tile = TileSummary {
                        min_m: f32::INFINITY,
                        max_m: f32::NEG_INFINITY,
                        full: true,
                    };
                    for y in y_lo..y_hi {
                        for &d in &depth[y * w + x_lo..y * w + x_hi] {
                            // NaN fails both.
                            if d >= lo && d <= hi {
                                tile.min_m = tile.min_m.min(d);
                                tile.max_m = tile.max_m.max(d);
                            } else {
                                tile.full = false;
                            }
                        }
                    }
                    tile
                })
            })
            .collect();
        DepthTiles {
            origin,
            count,
            tiles,
        }
    }

    /// The tiles over the inclusive pixel rectangle `rect` (inside the frame), `None` when
    /// it reaches beyond the tiles built.
    fn summary(&self, rect: [i64; 4]) -> Option<TileSummary> {
        let tile = |p: i64, axis: usize| -> Option<usize> {
            let offset = usize::try_from(p).ok()?.checked_sub(self.origin[axis])? / TILE_PX;
            (offset < self.count[axis]).then_some(offset)
        };
        let (tx0, ty0, tx1, ty1) = (
            tile(rect[0], 0)?,
            tile(rect[1], 1)?,
            tile(rect[2], 0)?,
            tile(rect[3], 1)?,
        );
        let mut out = TileSummary {
            min_m: f32::INFINITY,
            max_m: f32::NEG_INFINITY,
            full: true,
        };
        for ty in ty0..=ty1 {
            for t in &self.tiles[ty * self.count[0] + tx0..=ty * self.count[0] + tx1] {
                out.min_m = out.min_m.min(t.min_m);
                out.max_m = out.max_m.max(t.max_m);
                out.full &= t.full;
            }
        }
        Some(out)
    }
}
