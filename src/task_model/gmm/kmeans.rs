//! k-means used to initialise both fits: greedy k-means++ seeding, then Lloyd iterations,
//! as scikit-learn's `KMeans(n_init=1)` does inside `GaussianMixture` and
//! `BayesianGaussianMixture` (`init_params="kmeans"`).
//!
//! Greedy k-means++ draws 2 + ⌊ln k⌋ candidates per new centre (probability ∝ squared distance
//! to the nearest centre so far) and keeps the one that lowers the total inertia most, which
//! makes a bad seed much less likely than plain k-means++.

use super::linalg::Data;
use super::GmmError;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Lloyd iterations cap (scikit-learn's default).
const MAX_LLOYD_ITER: usize = 300;
/// Convergence when the centres move less than this times the mean per-feature variance.
const RELATIVE_TOL: f64 = 1e-4;

#[inline]
fn dist_sq(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum()
}

/// Index of a point drawn with probability ∝ `weights` (which sum to `total` > 0).
fn draw_weighted(weights: &[f64], total: f64, rng: &mut ChaCha8Rng) -> usize {
    let target = rng.random::<f64>() * total;
    let mut acc = 0.0;
    for (i, w) in weights.iter().enumerate() {
        acc += w;
        if acc > target {
            return i;
        }
    }
    // Rounding left `target` at the very end: take the last point with weight.
    weights.iter().rposition(|&w| w > 0.0).unwrap_or(0)
}

/// Greedy k-means++ centres (k × d, row-major).
fn seed_centres(data: &Data, k: usize, rng: &mut ChaCha8Rng) -> Result<Vec<f64>, GmmError> {
    let d = data.d;
    let n = data.n;
    let trials = 2 + (k as f64).ln().floor() as usize;
    let mut centres = Vec::with_capacity(k * d);
    let first = rng.random_range(0..n);
    centres.extend_from_slice(data.row(first));
    let mut closest: Vec<f64> = (0..n)
        .map(|i| dist_sq(data.row(i), data.row(first)))
        .collect();
    let mut candidate_closest = vec![0.0; n];
    let mut best_closest = vec![0.0; n];
    for _ in 1..k {
        let total: f64 = closest.iter().sum();
        if total.is_nan() || total <= 0.0 {
            // Every point coincides with a centre already: no further distinct centre exists.
            return Err(GmmError::TooFewPoints {
                components: k,
                distinct: data.distinct_rows(),
            });
        }
        let mut best: Option<(usize, f64)> = None;
        for _ in 0..trials {
            let c = draw_weighted(&closest, total, rng);
            let mut inertia = 0.0;
            for (i, slot) in candidate_closest.iter_mut().enumerate() {
                *slot = closest[i].min(dist_sq(data.row(i), data.row(c)));
                inertia += *slot;
            }
            if best.is_none_or(|(_, b)| inertia < b) {
                best = Some((c, inertia));
                best_closest.copy_from_slice(&candidate_closest);
            }
        }
        let (chosen, _) = best.ok_or(GmmError::TooFewPoints {
            components: k,
            distinct: data.distinct_rows(),
        })?;
        centres.extend_from_slice(data.row(chosen));
        closest.copy_from_slice(&best_closest);
    }
    Ok(centres)
}

/// Cluster labels (one per point, each in 0..k, every cluster non-empty) from k-means++
/// seeding followed by Lloyd iterations. Needs at least `k` distinct points.
pub(crate) fn kmeans_labels(
    data: &Data,
    k: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<usize>, GmmError> {
    let (n, d) = (data.n, data.d);
    let distinct = data.distinct_rows();
    if k == 0 || distinct < k {
        return Err(GmmError::TooFewPoints {
            components: k,
            distinct,
        });
    }
    let mut centres = seed_centres(data, k, rng)?;
    let mean = data.mean();
    let mean_variance =
        (0..n).map(|i| dist_sq(data.row(i), &mean)).sum::<f64>() / (n as f64 * d as f64);
    let tol = RELATIVE_TOL * mean_variance;
    let mut labels = vec![0usize; n];
    let mut point_dist = vec![0.0; n];
    let mut sums = vec![0.0; k * d];
    let mut counts = vec![0usize; k];
    for iter in 0..MAX_LLOYD_ITER {
        let mut changed = false;
        for i in 0..n {
            let x = data.row(i);
            let (best, best_d) = (0..k)
                .map(|j| (j, dist_sq(x, &centres[j * d..(j + 1) * d])))
                .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
            changed |= labels[i] != best;
            labels[i] = best;
            point_dist[i] = best_d;
        }
        relocate_empty(data, k, &mut labels, &mut point_dist);
        if iter > 0 && !changed {
            break;
        }
        sums.iter_mut().for_each(|s| *s = 0.0);
        counts.iter_mut().for_each(|c| *c = 0);
        for (i, &j) in labels.iter().enumerate() {
            counts[j] += 1;
            for (s, v) in sums[j * d..(j + 1) * d].iter_mut().zip(data.row(i)) {
                *s += v;
            }
        }
        let mut shift = 0.0;
        for j in 0..k {
            for c in 0..d {
                let updated = sums[j * d + c] / counts[j] as f64;
                shift += (updated - centres[j * d + c]).powi(2);
                centres[j * d + c] = updated;
            }
        }
        if shift <= tol {
            // Final assignment to the converged centres.
            for i in 0..n {
                let x = data.row(i);
                labels[i] = (0..k)
                    .map(|j| (j, dist_sq(x, &centres[j * d..(j + 1) * d])))
                    .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
                    .0;
                point_dist[i] = dist_sq(x, &centres[labels[i] * d..(labels[i] + 1) * d]);
            }
            relocate_empty(data, k, &mut labels, &mut point_dist);
            break;
        }
    }
    Ok(labels)
}

/// Gives each empty cluster the point farthest from its centre among clusters with more than
/// one member, so every cluster ends non-empty (possible because there are ≥ k distinct points;
/// a duplicate of a centre is at distance 0 and is never the farthest while others remain).
fn relocate_empty(data: &Data, k: usize, labels: &mut [usize], point_dist: &mut [f64]) {
    let mut counts = vec![0usize; k];
    labels.iter().for_each(|&l| counts[l] += 1);
    for j in 0..k {
        if counts[j] > 0 {
            continue;
        }
        let far =
            (0..data.n)
                .filter(|&i| counts[labels[i]] > 1)
                .fold(None, |best: Option<usize>, i| match best {
                    Some(b) if point_dist[b] >= point_dist[i] => Some(b),
                    _ => Some(i),
                });
        if let Some(i) = far {
            counts[labels[i]] -= 1;
            labels[i] = j;
            counts[j] = 1;
            point_dist[i] = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn separates_well_separated_blobs() {
        let mut rows = Vec::new();
        for (cx, cy) in [(0.0, 0.0), (10.0, 0.0), (0.0, 10.0)] {
            for t in 0..20 {
                let a = t as f64 * 0.3;
                rows.push(vec![cx + 0.5 * a.cos(), cy + 0.5 * a.sin()]);
            }
        }
        let data = Data::from_rows(&rows).expect("valid");
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let labels = kmeans_labels(&data, 3, &mut rng).expect("fits");
        for blob in 0..3 {
            let first = labels[blob * 20];
            assert!(labels[blob * 20..(blob + 1) * 20]
                .iter()
                .all(|&l| l == first));
        }
        assert_ne!(labels[0], labels[20]);
        assert_ne!(labels[0], labels[40]);
        assert_ne!(labels[20], labels[40]);
    }

    #[test]
    fn every_cluster_is_non_empty_with_many_duplicates() {
        let mut rows = vec![vec![0.0, 0.0]; 30];
        rows.push(vec![1.0, 0.0]);
        rows.push(vec![0.0, 1.0]);
        let data = Data::from_rows(&rows).expect("valid");
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let labels = kmeans_labels(&data, 3, &mut rng).expect("3 distinct points");
        let mut counts = [0; 3];
        labels.iter().for_each(|&l| counts[l] += 1);
        assert!(counts.iter().all(|&c| c > 0), "{counts:?}");
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        assert!(matches!(
            kmeans_labels(&data, 4, &mut rng),
            Err(GmmError::TooFewPoints {
                components: 4,
                distinct: 3
            })
        ));
    }
}
