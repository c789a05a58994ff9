//! Known, free and unknown space of the pSDF (the three states sec. III-A's grid holds
//! implicitly), exported for the planner as an immutable snapshot.
//!
//! - **Occupied**: a fused voxel whose mean is at or behind the observed surface
//!   (d̄ ≤ 0, within the truncation band);
//! - **Free**: a fused voxel in front of the surface (d̄ > 0), or a voxel a camera ray
//!   crossed more than the truncation in front of a measured depth ("seen free": marked
//!   during integration without an SDF update, so free space is known well beyond a 6 mm
//!   band);
//! - **Unknown**: never seen: occluded, behind the band, or outside every view.
//!
//! A point's state is that of its nearest voxel (voxels sample the lattice `g · voxel_size`).
//! Departure from the paper, which has no notion of unseen space: this is what lets the
//! planner treat space it never saw as possibly solid instead of empty.

use super::grid::{BlockKey, KeyBuild, PsdfGrid, VoxelMask, BLOCK_SIDE};
use crate::geometry::Point3;
use std::collections::HashMap;
use std::sync::Arc;

/// What the cameras established about a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SpaceState {
    /// No camera ray reached it.
    Unknown,
    /// A camera ray crossed it in front of an observed surface.
    Free,
    /// At or behind observed surface, within the truncation band.
    Occupied,
}

/// Per block: which voxels are known (free or occupied), and which of those are occupied.
#[derive(Clone, Copy, PartialEq, Eq)]
struct BlockStates {
    known: VoxelMask,
    occupied: VoxelMask,
}

#[derive(PartialEq)]
struct SpaceData {
    voxel_size_m: f64,
    index: HashMap<BlockKey, u32, KeyBuild>,
    blocks: Vec<BlockStates>,
    /// The cameras' centres of the integrated frames, world frame.
    eyes: Vec<Point3>,
}

/// An immutable, cheaply cloned (shared) map of [`SpaceState`] over the grid's voxels.
#[derive(Clone)]
pub struct SpaceMap {
    data: Arc<SpaceData>,
}

impl PartialEq for SpaceMap {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.data, &other.data) || *self.data == *other.data
    }
}

impl std::fmt::Debug for SpaceMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpaceMap")
            .field("voxel_size_m", &self.data.voxel_size_m)
            .field("blocks", &self.data.blocks.len())
            .field("known_voxels", &self.known_voxels())
            .finish()
    }
}

fn bit(mask: &VoxelMask, i: usize) -> bool {
    (mask[i / 64] >> (i % 64)) & 1 == 1
}

impl SpaceMap {
    /// A map in which nothing was seen: every point is [`SpaceState::Unknown`]. For surfaces
    /// that did not come from cameras (analytic test shapes). A non-finite or non-positive
    /// voxel size is replaced by 1 mm, so the map stays usable.
    pub fn unobserved(voxel_size_m: f64) -> Self {
        let voxel_size_m = if voxel_size_m.is_finite() && voxel_size_m > 0.0 {
            voxel_size_m
        } else {
            0.001
        };
        SpaceMap {
            data: Arc::new(SpaceData {
                voxel_size_m,
                index: HashMap::default(),
                blocks: Vec::new(),
                eyes: Vec::new(),
            }),
        }
    }

    /// Edge length of the voxels the states are held at, metres.
    pub fn voxel_size_m(&self) -> f64 {
        self.data.voxel_size_m
    }

    /// Where the cameras stood that saw this space (one centre per integrated frame, world
    /// frame); empty for a map in which nothing was seen.
    pub fn eyes(&self) -> &[Point3] {
        &self.data.eyes
    }

    /// The state of the voxel nearest to `point_world`; non-finite points are Unknown.
    pub fn state_at(&self, point_world: &Point3) -> SpaceState {
        let v = self.data.voxel_size_m;
        let q = point_world.coords / v;
        // Beyond ±2³⁰ voxels the lattice index would not fit: nothing was seen there.
        if !q.iter().all(|c| c.is_finite() && c.abs() < 1.0e9) {
            return SpaceState::Unknown;
        }
        self.state_of_voxel([q.x.round() as i32, q.y.round() as i32, q.z.round() as i32])
    }

