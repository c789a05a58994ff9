//! Seeding the pSDF grid from an analytic signed distance, as if a perfect sensor had
//! observed it: for tests and benchmarks of extraction without cameras (not part of the
//! paper's pipeline).

use super::grid::{block_of, local_index, Block, BlockKey, PsdfGrid, Voxel, BLOCK_SIDE};
use super::FusionError;
use crate::geometry::{Point3, Vector3};
use rayon::prelude::*;

impl PsdfGrid {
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
