//! Starting points of sec. III-D: `count` distinct surface points drawn with probability
//! ∝ T_i (uniform for the baseline), without replacement.
//!
//! Weighted sampling without replacement uses Efraimidis and Spirakis' exponential keys:
//! each item with weight w > 0 gets the key ln(r)/w for a uniform r ∈ (0, 1), and the
//! `count` largest keys win. This is exactly successive draws ∝ weight among the remaining
//! items, in one pass and with one random number per item, so it is deterministic for a seed
//! regardless of thread count.

use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Indices of up to `count` distinct items drawn ∝ `weights` (non-positive or non-finite
/// weights are never drawn), in draw order. Fewer are returned when fewer items have a
/// positive weight.
pub fn sample_without_replacement(weights: &[f64], count: usize, seed: u64) -> Vec<usize> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut keyed: Vec<(f64, usize)> = Vec::with_capacity(weights.len());
    for (i, &w) in weights.iter().enumerate() {
        // Draw for every item, even weightless ones, so an item's key does not depend on
        // the weights of the items before it.
        let r: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
        if w.is_finite() && w > 0.0 {
            keyed.push((r.ln() / w, i));
        }
    }
    keyed.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    keyed.into_iter().take(count).map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_distinct_items_proportionally() {
        // Item 0 has weight 9, the other 9 weight 1: a single draw picks item 0 with
        // probability 9/18 = 0.5.
        let mut weights = vec![1.0; 10];
        weights[0] = 9.0;
        let trials = 4000;
        let hits = (0..trials)
            .filter(|&s| sample_without_replacement(&weights, 1, s)[0] == 0)
            .count();
        let p = hits as f64 / trials as f64;
        assert!((p - 0.5).abs() < 0.03, "p = {p}");
        let many = sample_without_replacement(&weights, 10, 7);
        let mut sorted = many.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 10);
    }

    #[test]
    fn skips_zero_weights_and_is_deterministic() {
        let weights = [0.0, 1.0, 0.0, 2.0, f64::NAN];
        let a = sample_without_replacement(&weights, 5, 3);
        assert_eq!(a.len(), 2);
        assert!(a.iter().all(|&i| i == 1 || i == 3));
        assert_eq!(a, sample_without_replacement(&weights, 5, 3));
    }
}