    fn state_of_voxel(&self, g: [i32; 3]) -> SpaceState {
        let key = g.map(|c| c.div_euclid(BLOCK_SIDE));
        let Some(&slot) = self.data.index.get(&key) else {
            return SpaceState::Unknown;
        };
        let block = &self.data.blocks[slot as usize];
        let [x, y, z] = g.map(|c| c.rem_euclid(BLOCK_SIDE));
        let i = (x + BLOCK_SIDE * (y + BLOCK_SIDE * z)) as usize;
        match (bit(&block.known, i), bit(&block.occupied, i)) {
            (false, _) => SpaceState::Unknown,
            (true, false) => SpaceState::Free,
            (true, true) => SpaceState::Occupied,
        }
    }

    /// Fraction of the voxels whose centre lies in the axis-aligned box `[min, max]` (world
    /// frame) that are Unknown; a box holding no voxel centre takes the state of the voxel
    /// nearest its centre (0 or 1). `None` for a non-finite or inverted box. Cost is one
    /// pass over the map's blocks, whatever the box's size.
    pub fn unknown_fraction(&self, min: &Point3, max: &Point3) -> Option<f64> {
        if !(min
            .coords
            .iter()
            .chain(max.coords.iter())
            .all(|c| c.is_finite())
            && min.x <= max.x
            && min.y <= max.y
            && min.z <= max.z)
        {
            return None;
        }
        let v = self.data.voxel_size_m;
        let limit = 1.0e9;
        let lo: [f64; 3] = std::array::from_fn(|a| (min[a] / v).ceil().clamp(-limit, limit));
        let hi: [f64; 3] = std::array::from_fn(|a| (max[a] / v).floor().clamp(-limit, limit));
        if (0..3).any(|a| hi[a] < lo[a]) {
            let centre = Point3::from((min.coords + max.coords) * 0.5);
            return Some(f64::from(u8::from(
                self.state_at(&centre) == SpaceState::Unknown,
            )));
        }
        let lo = lo.map(|c| c as i64);
        let hi = hi.map(|c| c as i64);
        let total: f64 = (0..3).map(|a| (hi[a] - lo[a] + 1) as f64).product();
        let side = BLOCK_SIDE as i64;
        let mut known = 0u64;
        for (key, &slot) in &self.data.index {
            let origin = key.map(|c| c as i64 * side);
            // The block's voxels inside the box, per axis (local coordinates).
            let range: [(i64, i64); 3] = std::array::from_fn(|a| {
                (
                    (lo[a] - origin[a]).max(0),
                    (hi[a] - origin[a]).min(side - 1),
                )
            });
            if range.iter().any(|&(a, b)| b < a) {
                continue;
            }
            let mask = &self.data.blocks[slot as usize].known;
            if range.iter().all(|&(a, b)| a == 0 && b == side - 1) {
                known += mask.iter().map(|w| w.count_ones() as u64).sum::<u64>();
                continue;
            }
            for z in range[2].0..=range[2].1 {
                for y in range[1].0..=range[1].1 {
                    for x in range[0].0..=range[0].1 {
                        let i = (x + side * (y + side * z)) as usize;
                        known += u64::from(bit(mask, i));
                    }
                }
            }
        }
        Some((1.0 - known as f64 / total).clamp(0.0, 1.0))
    }

    /// Number of voxels that are Free or Occupied.
    pub fn known_voxels(&self) -> usize {
        self.data
            .blocks
            .iter()
            .map(|b| {
                b.known
                    .iter()
                    .map(|w| w.count_ones() as usize)
                    .sum::<usize>()
            })
            .sum()
    }

    /// Approximate heap memory held by the map, bytes (shared by every clone).
    pub fn memory_bytes(&self) -> usize {
        let bucket = std::mem::size_of::<BlockKey>() + std::mem::size_of::<u32>() + 1;
        self.data.blocks.len() * std::mem::size_of::<BlockStates>()
            + self.data.index.capacity() * bucket
    }
}

impl PsdfGrid {
    /// A snapshot of the grid's known, free and unknown space.
    pub fn space_map(&self) -> SpaceMap {
        let mut index: HashMap<BlockKey, u32, KeyBuild> = HashMap::default();
        let mut blocks: Vec<BlockStates> = Vec::new();
        // Sorted, so equal grids give equal maps slot for slot.
        for key in self.space_keys() {
            let (known, occupied) = self.block_states(&key);
            if known.iter().all(|&w| w == 0) {
                continue;
            }
            index.insert(key, blocks.len() as u32);
            blocks.push(BlockStates { known, occupied });
        }
        SpaceMap {
            data: Arc::new(SpaceData {
                voxel_size_m: self.config().voxel_size_m,
                index,
                blocks,
                eyes: self.eyes.clone(),
            }),
        }
    }
}
