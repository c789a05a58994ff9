//! Euclidean clustering of the points above the table: two points are in one cluster when a
//! chain of points, each within the tolerance of the next, joins them (breadth-first over a
//! k-d tree's radius queries).

use crate::geometry::neighbours::PointIndex;
use crate::geometry::Point3;

/// Labels each of `points` with its cluster (`Some(k)`, clusters numbered by decreasing
/// size) or `None` when its cluster has fewer than `min_points`. Returns the labels and the
/// clusters' sizes.
pub fn euclidean_clusters(
    points: &[Point3],
    tolerance_m: f64,
    min_points: usize,
) -> (Vec<Option<usize>>, Vec<usize>) {
    let index = PointIndex::new(points);
    let mut raw: Vec<usize> = vec![usize::MAX; points.len()];
    let mut sizes: Vec<usize> = Vec::new();
    let mut queue: Vec<usize> = Vec::new();
    for seed in 0..points.len() {
        if raw[seed] != usize::MAX {
            continue;
        }
        let label = sizes.len();
        raw[seed] = label;
        queue.clear();
        queue.push(seed);
        let mut size = 0;
        while let Some(i) = queue.pop() {
            size += 1;
            for (j, _) in index.within(&points[i], tolerance_m) {
                if raw[j] == usize::MAX {
                    raw[j] = label;
                    queue.push(j);
                }
            }
        }
        sizes.push(size);
    }
    // Renumber by decreasing size, dropping the small ones (speckle, stereo mismatches).
    let mut order: Vec<usize> = (0..sizes.len())
        .filter(|&k| sizes[k] >= min_points)
        .collect();
    order.sort_by(|&a, &b| sizes[b].cmp(&sizes[a]).then(a.cmp(&b)));
    let mut renumber = vec![None; sizes.len()];
    for (new, &old) in order.iter().enumerate() {
        renumber[old] = Some(new);
    }
    let labels = raw.iter().map(|&k| renumber[k]).collect();
    let kept = order.iter().map(|&k| sizes[k]).collect();
    (labels, kept)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_separated_blobs_and_a_speck() {
        let mut points = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                points.push(Point3::new(i as f64 * 0.002, j as f64 * 0.002, 0.0));
                points.push(Point3::new(0.1 + i as f64 * 0.002, j as f64 * 0.002, 0.0));
            }
        }
        for i in 0..5 {
            points.push(Point3::new(0.1 + i as f64 * 0.002, 0.05, 0.0));
        }
        points.push(Point3::new(0.05, 0.3, 0.0));
        let (labels, sizes) = euclidean_clusters(&points, 0.003, 10);
        assert_eq!(sizes, vec![100, 100]);
        assert_ne!(labels[0], labels[1]);
        assert!(labels[..200].iter().all(|l| l.is_some()));
        assert!(labels[200..].iter().all(|l| l.is_none()));
    }
}
