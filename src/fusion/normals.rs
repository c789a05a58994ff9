//! Surface normals from the fused field (sec. III-A's surface, read by eq. 3's friction
//! cone): a weighted least-squares fit of a linear signed distance
//! `d(x) ≈ d₀ + ∇d · (x − p)` to the voxels within a few voxels of the point, each voxel
//! weighted by a smooth distance kernel and by `1/c` (its fused σ) once `c` exceeds a voxel,
//! so poorly observed voxels (grazing views) barely move the normal. The normal is
//! `∇d / |∇d|`.
//!
//! Departure from the paper, which takes the normal of the reconstruction as given: the
//! gradient of a single trilinear cell differences eight voxels a voxel apart, so the depth
//! noise of eq. 7–9 (comparable to a voxel at 50–70° incidence) turns it by tens of degrees.
//! The fit averages over the ≈ 60 voxels of a ball of [`FIT_RADIUS_VOXELS`] instead.
//!
//! Voxels whose mean sits at the truncation (`|d̄| ≥ CLAMP_FRACTION · truncation`) are left
//! out: free space is clamped to `+truncation`, which is not linear in the distance.
//!
//! Why `1/c` is capped at one voxel: below that the fused σ mostly counts how many views saw
//! the voxel, not how far its mean is from the truth (the residual is then the grid's, a
//! fraction of a voxel). An uncapped `1/c` lets the few most-viewed voxels outweigh the rest
//! of the ball, which on the sim's classes made the median error worse or no better on every
//! class; the cap still keeps grazing-only voxels, σ of centimetres, nearly out of the fit.

use super::grid::{local_index, Block, BlockKey, PsdfGrid, BLOCK_SIDE};
use crate::geometry::{Point3, Vector3};
use nalgebra::{Matrix4, Vector4};

/// Radius of the fitted ball, voxels (6 mm at 2 mm voxels): ≈ 110 voxels, of which the
/// unclamped band keeps about half, average the sensor noise; a smaller ball (2 voxels)
/// doubled the median error, a larger one (3.5) bent the normals of 6 mm shafts.
pub(crate) const FIT_RADIUS_VOXELS: f64 = 3.0;

/// Voxels farther than this behind the point, along the first fit's normal, are left out of
/// the refit: past fusion's shallow band behind a surface (1.5 voxels) they can only hold
/// the field of the wall's other face. On the YCB mug (a 3–4 mm wall seen from outside and,
/// through its opening, from inside) the median error fell from 8.4° to 7.3°; one voxel gave
/// 6.8° there but bent the shafts and handles by 0.2–0.3°.
const FAR_SIDE_VOXELS: f64 = 1.5;

/// Voxels whose |d̄| is at least this fraction of the truncation are not fitted.
const CLAMP_FRACTION: f32 = 0.95;

/// Fewest voxels a fit needs (four unknowns, and noise to average).
const MIN_VOXELS: usize = 10;

/// A voxel taking part in the fit: offset from the point (m), mean (m), weight.
#[derive(Clone, Copy)]
struct Sample {
    offset_m: Vector3,
    mean_m: f64,
    weight: f64,
}

impl PsdfGrid {
    /// The unit outward normal at `p` from the weighted fit of the field, or `None` where
    /// too few observed voxels surround it or the fit is degenerate.
    pub(crate) fn fitted_normal(&self, p: &Point3) -> Option<Vector3> {
        let samples = self.fit_samples(p);
        let (_, gradient) = solve(&samples)?;
        let first = gradient.try_normalize(1e-9)?;
        // A thin wall seen from both sides (a mug's, through its opening) puts the far
        // face's field in the ball: refit on this side of the wall only.
        let behind_m = -FAR_SIDE_VOXELS * self.config().voxel_size_m;
        let near: Vec<Sample> = samples
            .iter()
            .filter(|s| s.offset_m.dot(&first) >= behind_m)
            .copied()
            .collect();
        if near.len() == samples.len() {
            return Some(first);
        }
        match solve(&near) {
            Some((_, refit)) => refit.try_normalize(1e-9).or(Some(first)),
            None => Some(first),
        }
    }

