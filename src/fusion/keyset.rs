//! A set of block keys for one frame's integration: a dense bitmap over the box the frame
//! can reach, with a hash set for keys outside it. Integration inserts tens of thousands of
//! keys per frame (every pixel's band, every band block's sweep towards the camera), nearly
//! all repeats; a dense box turns each into an index computation instead of a hash lookup,
//! and yields the keys already sorted.

use super::grid::{BlockKey, KeyBuild};
use std::collections::HashSet;

/// Largest dense box, in blocks (one byte each): beyond it the set is a plain hash set.
const MAX_DENSE_BLOCKS: i64 = 1 << 22;

/// Block keys, dense over `[lo, hi]` and hashed elsewhere.
pub(super) struct KeySet {
    lo: BlockKey,
    dims: [i64; 3],
    dense: Vec<bool>,
    spill: HashSet<BlockKey, KeyBuild>,
}

impl KeySet {
    /// An empty set, dense over the inclusive box `[lo, hi]` when it is small enough.
    pub(super) fn new(lo: BlockKey, hi: BlockKey) -> Self {
        let dims: [i64; 3] = std::array::from_fn(|a| (hi[a] as i64 - lo[a] as i64 + 1).max(0));
        let volume = dims
            .iter()
            .try_fold(1i64, |acc, &d| acc.checked_mul(d))
            .unwrap_or(i64::MAX);
        let (dims, dense) = if volume <= MAX_DENSE_BLOCKS {
            (dims, vec![false; volume as usize])
        } else {
            ([0; 3], Vec::new())
        };
        KeySet {
            lo,
            dims,
            dense,
            spill: HashSet::default(),
        }
    }

    /// Position of `key` in the dense box, if it lies in it.
    #[inline]
    fn slot(&self, key: &BlockKey) -> Option<usize> {
        let mut index = 0i64;
        for a in (0..3).rev() {
            let offset = key[a] as i64 - self.lo[a] as i64;
            if offset < 0 || offset >= self.dims[a] {
                return None;
            }
            index = index * self.dims[a] + offset;
        }
        Some(index as usize)
    }

    /// Adds `key`.
    #[inline]
    pub(super) fn insert(&mut self, key: BlockKey) {
        match self.slot(&key) {
            Some(i) => self.dense[i] = true,
            None => {
                self.spill.insert(key);
            }
        }
    }

    /// Adds every key of the inclusive box `[lo, hi]`.
    pub(super) fn insert_box(&mut self, lo: BlockKey, hi: BlockKey) {
        for bz in lo[2]..=hi[2] {
            for by in lo[1]..=hi[1] {
                for bx in lo[0]..=hi[0] {
                    self.insert([bx, by, bz]);
                }
            }
        }
    }

    /// Whether `key` was added.
    #[inline]
    pub(super) fn contains(&self, key: &BlockKey) -> bool {
        match self.slot(key) {
            Some(i) => self.dense[i],
            None => self.spill.contains(key),
        }
    }

    /// The keys, sorted lexicographically (x, then y, then z).
    pub(super) fn sorted(&self) -> Vec<BlockKey> {
        let [dx, dy, dz] = self.dims;
        let mut keys = Vec::new();
        for x in 0..dx {
            for y in 0..dy {
                for z in 0..dz {
                    if self.dense[((z * dy + y) * dx + x) as usize] {
                        keys.push([
                            (self.lo[0] as i64 + x) as i32,
                            (self.lo[1] as i64 + y) as i32,
                            (self.lo[2] as i64 + z) as i32,
                        ]);
                    }
                }
            }
        }
        if !self.spill.is_empty() {
            keys.extend(self.spill.iter().copied());
            keys.sort_unstable();
        }
        keys
    }
}

/// Inclusive bounding box of `keys`, `None` for none.
pub(super) fn bounds(keys: impl Iterator<Item = BlockKey>) -> Option<(BlockKey, BlockKey)> {
    keys.fold(None, |acc, k| match acc {
        None => Some((k, k)),
        Some((lo, hi)) => Some((
            std::array::from_fn(|a| lo[a].min(k[a])),
            std::array::from_fn(|a| hi[a].max(k[a])),
        )),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_and_spilled_keys_come_back_sorted_and_unique() {
        let mut set = KeySet::new([-2, -2, -2], [2, 2, 2]);
        let keys = [
            [1, -2, 0],
            [-2, 2, 2],
            [7, 0, 0],
            [1, -2, 0],
            [-9, 3, -4],
            [0, 0, 0],
        ];
        for k in keys {
            set.insert(k);
        }
        assert!(set.contains(&[7, 0, 0]) && set.contains(&[1, -2, 0]));
        assert!(!set.contains(&[1, 1, 1]) && !set.contains(&[8, 0, 0]));
        let mut expected: Vec<BlockKey> = keys.to_vec();
        expected.sort_unstable();
        expected.dedup();
        assert_eq!(set.sorted(), expected);
        // A box too large for the bitmap still holds every key.
        let mut huge = KeySet::new([i32::MIN, i32::MIN, i32::MIN], [i32::MAX; 3]);
        huge.insert_box([0, 0, 0], [1, 1, 0]);
        assert_eq!(
            huge.sorted(),
            vec![[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0]]
        );
    }
}
