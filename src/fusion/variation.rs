//! Surface variation `u_i` of eq. 4 (sec. III-B, criterion P2) for the extracted point
//! cloud: `λ₀ / (λ₀ + λ₁ + λ₂)` of the covariance of each point's k nearest neighbours (the
//! point itself included), the same quantity as [`crate::geometry::variation`].
//!
//! What differs is how it is computed, not what: the sampled surface has a known, nearly
//! uniform density, so the k nearest neighbours come from a dense grid of cells about one
//! neighbourhood radius wide (the point's own cell and the 26 around it nearly always hold
//! them; the search widens ring by ring until the k-th distance is provably final, so the
//! neighbours are exactly the kd-tree's), and the smallest eigenvalue of the 3×3 covariance
//! comes in closed form (the trigonometric solution of its characteristic cubic) instead of
//! by iteration.

use crate::geometry::Point3;
use rayon::prelude::*;

/// Largest number of cells the grid may have; a sparser cloud gets wider cells.
const MAX_CELLS: usize = 1 << 21;

/// Points sorted by cell of a dense grid over their bounding box.
struct CellGrid {
    origin: [f64; 3],
    cell_m: f64,
    dims: [usize; 3],
    /// `start[c] .. start[c + 1]` indexes `points` for cell `c` (x fastest).
    start: Vec<u32>,
    /// Positions, in cell order.
    points: Vec<[f64; 3]>,
}

