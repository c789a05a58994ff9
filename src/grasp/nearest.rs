//! Nearest recovered surface point to a contact: the contacts are on the mesh, but c_i, u_i,
//! the normal and T_i live on the surface points (eq. 4–5 evaluate them "at the contacts").
//!
//! A uniform hash grid is enough here: contacts lie within a voxel or two of a surface
//! point, so the search almost always ends in the first shell of cells.

use crate::geometry::Point3;
use std::collections::HashMap;

/// A hash grid over a point set for exact nearest-point queries.
#[derive(Debug, Clone)]
pub struct NearestPoints {
    cell_m: f64,
    cells: HashMap<[i64; 3], Vec<u32>>,
    points: Vec<Point3>,
    lo: [i64; 3],
    hi: [i64; 3],
}

impl NearestPoints {
    /// Indexes `points` with cubic cells of `cell_m` (a few times the point spacing).
    pub fn new(points: &[Point3], cell_m: f64) -> Self {
        let cell_m = if cell_m.is_finite() && cell_m > 0.0 {
            cell_m
        } else {
            0.005
        };
        let mut cells: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let mut lo = [i64::MAX; 3];
        let mut hi = [i64::MIN; 3];
        for (i, p) in points.iter().enumerate() {
            let key = Self::key(cell_m, p);
            for k in 0..3 {
                lo[k] = lo[k].min(key[k]);
                hi[k] = hi[k].max(key[k]);
            }
            cells.entry(key).or_default().push(i as u32);
        }
        NearestPoints {
            cell_m,
            cells,
            points: points.to_vec(),
            lo,
            hi,
        }
    }

    fn key(cell_m: f64, p: &Point3) -> [i64; 3] {
        [
            (p.x / cell_m).floor() as i64,
            (p.y / cell_m).floor() as i64,
            (p.z / cell_m).floor() as i64,
        ]
    }

    /// Index of and distance (m) to the nearest point; `None` for an empty set.
    pub fn nearest(&self, query: &Point3) -> Option<(usize, f64)> {
        if self.points.is_empty() || !query.coords.iter().all(|c| c.is_finite()) {
            return None;
        }
        let centre = Self::key(self.cell_m, query);
        // The ring that covers every occupied cell from the query's cell.
        let max_ring = (0..3)
            .map(|k| {
                (centre[k] - self.lo[k])
                    .abs()
                    .max((self.hi[k] - centre[k]).abs())
            })
            .max()
            .unwrap_or(0);
        if max_ring > 24 {
            // Far from the cloud: shells would cost more than a linear scan.
            return self
                .points
                .iter()
                .enumerate()
                .map(|(i, p)| (i, (p - query).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        }
        let mut best: Option<(usize, f64)> = None;
        for ring in 0..=max_ring {
            // Every point in ring r+1 or beyond is at least r·cell away.
            if let Some((_, d)) = best {
                if d <= (ring - 1).max(0) as f64 * self.cell_m {
                    break;
                }
            }
            for dx in -ring..=ring {
                for dy in -ring..=ring {
                    for dz in -ring..=ring {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != ring {
                            continue;
                        }
                        let key = [centre[0] + dx, centre[1] + dy, centre[2] + dz];
                        let Some(ids) = self.cells.get(&key) else {
                            continue;
                        };
                        for &i in ids {
                            let d = (self.points[i as usize] - query).norm();
                            if best.is_none_or(|(bi, bd)| d < bd || (d == bd && (i as usize) < bi))
                            {
                                best = Some((i as usize, d));
                            }
                        }
                    }
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force() {
        let points: Vec<Point3> = (0..500)
            .map(|i| {
                let t = i as f64 * 0.37;
                Point3::new(
                    t.sin() * 0.05,
                    (t * 1.3).cos() * 0.04,
                    (i % 17) as f64 * 0.003,
                )
            })
            .collect();
        let index = NearestPoints::new(&points, 0.004);
        for j in 0..50 {
            let q = Point3::new(
                (j as f64 * 0.7).cos() * 0.08,
                (j as f64 * 0.3).sin() * 0.08,
                j as f64 * 0.002 - 0.02,
            );
            let (i, d) = index.nearest(&q).unwrap();
            let brute = points
                .iter()
                .map(|p| (p - q).norm())
                .fold(f64::INFINITY, f64::min);
            assert!((d - brute).abs() < 1e-12, "query {j}: {d} vs {brute}");
            assert!(((points[i] - q).norm() - d).abs() < 1e-12);
        }
        assert!(NearestPoints::new(&[], 0.01)
            .nearest(&Point3::origin())
            .is_none());
    }
}