    /// Observed, unclamped voxels within [`FIT_RADIUS_VOXELS`] of `p`, weighted.
    fn fit_samples(&self, p: &Point3) -> Vec<Sample> {
        let v = self.config().voxel_size_m;
        let trunc = self.config().truncation_m as f32;
        let q = p.coords / v;
        let r = FIT_RADIUS_VOXELS;
        let lo = [
            (q.x - r).ceil() as i32,
            (q.y - r).ceil() as i32,
            (q.z - r).ceil() as i32,
        ];
        let hi = [
            (q.x + r).floor() as i32,
            (q.y + r).floor() as i32,
            (q.z + r).floor() as i32,
        ];
        // The ball spans at most two blocks per axis: look each block up once.
        let block_lo: BlockKey = lo.map(|c| c.div_euclid(BLOCK_SIDE));
        let blocks: [Option<&Block>; 8] = std::array::from_fn(|c| {
            self.block(&[
                block_lo[0] + (c & 1) as i32,
                block_lo[1] + ((c >> 1) & 1) as i32,
                block_lo[2] + ((c >> 2) & 1) as i32,
            ])
        });
        let r2 = r * r;
        // Gaussian kernel with σ = radius / 2: the rim of the ball weighs e⁻² of the centre.
        let kernel_scale = 2.0 / r2;
        let mut samples = Vec::with_capacity(64);
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                // Only the x span of the ball's chord on this row (widened by a voxel, so
                // the exact test below decides the rim as before).
                let (oy, oz) = (y as f64 - q.y, z as f64 - q.z);
                let rest = r2 - (oy * oy + oz * oz);
                if rest < -1.0 {
                    continue;
                }
                let half = rest.max(0.0).sqrt();
                // Truncation, two voxels wide of the floor and ceiling either way.
                let x_lo = lo[0].max((q.x - half) as i32 - 2);
                let x_hi = hi[0].min((q.x + half) as i32 + 2);
                for x in x_lo..=x_hi {
                    let offset = Vector3::new(x as f64 - q.x, y as f64 - q.y, z as f64 - q.z);
                    let d2 = offset.norm_squared();
                    if d2 > r2 {
                        continue;
                    }
                    let g = [x, y, z];
                    let b: [i32; 3] = std::array::from_fn(|a| g[a].div_euclid(BLOCK_SIDE));
                    let slot =
                        (b[0] - block_lo[0]) + 2 * (b[1] - block_lo[1]) + 4 * (b[2] - block_lo[2]);
                    let Some(block) = usize::try_from(slot)
                        .ok()
                        .and_then(|s| blocks.get(s).copied().flatten())
                    else {
                        continue;
                    };
                    let voxel = &block.voxels[local_index(
                        x.rem_euclid(BLOCK_SIDE),
                        y.rem_euclid(BLOCK_SIDE),
                        z.rem_euclid(BLOCK_SIDE),
                    )];
                    if voxel.count == 0 || voxel.mean_m.abs() >= CLAMP_FRACTION * trunc {
                        continue;
                    }
                    let sigma = (voxel.variance_m2 as f64).max(0.0).sqrt();
                    samples.push(Sample {
                        offset_m: offset * v,
                        mean_m: voxel.mean_m as f64,
                        weight: (-kernel_scale * d2).exp() * confidence(sigma, v),
                    });
                }
            }
        }
        samples
    }
}

/// `1/c` relative to one voxel, capped at 1 (see the module header).
fn confidence(sigma_m: f64, voxel_m: f64) -> f64 {
    if sigma_m > voxel_m {
        voxel_m / sigma_m
    } else {
        1.0
    }
}

