//! Behaviour of the fits on mixtures with known parameters, determinism, and error cases.

use super::*;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The known 2-D mixture: weights 0.5 / 0.3 / 0.2, means ~3σ apart, distinct shapes.
fn truth_2d() -> Gmm {
    Gmm::new(
        vec![0.5, 0.3, 0.2],
        vec![
            DVector::from_vec(vec![0.0, 0.0]),
            DVector::from_vec(vec![4.0, 1.0]),
            DVector::from_vec(vec![-1.0, 4.5]),
        ],
        vec![
            DMatrix::from_row_slice(2, 2, &[1.0, 0.3, 0.3, 0.5]),
            DMatrix::from_row_slice(2, 2, &[0.4, -0.1, -0.1, 0.8]),
            DMatrix::from_row_slice(2, 2, &[0.6, 0.0, 0.0, 0.3]),
        ],
    )
    .expect("valid mixture")
}

/// The known 3-D mixture.
fn truth_3d() -> Gmm {
    Gmm::new(
        vec![0.25, 0.45, 0.3],
        vec![
            DVector::from_vec(vec![0.0, 0.0, 0.0]),
            DVector::from_vec(vec![3.0, -2.0, 1.0]),
            DVector::from_vec(vec![-2.5, 2.0, 3.0]),
        ],
        vec![
            DMatrix::from_row_slice(3, 3, &[0.5, 0.1, 0.0, 0.1, 0.4, 0.05, 0.0, 0.05, 0.3]),
            DMatrix::from_row_slice(3, 3, &[0.8, 0.0, 0.2, 0.0, 0.3, 0.0, 0.2, 0.0, 0.6]),
            DMatrix::from_row_slice(3, 3, &[0.3, -0.1, 0.0, -0.1, 0.5, 0.1, 0.0, 0.1, 0.4]),
        ],
    )
    .expect("valid mixture")
}

fn sample(truth: &Gmm, n: usize, seed: u64) -> Vec<Vec<f64>> {
    truth.sample(n, &mut ChaCha8Rng::seed_from_u64(seed))
}

/// For each true component, the fitted component with the nearest mean: (weight error,
/// mean distance, relative Frobenius error of the covariance), worst over components.
fn worst_errors(fit: &Gmm, truth: &Gmm) -> (f64, f64, f64) {
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for t in 0..truth.n_components() {
        let f = (0..fit.n_components())
            .min_by(|&a, &b| {
                let da = (&fit.means()[a] - &truth.means()[t]).norm();
                let db = (&fit.means()[b] - &truth.means()[t]).norm();
                da.total_cmp(&db)
            })
            .expect("fit has components");
        let weight = (fit.weights()[f] - truth.weights()[t]).abs();
        let mean = (&fit.means()[f] - &truth.means()[t]).norm();
        let cov = (&fit.covariances()[f] - &truth.covariances()[t]).norm()
            / truth.covariances()[t].norm();
        worst = (worst.0.max(weight), worst.1.max(mean), worst.2.max(cov));
    }
    worst
}

#[test]
fn em_recovers_known_2d_mixture() {
    let truth = truth_2d();
    let data = sample(&truth, 3000, 11);
    let config = EmConfig {
        components: 3,
        n_init: 3,
        seed: 5,
        ..EmConfig::default()
    };
    let report = fit_em_report(&data, &config).expect("fit");
    let (w, m, c) = worst_errors(&report.gmm, &truth);
    // 600–1500 points per component: standard errors ≈ 0.01 (weight), 0.03 (mean).
    assert!(w < 0.03, "weight error {w}");
    assert!(m < 0.12, "mean error {m}");
    assert!(c < 0.15, "covariance relative error {c}");
    assert!(report.converged);
    // EM never decreases the likelihood (no component was emptied on this data).
    assert!(report.objective.windows(2).all(|p| p[1] >= p[0] - 1e-9));
    // Held-out fit as good as the truth's to 0.02 nats per point.
    let test = sample(&truth, 2000, 12);
    let gap = truth.mean_log_likelihood(&test) - report.gmm.mean_log_likelihood(&test);
    assert!(gap < 0.02, "held-out gap {gap} nats");
}

#[test]
fn em_recovers_known_3d_mixture() {
    let truth = truth_3d();
    let data = sample(&truth, 3000, 21);
    let config = EmConfig {
        components: 3,
        n_init: 2,
        seed: 1,
        ..EmConfig::default()
    };
    let gmm = fit_em(&data, &config).expect("fit");
    let (w, m, c) = worst_errors(&gmm, &truth);
    assert!(w < 0.03, "weight error {w}");
    assert!(m < 0.12, "mean error {m}");
    assert!(c < 0.2, "covariance relative error {c}");
}

