//! Nearest-neighbour search over point clouds on the `kiddo` kd-tree: the neighbourhoods of
//! the surface variation `u_i` (eq. 4), the completeness metric, and anything else that asks
//! "which points are near here".
//!
//! Points that are not finite are left out of the tree (a NaN would poison the splits), so
//! they are never returned; indices always refer to the caller's original slice.

use super::Point3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::num::NonZeroUsize;

/// A static kd-tree over a point cloud, built once and queried many times (also from
/// several threads at once: queries take `&self`).
pub struct PointIndex {
    /// `None` when no finite point was given (or the tree could not be built).
    tree: Option<ImmutableKdTree<f64, 3>>,
    /// Tree item number → index into the caller's slice (non-finite points skipped).
    original: Vec<usize>,
}

impl std::fmt::Debug for PointIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointIndex")
            .field("points", &self.original.len())
            .finish()
    }
}

impl PointIndex {
    /// Builds the index. Non-finite points are skipped; an empty input gives an index that
    /// answers every query with nothing.
    pub fn new(points: &[Point3]) -> Self {
        let mut coords = Vec::with_capacity(points.len());
        let mut original = Vec::with_capacity(points.len());
        for (i, p) in points.iter().enumerate() {
            if p.coords.iter().all(|c| c.is_finite()) {
                coords.push([p.x, p.y, p.z]);
                original.push(i);
            }
        }
        let tree = if coords.is_empty() {
            None
        } else {
            // Only fails when the item count overflows u32 (over four billion points).
            ImmutableKdTree::new_from_slice(&coords).ok()
        };
        if tree.is_none() {
            original.clear();
        }
        PointIndex { tree, original }
    }

    /// Number of points in the index (finite input points).
    pub fn len(&self) -> usize {
        self.original.len()
    }

    /// True when the index holds no point.
    pub fn is_empty(&self) -> bool {
        self.original.is_empty()
    }

    /// The nearest point: `(index, distance_m)`, or `None` for an empty index or a
    /// non-finite query.
    pub fn nearest(&self, p: &Point3) -> Option<(usize, f64)> {
        let tree = self.tree.as_ref()?;
        if !finite(p) {
            return None;
        }
        let hit = tree
            .query(&[p.x, p.y, p.z])
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        Some((self.original[hit.item as usize], hit.distance.sqrt()))
    }

    /// The `k` nearest points, closest first, as `(index, distance_m)` (fewer when the
    /// index holds fewer than `k` points; empty for `k = 0` or a non-finite query).
    pub fn k_nearest(&self, p: &Point3, k: usize) -> Vec<(usize, f64)> {
        let (Some(tree), Some(k)) = (self.tree.as_ref(), NonZeroUsize::new(k)) else {
            return Vec::new();
        };
        if !finite(p) {
            return Vec::new();
        }
        tree.query(&[p.x, p.y, p.z])
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .execute()
            .into_iter()
            .map(|hit| (self.original[hit.item as usize], hit.distance.sqrt()))
            .collect()
    }

    /// Every point within `radius_m` (inclusive), closest first, as `(index, distance_m)`.
    pub fn within(&self, p: &Point3, radius_m: f64) -> Vec<(usize, f64)> {
        let mut hits: Vec<(usize, f64)> = Vec::new();
        self.visit_within(p, radius_m, |i, d2| hits.push((i, d2.sqrt())));
        // Sorted once here, not also inside the tree: (distance, index) is a total order
        // over distinct indices, so the order does not depend on the tree's layout nor on
        // the sort's stability.
        hits.sort_unstable_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        hits
    }

    /// True when some point within `radius_m` (inclusive) of `p` satisfies `accept`, which
    /// is given the point's index: [`PointIndex::within`] without building or sorting the
    /// list, for callers that only ask whether there is one.
    pub fn any_within(
        &self,
        p: &Point3,
        radius_m: f64,
        mut accept: impl FnMut(usize) -> bool,
    ) -> bool {
        let mut found = false;
        self.visit_within(p, radius_m, |i, _| {
            if !found && accept(i) {
                found = true;
            }
        });
        found
    }