impl CellGrid {
    /// The grid of the finite `points` with cells of about `cell_m`; `None` for no points.
    fn new(points: &[Point3], cell_m: f64) -> Option<Self> {
        let finite: Vec<[f64; 3]> = points
            .iter()
            .filter(|p| p.coords.iter().all(|c| c.is_finite()))
            .map(|p| [p.x, p.y, p.z])
            .collect();
        let first = *finite.first()?;
        let (mut lo, mut hi) = (first, first);
        for p in &finite {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let mut cell_m = if cell_m.is_finite() && cell_m > 0.0 {
            cell_m
        } else {
            1e-3
        };
        let dims_for = |cell: f64| -> [usize; 3] {
            std::array::from_fn(|a| (((hi[a] - lo[a]) / cell).floor() as usize).saturating_add(1))
        };
        let mut dims = dims_for(cell_m);
        while dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .is_none_or(|n| n > MAX_CELLS)
        {
            cell_m *= 2.0;
            dims = dims_for(cell_m);
        }
        let cell_of = |p: &[f64; 3]| -> usize {
            let c: [usize; 3] = std::array::from_fn(|a| {
                (((p[a] - lo[a]) / cell_m).floor() as usize).min(dims[a] - 1)
            });
            c[0] + dims[0] * (c[1] + dims[1] * c[2])
        };
        let cells = dims[0] * dims[1] * dims[2];
        let mut start = vec![0u32; cells + 1];
        let owner: Vec<usize> = finite.iter().map(cell_of).collect();
        for &c in &owner {
            start[c + 1] += 1;
        }
        for c in 0..cells {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut sorted = vec![[0.0; 3]; finite.len()];
        for (p, &c) in finite.iter().zip(&owner) {
            sorted[fill[c] as usize] = *p;
            fill[c] += 1;
        }
        Some(CellGrid {
            origin: lo,
            cell_m,
            dims,
            start,
            points: sorted,
        })
    }

    /// The `k` nearest points to `p` (squared distances and positions), nearest first.
    fn k_nearest(&self, p: &[f64; 3], k: usize, out: &mut Vec<(f64, [f64; 3])>) {
        out.clear();
        let k = k.min(self.points.len());
        if k == 0 {
            return;
        }
        let cell: [i64; 3] = std::array::from_fn(|a| {
            (((p[a] - self.origin[a]) / self.cell_m).floor() as i64)
                .clamp(0, self.dims[a] as i64 - 1)
        });
        let mut ring = 0i64;
        loop {
            self.visit_ring(cell, ring, p, k, out);
            // Every point not yet visited lies outside the cube of rings 0..=ring, at least
            // this far from p.
            let clearance = (0..3)
                .map(|a| {
                    let low = (cell[a] - ring) as f64 * self.cell_m + self.origin[a];
                    let high = (cell[a] + ring + 1) as f64 * self.cell_m + self.origin[a];
                    (p[a] - low).min(high - p[a])
                })
                .fold(f64::INFINITY, f64::min);
            let done_everywhere =
                (0..3).all(|a| cell[a] - ring <= 0 && cell[a] + ring >= self.dims[a] as i64 - 1);
            if done_everywhere || (out.len() == k && out[k - 1].0 <= clearance.max(0.0).powi(2)) {
                return;
            }
            ring += 1;
        }
    }

    /// Offers every point of the cells at Chebyshev distance `ring` from `cell` to `out`.
    fn visit_ring(
        &self,
        cell: [i64; 3],
        ring: i64,
        p: &[f64; 3],
        k: usize,
        out: &mut Vec<(f64, [f64; 3])>,
    ) {
        let range = |a: usize| {
            (
                (cell[a] - ring).max(0),
                (cell[a] + ring).min(self.dims[a] as i64 - 1),
            )
        };
        let (rx, ry, rz) = (range(0), range(1), range(2));
        for z in rz.0..=rz.1 {
            for y in ry.0..=ry.1 {
                let on_shell_yz = (z - cell[2]).abs() == ring || (y - cell[1]).abs() == ring;
                let mut x = rx.0;
                while x <= rx.1 {
                    // Inside the shell only the two x ends belong to this ring.
                    if !on_shell_yz && (x - cell[0]).abs() != ring {
                        x = cell[0] + ring;
                        continue;
                    }
                    let c = x as usize + self.dims[0] * (y as usize + self.dims[1] * z as usize);
                    let (s, e) = (self.start[c] as usize, self.start[c + 1] as usize);
                    for q in &self.points[s..e] {
                        let d2 =
                            (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
                        offer(out, k, d2, *q);
                    }
                    x += 1;
                }
            }
        }
    }
}

/// Keeps the `k` smallest of `out` ∪ {(d2, q)}, sorted by distance.
#[inline]
fn offer(out: &mut Vec<(f64, [f64; 3])>, k: usize, d2: f64, q: [f64; 3]) {
    if out.len() == k {
        if d2 >= out[k - 1].0 {
            return;
        }
        out.pop();
    }
    let at = out.partition_point(|e| e.0 <= d2);
    out.insert(at, (d2, q));
}

/// Surface variation of every point from its `k` nearest neighbours, with the cells of the
/// search sized for points about `spacing_m` apart on a surface. Non-finite points, and
/// neighbourhoods with no spread, give 0.
pub(crate) fn surface_variation_sampled(points: &[Point3], k: usize, spacing_m: f64) -> Vec<f64> {
    // k points at `spacing` on a surface fill a disc of radius ≈ spacing·√(k/π).
    let radius = spacing_m * (k as f64 / std::f64::consts::PI).sqrt().max(1.0);
    let Some(grid) = CellGrid::new(points, radius) else {
        return vec![0.0; points.len()];
    };
    points
        .par_iter()
        .map_init(
            || Vec::with_capacity(k + 1),
            |neighbours, p| {
                if !p.coords.iter().all(|c| c.is_finite()) {
                    return 0.0;
                }
                grid.k_nearest(&[p.x, p.y, p.z], k, neighbours);
                variation_of(neighbours)
            },
        )
        .collect()
}

/// λ₀ / (λ₀ + λ₁ + λ₂) of the covariance of the neighbourhood.
fn variation_of(neighbours: &[(f64, [f64; 3])]) -> f64 {
    let n = neighbours.len();
    if n < 3 {
        return 0.0;
    }
    let mut mean = [0.0; 3];
    for (_, q) in neighbours {
        for a in 0..3 {
            mean[a] += q[a];
        }
    }
    let mean = mean.map(|m| m / n as f64);
    // xx, yy, zz, xy, xz, yz
    let mut c = [0.0; 6];
    for (_, q) in neighbours {
        let d = [q[0] - mean[0], q[1] - mean[1], q[2] - mean[2]];
        c[0] += d[0] * d[0];
        c[1] += d[1] * d[1];
        c[2] += d[2] * d[2];
        c[3] += d[0] * d[1];
        c[4] += d[0] * d[2];
        c[5] += d[1] * d[2];
    }
    let c = c.map(|v| v / n as f64);
    let total = c[0] + c[1] + c[2];
    if !(total.is_finite() && total > 0.0) {
        return 0.0;
    }
    (smallest_eigenvalue(&c).max(0.0) / total).clamp(0.0, 1.0 / 3.0)
}

/// Smallest eigenvalue of the symmetric matrix `[xx, yy, zz, xy, xz, yz]`, from the
/// trigonometric solution of its characteristic cubic.
fn smallest_eigenvalue(c: &[f64; 6]) -> f64 {
    let [xx, yy, zz, xy, xz, yz] = *c;
    let off = xy * xy + xz * xz + yz * yz;
    let q = (xx + yy + zz) / 3.0;
    let (a, b, d) = (xx - q, yy - q, zz - q);
    let p2 = a * a + b * b + d * d + 2.0 * off;
    if p2 <= 0.0 {
        return q;
    }
    let p = (p2 / 6.0).sqrt();
    // det((A − qI) / p) / 2
    let det = a * (b * d - yz * yz) - xy * (xy * d - yz * xz) + xz * (xy * yz - b * xz);
    let r = (det / (2.0 * p * p * p)).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::neighbours::PointIndex;
    use crate::geometry::variation::surface_variation;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn matches_the_kd_tree_variation_on_a_noisy_curved_cloud() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        // A bumpy cylinder patch with 0.3 mm noise and an edge, points ≈ 3 mm apart, plus a
        // few far outliers that force the search wider than one ring.
        let mut points: Vec<Point3> = (0..4000)
            .map(|_| {
                let a: f64 = rng.random_range(0.0..std::f64::consts::PI);
                let h: f64 = rng.random_range(0.0..0.1);
                let r = 0.04 + 0.002 * (7.0 * a).sin() + rng.random_range(-3e-4..3e-4);
                Point3::new(r * a.cos(), r * a.sin(), h)
            })
            .collect();
        points.extend((0..5).map(|i| Point3::new(0.3 + 0.05 * i as f64, -0.2, 0.5)));
        let index = PointIndex::new(&points);
        let reference = surface_variation(&points, &index, 20);
        let fast = surface_variation_sampled(&points, 20, 0.003);
        let worst = reference
            .iter()
            .zip(&fast)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "largest difference in u {worst}");
        assert!(reference.iter().any(|&u| u > 0.01), "the cloud is not flat");
    }

    #[test]
    fn closed_form_eigenvalue_agrees_with_nalgebra() {
        let m = nalgebra::Matrix3::new(4.0, 1.0, -2.0, 1.0, 3.0, 0.5, -2.0, 0.5, 5.0) * 1e-5;
        let expected = nalgebra::SymmetricEigen::new(m).eigenvalues.min();
        let got = smallest_eigenvalue(&[
            m[(0, 0)],
            m[(1, 1)],
            m[(2, 2)],
            m[(0, 1)],
            m[(0, 2)],
            m[(1, 2)],
        ]);
        assert!((got - expected).abs() < 1e-15, "{got} vs {expected}");
        // A diagonal (already isotropic) matrix.
        assert_eq!(smallest_eigenvalue(&[2.0, 2.0, 2.0, 0.0, 0.0, 0.0]), 2.0);
    }
}