#[test]
fn dp_started_with_10_components_keeps_about_3() {
    for (truth, seed) in [(truth_2d(), 31), (truth_3d(), 32)] {
        let data = sample(&truth, 1500, seed);
        let report = fit_dp_report(
            &data,
            &DpConfig {
                seed: 7,
                ..DpConfig::default()
            },
        )
        .expect("fit");
        let gmm = &report.gmm;
        assert!(report.converged, "{} iterations", report.iterations);
        let heavy = gmm.weights().iter().filter(|&&w| w > 0.01).count();
        assert!(
            (2..=4).contains(&heavy),
            "{heavy} components above 1 %: {:?}",
            gmm.weights()
        );
        assert_eq!(
            heavy,
            gmm.n_components(),
            "pruning left a component below 1 %"
        );
        assert!((gmm.weights().iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let test = sample(&truth, 1500, seed + 100);
        let gap = truth.mean_log_likelihood(&test) - gmm.mean_log_likelihood(&test);
        assert!(gap < 0.05, "held-out gap {gap} nats");
    }
}

#[test]
fn dp_lower_bound_never_decreases() {
    let data = sample(&truth_2d(), 800, 41);
    let config = DpConfig {
        tol: 1e-8,
        max_iter: 300,
        seed: 2,
        ..DpConfig::default()
    };
    let report = fit_dp_report(&data, &config).expect("fit");
    assert!(report.objective.len() > 5);
    for pair in report.objective.windows(2) {
        // Coordinate ascent: each sweep can only raise the bound (up to round-off).
        assert!(
            pair[1] >= pair[0] - 1e-6 * pair[0].abs(),
            "bound fell: {pair:?}"
        );
    }
}

#[test]
fn dp_with_strong_concentration_prefers_fewer_components() {
    let data = sample(&truth_2d(), 600, 42);
    let loose = DpConfig {
        weight_concentration_prior: Some(100.0),
        prune_weight: 0.0,
        ..DpConfig::default()
    };
    let tight = DpConfig {
        weight_concentration_prior: Some(1e-3),
        prune_weight: 0.0,
        ..DpConfig::default()
    };
    let used = |c: &DpConfig| {
        let gmm = fit_dp(&data, c).expect("fit");
        gmm.weights().iter().filter(|&&w| w > 0.01).count()
    };
    assert!(used(&tight) <= used(&loose));
}

#[test]
fn fits_are_deterministic_for_a_seed() {
    let data = sample(&truth_3d(), 500, 51);
    let em = EmConfig {
        components: 4,
        n_init: 2,
        seed: 9,
        ..EmConfig::default()
    };
    let a = serde_json::to_string(&fit_em(&data, &em).expect("fit")).expect("json");
    let b = serde_json::to_string(&fit_em(&data, &em).expect("fit")).expect("json");
    assert_eq!(a, b);
    let dp = DpConfig {
        seed: 9,
        ..DpConfig::default()
    };
    let a = serde_json::to_string(&fit_dp(&data, &dp).expect("fit")).expect("json");
    let b = serde_json::to_string(&fit_dp(&data, &dp).expect("fit")).expect("json");
    assert_eq!(a, b);
}

#[test]
fn json_round_trip_keeps_the_density() {
    let gmm = fit_dp(&sample(&truth_2d(), 400, 61), &DpConfig::default()).expect("fit");
    let json = serde_json::to_string(&gmm).expect("json");
    let back: Gmm = serde_json::from_str(&json).expect("parse");
    for x in [[0.0, 0.0], [4.0, 1.0], [30.0, -20.0]] {
        assert_eq!(gmm.log_pdf(&x), back.log_pdf(&x));
    }
}

#[test]
fn log_pdf_is_exact_and_finite_far_away() {
    let gmm = Gmm::new(
        vec![0.5, 0.5],
        vec![DVector::from_vec(vec![-1.0]), DVector::from_vec(vec![1.0])],
        vec![
            DMatrix::from_element(1, 1, 0.25),
            DMatrix::from_element(1, 1, 0.25),
        ],
    )
    .expect("valid");
    // At 0 both components contribute N(0 | ±1, 0.5²) = e^{−2} / (0.5 √(2π)).
    let expected = -2.0 - (0.5 * (2.0 * std::f64::consts::PI).sqrt()).ln();
    assert!((gmm.log_pdf(&[0.0]) - expected).abs() < 1e-12);
    // 1000 σ away the density underflows; its log must not.
    let far = gmm.log_pdf(&[501.0]);
    assert!(far.is_finite() && far < -1e5);
    assert!(gmm.log_pdf(&[0.0, 1.0]).is_nan());
    assert!(matches!(
        gmm.try_log_pdf(&[f64::NAN]),
        Err(GmmError::NonFinite { .. })
    ));
}

#[test]
fn bad_data_and_configs_are_errors() {
    let em3 = EmConfig {
        components: 3,
        ..EmConfig::default()
    };
    assert_eq!(fit_em(&[], &em3).unwrap_err(), GmmError::EmptyData);
    assert_eq!(
        fit_dp(&[], &DpConfig::default()).unwrap_err(),
        GmmError::EmptyData
    );
    assert_eq!(
        fit_em(&[vec![]], &em3).unwrap_err(),
        GmmError::ZeroDimension
    );
    let ragged = vec![vec![0.0, 1.0], vec![2.0]];
    assert_eq!(
        fit_dp(&ragged, &DpConfig::default()).unwrap_err(),
        GmmError::DimensionMismatch {
            index: 1,
            expected: 2,
            found: 1
        }
    );
    let nan = vec![vec![0.0, 1.0], vec![f64::NAN, 1.0]];
    assert!(matches!(
        fit_em(&nan, &em3),
        Err(GmmError::NonFinite {
            index: 1,
            coordinate: 0,
            ..
        })
    ));
    // Fewer distinct points than components.
    let dupes = vec![vec![1.0, 2.0]; 10];
    assert_eq!(
        fit_em(&dupes, &em3).unwrap_err(),
        GmmError::TooFewPoints {
            components: 3,
            distinct: 1
        }
    );
    let data = sample(&truth_2d(), 50, 71);
    for bad in [
        EmConfig {
            components: 0,
            ..EmConfig::default()
        },
        EmConfig {
            reg_covar: -1.0,
            ..EmConfig::default()
        },
        EmConfig {
            tol: f64::NAN,
            ..EmConfig::default()
        },
        EmConfig {
            n_init: 0,
            ..EmConfig::default()
        },
    ] {
        assert!(
            matches!(fit_em(&data, &bad), Err(GmmError::InvalidConfig(_))),
            "{bad:?}"
        );
    }
    for bad in [
        DpConfig {
            degrees_of_freedom_prior: Some(0.5),
            ..DpConfig::default()
        },
        DpConfig {
            weight_concentration_prior: Some(0.0),
            ..DpConfig::default()
        },
        DpConfig {
            prune_weight: 1.0,
            ..DpConfig::default()
        },
        DpConfig {
            max_components: 0,
            ..DpConfig::default()
        },
    ] {
        assert!(
            matches!(fit_dp(&data, &bad), Err(GmmError::InvalidConfig(_))),
            "{bad:?}"
        );
    }
}

#[test]
fn degenerate_data_fit_or_fail_clearly() {
    // All points identical: one component with covariance reg_covar·I.
    let dupes = vec![vec![1.0, 2.0, 3.0]; 20];
    let gmm = fit_em(&dupes, &EmConfig::default()).expect("one component");
    assert!((gmm.covariances()[0][(0, 0)] - 1e-6).abs() < 1e-12);
    assert!((gmm.means()[0][2] - 3.0).abs() < 1e-12);
    // Without regularisation the same data cannot be factored.
    let no_reg = EmConfig {
        reg_covar: 0.0,
        ..EmConfig::default()
    };
    assert_eq!(
        fit_em(&dupes, &no_reg).unwrap_err(),
        GmmError::NotPositiveDefinite { component: 0 }
    );
    // The DP truncates to the distinct points rather than failing.
    let mut few = vec![vec![0.0, 0.0]; 5];
    few.push(vec![1.0, 0.5]);
    few.push(vec![0.2, 1.0]);
    let dp = fit_dp(
        &few,
        &DpConfig {
            prune_weight: 0.0,
            ..DpConfig::default()
        },
    )
    .expect("fit");
    assert!(dp.n_components() <= 3);
    // Points on a line (singular covariance) still fit thanks to reg_covar.
    let line: Vec<Vec<f64>> = (0..40)
        .map(|i| vec![i as f64 * 0.1, i as f64 * 0.2])
        .collect();
    let gmm = fit_em(
        &line,
        &EmConfig {
            components: 2,
            ..EmConfig::default()
        },
    )
    .expect("fit");
    assert!(gmm.log_pdf(&[1.0, 2.0]).is_finite());
    assert!(fit_dp(&line, &DpConfig::default()).is_ok());
}

#[test]
fn bad_model_json_is_rejected() {
    let cases = [
        // weights do not sum to 1
        r#"{"weights":[0.5,0.2],"means":[[0.0],[1.0]],"covariances":[[[1.0]],[[1.0]]]}"#,
        // not positive definite
        r#"{"weights":[1.0],"means":[[0.0,0.0]],"covariances":[[[1.0,2.0],[2.0,1.0]]]}"#,
        // not symmetric
        r#"{"weights":[1.0],"means":[[0.0,0.0]],"covariances":[[[1.0,0.5],[0.0,1.0]]]}"#,
        // dimension mismatch
        r#"{"weights":[1.0],"means":[[0.0,0.0]],"covariances":[[[1.0]]]}"#,
        // ragged covariance
        r#"{"weights":[1.0],"means":[[0.0,0.0]],"covariances":[[[1.0,0.0],[0.0]]]}"#,
        // no components
        r#"{"weights":[],"means":[],"covariances":[]}"#,
    ];
    for json in cases {
        assert!(serde_json::from_str::<Gmm>(json).is_err(), "{json}");
    }
    let ok = r#"{"weights":[1.0],"means":[[0.0,0.0]],"covariances":[[[1.0,0.5],[0.5,1.0]]]}"#;
    let gmm: Gmm = serde_json::from_str(ok).expect("valid");
    assert_eq!(gmm.dim(), 2);
}
