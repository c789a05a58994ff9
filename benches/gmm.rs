//! Fit times of `task_model::gmm` on a few hundred 4-D points drawn from a known
//! 3-component mixture (the size of one keypoint's encoded exemplar data).
//!
//! `cargo bench --bench gmm`

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::task_model::gmm::{fit_dp, fit_em, DpConfig, EmConfig, Gmm};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn data(n: usize) -> Vec<Vec<f64>> {
    let cov = |s: f64, c: f64| DMatrix::from_fn(4, 4, |r, k| if r == k { s } else { c * s });
    let truth = Gmm::new(
        vec![0.5, 0.3, 0.2],
        vec![
            DVector::from_vec(vec![0.0, 0.0, 0.0, 0.5]),
            DVector::from_vec(vec![1.0, -0.5, 0.3, 1.0]),
            DVector::from_vec(vec![-0.8, 0.7, -0.4, 0.8]),
        ],
        vec![cov(0.05, 0.3), cov(0.03, -0.2), cov(0.08, 0.1)],
    )
    .expect("valid mixture");
    truth.sample(n, &mut ChaCha8Rng::seed_from_u64(1))
}

fn bench_fits(c: &mut Criterion) {
    let points = data(300);
    c.bench_function("em_3_components_300x4d", |b| {
        let config = EmConfig {
            components: 3,
            ..EmConfig::default()
        };
        b.iter(|| fit_em(black_box(&points), &config).expect("fit"))
    });
    c.bench_function("dp_10_components_300x4d", |b| {
        let config = DpConfig::default();
        b.iter(|| fit_dp(black_box(&points), &config).expect("fit"))
    });
}

criterion_group!(benches, bench_fits);
criterion_main!(benches);
