//! Surface variation `u_i` of eq. 4 (sec. III-B, criterion P2): for each point, the
//! covariance of its k nearest neighbours (the point itself included) has eigenvalues
//! λ₀ ≤ λ₁ ≤ λ₂, and u = λ₀ / (λ₀ + λ₁ + λ₂). It is 0 where the neighbourhood is flat and
//! reaches 1/3 for isotropic scatter, so it flags edges, corners and noisy patches where a
//! fingertip would not sit well.

use super::neighbours::PointIndex;
use super::Point3;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rayon::prelude::*;

/// Surface variation of every point, using its `k` nearest neighbours in `index` (which
/// must index `points`). Runs in parallel; the result does not depend on the thread count.
///
/// Degenerate neighbourhoods (fewer than three distinct points, or a non-finite point)
/// give 0: there is no spread off a line or a point to measure.
pub fn surface_variation(points: &[Point3], index: &PointIndex, k: usize) -> Vec<f64> {
    points
        .par_iter()
        .map(|p| {
            let neighbours = index.k_nearest(p, k);
            // `get`: an index built over other points must not panic, it only gives garbage.
            variation_of(neighbours.iter().filter_map(|&(i, _)| points.get(i)))
        })
        .collect()
}

/// λ₀ / (λ₀ + λ₁ + λ₂) of the covariance of `neighbourhood`.
fn variation_of<'a>(neighbourhood: impl Iterator<Item = &'a Point3> + Clone) -> f64 {
    let mut count = 0usize;
    let mut sum = Vector3::zeros();
    for q in neighbourhood.clone() {
        sum += q.coords;
        count += 1;
    }
    if count < 3 {
        return 0.0;
    }
    let mean = sum / count as f64;
    let mut covariance = Matrix3::zeros();
    for q in neighbourhood {
        let d = q.coords - mean;
        covariance += d * d.transpose();
    }
    covariance /= count as f64;
    let eigen = SymmetricEigen::new(covariance);
    let values = eigen.eigenvalues;
    let total = values.sum();
    if !(total.is_finite() && total > 0.0) {
        return 0.0;
    }
    (values.min().max(0.0) / total).clamp(0.0, 1.0 / 3.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn zero_on_a_plane_and_a_third_for_isotropic_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // A tilted plane: variation must not depend on orientation.
        let normal = Vector3::new(0.3, -0.5, 0.8).normalize();
        let a = normal.cross(&Vector3::x()).normalize();
        let b = normal.cross(&a);
        let plane: Vec<Point3> = (0..3000)
            .map(|_| {
                Point3::from(a * rng.random_range(-0.05..0.05) + b * rng.random_range(-0.05..0.05))
            })
            .collect();
        let index = PointIndex::new(&plane);
        let u = surface_variation(&plane, &index, 20);
        assert_eq!(u.len(), plane.len());
        let max = u.iter().cloned().fold(0.0, f64::max);
        assert!(max < 1e-9, "plane variation {max}");

        // Isotropic Gaussian scatter: with the whole cloud as the neighbourhood the three
        // eigenvalues agree to sampling error, so u sits at 1/3.
        let gauss = rand_distr::Normal::new(0.0, 0.01).unwrap();
        let noise: Vec<Point3> = (0..1000)
            .map(|_| Point3::new(rng.sample(gauss), rng.sample(gauss), rng.sample(gauss)))
            .collect();
        let index = PointIndex::new(&noise);
        let u = surface_variation(&noise, &index, noise.len());
        for &value in &u[..8] {
            assert!(
                (value - 1.0 / 3.0).abs() < 0.02,
                "isotropic variation {value}"
            );
        }
        // With only 20 neighbours the eigenvalues of the small sample spread apart, but the
        // scatter is still far rougher than any surface.
        let u = surface_variation(&noise, &index, 20);
        let mean = u.iter().sum::<f64>() / u.len() as f64;
        assert!(
            mean > 0.15 && mean <= 1.0 / 3.0,
            "20-neighbour variation {mean}"
        );
    }

    #[test]
    fn a_crease_is_rougher_than_a_flat() {
        // Two half-planes meeting at a right angle along the y axis.
        let mut points = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let (s, t) = (i as f64 * 0.002, j as f64 * 0.002 - 0.04);
                points.push(Point3::new(s, t, 0.0));
                points.push(Point3::new(0.0, t, s + 0.002));
            }
        }
        let index = PointIndex::new(&points);
        let u = surface_variation(&points, &index, 20);
        let at = |p: Point3| u[index.nearest(&p).unwrap().0];
        assert!(at(Point3::new(0.06, 0.0, 0.0)) < 1e-9);
        assert!(at(Point3::new(0.002, 0.0, 0.0)) > 0.05);
    }
}