/// Weighted least squares for `(d₀, ∇d)`; `None` when under-determined.
fn solve(samples: &[Sample]) -> Option<(f64, Vector3)> {
    if samples.len() < MIN_VOXELS {
        return None;
    }
    // Only the lower triangle: the Cholesky factorisation reads nothing else. Each entry
    // is summed as (w·rᵢ)·rⱼ, the order of the full outer product, so the fit is the same.
    let mut normal_matrix = Matrix4::<f64>::zeros();
    let mut rhs = Vector4::<f64>::zeros();
    for s in samples {
        let row = [1.0, s.offset_m.x, s.offset_m.y, s.offset_m.z];
        for i in 0..4 {
            let weighted = s.weight * row[i];
            for j in 0..=i {
                normal_matrix[(i, j)] += weighted * row[j];
            }
        }
        rhs += s.weight * s.mean_m * Vector4::from(row);
    }
    let solution = normal_matrix.cholesky()?.solve(&rhs);
    solution.iter().all(|c| c.is_finite()).then(|| {
        (
            solution[0],
            Vector3::new(solution[1], solution[2], solution[3]),
        )
    })
}

#[cfg(test)]
mod tests {
    use crate::fusion::{FusionConfig, PsdfGrid};
    use crate::geometry::{Point3, Vector3};

    #[test]
    fn fitted_normals_of_an_exact_sphere_are_radial() {
        let centre = Point3::new(0.0113, -0.0069, 0.0207);
        let radius = 0.02;
        let mut grid = PsdfGrid::new(FusionConfig::default()).unwrap();
        let reach = Vector3::repeat(radius + 0.01);
        grid.fill_from_sdf(&(centre - reach), &(centre + reach), 0.0005, |p| {
            (p - centre).norm() - radius
        })
        .unwrap();
        let mut worst_deg: f64 = 0.0;
        for k in 0..200 {
            // A spiral of directions over the whole sphere.
            let z = -1.0 + (k as f64 + 0.5) / 100.0;
            let a = k as f64 * 2.399963;
            let radial = Vector3::new(
                (1.0 - z * z).sqrt() * a.cos(),
                (1.0 - z * z).sqrt() * a.sin(),
                z,
            );
            let n = grid.fitted_normal(&(centre + radial * radius)).unwrap();
            worst_deg = worst_deg.max(n.dot(&radial).clamp(-1.0, 1.0).acos().to_degrees());
        }
        assert!(worst_deg < 1.0, "worst normal error {worst_deg:.2}°");
        // Nothing observed, nothing fitted.
        assert!(grid.fitted_normal(&(centre + Vector3::x() * 0.5)).is_none());
    }

    /// A 3.5 mm wall whose inner face is tilted 10° against the outer one (a mug's wall near
    /// its handle): the ball around an outer point reaches past the inner face, whose field
    /// must not bend the outer normal.
    #[test]
    fn a_thin_walls_far_face_does_not_bend_the_normal() {
        let thickness_m = 0.0035;
        let tilt = 10f64.to_radians();
        let inner_normal = Vector3::new(-tilt.cos(), tilt.sin(), 0.0);
        let inner_point = Point3::new(-thickness_m, 0.0, 0.0);
        let mut grid = PsdfGrid::new(FusionConfig::default()).unwrap();
        let reach = Vector3::repeat(0.012);
        let origin = Point3::origin();
        grid.fill_from_sdf(&(origin - reach), &(origin + reach), 0.0005, |p| {
            let outer = p.x;
            let inner = inner_normal.dot(&(p - inner_point));
            outer.max(inner)
        })
        .unwrap();
        let p = Point3::new(0.0, 0.0011, -0.0007);
        let off_deg = |n: Vector3| n.dot(&Vector3::x()).clamp(-1.0, 1.0).acos().to_degrees();
        let (_, one_pass) = super::solve(&grid.fit_samples(&p)).unwrap();
        let one_pass_deg = off_deg(one_pass.normalize());
        let refit_deg = off_deg(grid.fitted_normal(&p).unwrap());
        // One pass: 5.6°; the refit: 3.1° (the wall's own inside, within the shallow band,
        // still holds the inner face's negative field).
        assert!(
            refit_deg < 4.0 && refit_deg + 2.0 < one_pass_deg,
            "outer normal {refit_deg:.2}° off after the refit, {one_pass_deg:.2}° in one pass"
        );
    }
}