    /// Calls `visit(index, squared distance)` for every point within `radius_m`
    /// (inclusive), in the tree's order; nothing for an empty index, a non-finite query or
    /// a radius that is negative or not finite.
    fn visit_within(&self, p: &Point3, radius_m: f64, mut visit: impl FnMut(usize, f64)) {
        let Some(tree) = self.tree.as_ref() else {
            return;
        };
        if !(finite(p) && radius_m.is_finite() && radius_m >= 0.0) {
            return;
        }
        tree.query(&[p.x, p.y, p.z])
            .within::<SquaredEuclidean<f64>>(radius_m * radius_m)
            .unsorted()
            .visit(|hit| visit(self.original[hit.item as usize], hit.distance));
    }
}

fn finite(p: &Point3) -> bool {
    p.coords.iter().all(|c| c.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn cloud(n: usize, seed: u64) -> Vec<Point3> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                )
            })
            .collect()
    }

    fn brute(points: &[Point3], q: &Point3) -> Vec<(usize, f64)> {
        let mut all: Vec<(usize, f64)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (i, (p - q).norm()))
            .collect();
        all.sort_by(|a, b| a.1.total_cmp(&b.1));
        all
    }

    #[test]
    fn agrees_with_brute_force() {
        let points = cloud(2000, 1);
        let index = PointIndex::new(&points);
        assert_eq!(index.len(), 2000);
        for q in cloud(50, 2) {
            let truth = brute(&points, &q);
            let (i, d) = index.nearest(&q).unwrap();
            assert_eq!(i, truth[0].0);
            assert!((d - truth[0].1).abs() < 1e-12);
            let knn = index.k_nearest(&q, 10);
            assert_eq!(knn.len(), 10);
            for (got, want) in knn.iter().zip(&truth) {
                assert!((got.1 - want.1).abs() < 1e-12);
            }
            let radius = 0.02;
            let within = index.within(&q, radius);
            let expected = truth.iter().filter(|(_, d)| *d <= radius).count();
            assert_eq!(within.len(), expected);
            assert!(within.windows(2).all(|w| w[0].1 <= w[1].1));
            let mut want: Vec<usize> = truth
                .iter()
                .filter(|(_, d)| *d <= radius)
                .map(|&(i, _)| i)
                .collect();
            let mut got: Vec<usize> = within.iter().map(|&(i, _)| i).collect();
            want.sort_unstable();
            got.sort_unstable();
            assert_eq!(got, want);
            let far_one = want.iter().copied().max();
            assert_eq!(
                index.any_within(&q, radius, |i| Some(i) == far_one),
                far_one.is_some()
            );
            assert!(!index.any_within(&q, radius, |_| false));
        }
    }

    #[test]
    fn within_is_the_trees_sorted_query_bit_for_bit() {
        let points = cloud(3000, 3);
        let index = PointIndex::new(&points);
        let tree = index.tree.as_ref().unwrap();
        for q in cloud(40, 4) {
            for radius in [0.004, 0.011, 0.03] {
                let mut sorted: Vec<(usize, f64)> = tree
                    .query(&[q.x, q.y, q.z])
                    .within::<SquaredEuclidean<f64>>(radius * radius)
                    .execute()
                    .into_iter()
                    .map(|hit| (index.original[hit.item as usize], hit.distance.sqrt()))
                    .collect();
                sorted.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
                let got = index.within(&q, radius);
                assert_eq!(got.len(), sorted.len());
                for (g, w) in got.iter().zip(&sorted) {
                    assert_eq!(g.0, w.0);
                    assert_eq!(g.1.to_bits(), w.1.to_bits());
                }
            }
        }
    }

    #[test]
    fn skips_non_finite_points_and_handles_empty() {
        let points = vec![
            Point3::new(f64::NAN, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 2.0, 0.0),
        ];
        let index = PointIndex::new(&points);
        assert_eq!(index.len(), 2);
        assert_eq!(index.nearest(&Point3::origin()), Some((1, 1.0)));
        assert_eq!(index.k_nearest(&Point3::origin(), 5).len(), 2);
        assert!(index.nearest(&Point3::new(f64::NAN, 0.0, 0.0)).is_none());
        let empty = PointIndex::new(&[]);
        assert!(empty.is_empty());
        assert!(empty.nearest(&Point3::origin()).is_none());
        assert!(empty.k_nearest(&Point3::origin(), 3).is_empty());
        assert!(empty.within(&Point3::origin(), 1.0).is_empty());
    }
}
