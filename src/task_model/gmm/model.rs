//! The fitted mixture: weights, means and full covariances, with the covariances' Cholesky
//! factors cached so densities cost one triangular solve per component.

use super::linalg::Gaussian;
use super::GmmError;
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Weights must sum to 1 within this before they are renormalised exactly.
const WEIGHT_SUM_TOL: f64 = 1e-6;
/// Relative asymmetry allowed in a covariance read from a file (JSON round-off is far below).
const SYMMETRY_TOL: f64 = 1e-8;

/// A Gaussian mixture with full covariances: p(x) = Σₖ wₖ N(x | μₖ, Σₖ).
///
/// Built only through [`Gmm::new`], the fits, or deserialisation, each of which validates the
/// parameters and factors every covariance, so a `Gmm` always has a usable density. The fields
/// are private (read them with the accessors) so the cached factors cannot go stale.
///
/// JSON form: `{"weights": [..], "means": [[..], ..], "covariances": [[[row], ..], ..]}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "GmmJson", into = "GmmJson")]
pub struct Gmm {
    weights: Vec<f64>,
    means: Vec<DVector<f64>>,
    covariances: Vec<DMatrix<f64>>,
    components: Vec<Gaussian>,
    log_weights: Vec<f64>,
}

/// The serialised form: plain nested arrays, readable in a model file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GmmJson {
    weights: Vec<f64>,
    means: Vec<Vec<f64>>,
    covariances: Vec<Vec<Vec<f64>>>,
}

impl TryFrom<GmmJson> for Gmm {
    type Error = GmmError;

    fn try_from(json: GmmJson) -> Result<Gmm, GmmError> {
        let means = json.means.into_iter().map(DVector::from_vec).collect();
        let mut covariances = Vec::with_capacity(json.covariances.len());
        for (component, rows) in json.covariances.iter().enumerate() {
            let d = rows.len();
            if let Some(row) = rows.iter().find(|r| r.len() != d) {
                return Err(GmmError::InvalidModel(format!(
                    "covariance {component} is not square ({d} rows, a row of {})",
                    row.len()
                )));
            }
            covariances.push(DMatrix::from_fn(d, d, |r, c| rows[r][c]));
        }
        Gmm::new(json.weights, means, covariances)
    }
}

impl From<Gmm> for GmmJson {
    fn from(gmm: Gmm) -> GmmJson {
        GmmJson {
            weights: gmm.weights,
            means: gmm
                .means
                .iter()
                .map(|m| m.iter().copied().collect())
                .collect(),
            covariances: gmm
                .covariances
                .iter()
                .map(|c| {
                    (0..c.nrows())
                        .map(|r| c.row(r).iter().copied().collect())
                        .collect()
                })
                .collect(),
        }
    }
}

impl Gmm {
    /// Checks and factors a mixture: at least one component; equal counts of weights, means and
    /// covariances; one dimension d ≥ 1 throughout; finite weights ≥ 0 summing to 1 (±1e-6,
    /// then renormalised exactly); covariances symmetric and positive definite.
    pub fn new(
        weights: Vec<f64>,
        means: Vec<DVector<f64>>,
        covariances: Vec<DMatrix<f64>>,
    ) -> Result<Gmm, GmmError> {
        let invalid = |m: String| Err(GmmError::InvalidModel(m));
        if weights.is_empty() {
            return invalid("a mixture needs at least one component".into());
        }
        if means.len() != weights.len() || covariances.len() != weights.len() {
            return invalid(format!(
                "{} weights, {} means and {} covariances",
                weights.len(),
                means.len(),
                covariances.len()
            ));
        }
        let d = means[0].len();
        if d == 0 {
            return invalid("means have dimension 0".into());
        }
        if let Some((k, w)) = weights
            .iter()
            .enumerate()
            .find(|(_, w)| !(w.is_finite() && **w >= 0.0))
        {
            return invalid(format!("weight {k} is {w}, not a finite number ≥ 0"));
        }
        let sum: f64 = weights.iter().sum();
        if (sum - 1.0).abs() > WEIGHT_SUM_TOL {
            return invalid(format!("weights sum to {sum}, not 1"));
        }
        let weights: Vec<f64> = weights.iter().map(|w| w / sum).collect();
        let mut components = Vec::with_capacity(weights.len());
        for (k, (mean, cov)) in means.iter().zip(&covariances).enumerate() {
            if mean.len() != d || cov.nrows() != d || cov.ncols() != d {
                return invalid(format!(
                    "component {k}: mean of dimension {}, covariance {}×{}, expected {d} and {d}×{d}",
                    mean.len(),
                    cov.nrows(),
                    cov.ncols()
                ));
            }
            if let Some(v) = mean.iter().chain(cov.iter()).find(|v| !v.is_finite()) {
                return invalid(format!("component {k} has a non-finite parameter ({v})"));
            }
            let scale = cov.diagonal().amax().max(f64::MIN_POSITIVE);
            let asymmetry = (cov - cov.transpose()).amax();
            if asymmetry > SYMMETRY_TOL * scale {
                return invalid(format!(
                    "covariance {k} is not symmetric (off by {asymmetry})"
                ));
            }
            let symmetric = (cov + cov.transpose()) * 0.5;
            let row_major: Vec<f64> = symmetric.transpose().iter().copied().collect();
            let gaussian = Gaussian::new(mean.iter().copied().collect(), &row_major)
                .ok_or(GmmError::NotPositiveDefinite { component: k })?;
            components.push(gaussian);
        }
        let log_weights = weights.iter().map(|w| w.ln()).collect();
        Ok(Gmm {
            weights,
            means,
            covariances,
            components,
            log_weights,
        })
    }

    /// Builds from flat row-major parameters the fits produce (K × d means, K × d × d
    /// covariances) and already-factored components.
    pub(crate) fn from_factored(weights: Vec<f64>, components: Vec<Gaussian>, covs: &[f64]) -> Gmm {
        let d = components.first().map_or(0, |g| g.mean.len());
        let means = components
            .iter()
            .map(|g| DVector::from_column_slice(&g.mean))
            .collect();
        let covariances = (0..components.len())
            .map(|k| DMatrix::from_row_slice(d, d, &covs[k * d * d..(k + 1) * d * d]))
            .collect();
        let log_weights = weights.iter().map(|w| w.ln()).collect();
        Gmm {
            weights,
            means,
            covariances,
            components,
            log_weights,
        }
    }

    /// Dimension of the points the mixture is over.
    pub fn dim(&self) -> usize {
        self.means.first().map_or(0, |m| m.len())
    }

    /// Number of components.
    pub fn n_components(&self) -> usize {
        self.weights.len()
    }

    /// Mixture weights (sum to 1).
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Component means.
    pub fn means(&self) -> &[DVector<f64>] {
        &self.means
    }

    /// Component covariances (symmetric positive definite).
    pub fn covariances(&self) -> &[DMatrix<f64>] {
        &self.covariances
    }

    /// ln p(x), by log-sum-exp over components so it stays finite far from every component.
    /// NaN if `x` has the wrong dimension or a non-finite coordinate (see [`Gmm::try_log_pdf`]).
    pub fn log_pdf(&self, x: &[f64]) -> f64 {
        self.try_log_pdf(x).unwrap_or(f64::NAN)
    }

    /// ln p(x), or an error naming what is wrong with `x`.
    pub fn try_log_pdf(&self, x: &[f64]) -> Result<f64, GmmError> {
        if x.len() != self.dim() {
            return Err(GmmError::DimensionMismatch {
                index: 0,
                expected: self.dim(),
                found: x.len(),
            });
        }
        if let Some((coordinate, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(GmmError::NonFinite {
                index: 0,
                coordinate,
                value,
            });
        }
        // Scoring calls this per surface point and keypoint: keep small dimensions off the heap.
        let mut stack = [0.0; 8];
        let mut heap = Vec::new();
        let scratch: &mut [f64] = if x.len() <= stack.len() {
            &mut stack[..x.len()]
        } else {
            heap.resize(x.len(), 0.0);
            &mut heap
        };
        // Streaming log-sum-exp: rescale the running sum whenever a larger term arrives.
        let (mut max, mut sum) = (f64::NEG_INFINITY, 0.0);
        for (g, lw) in self.components.iter().zip(&self.log_weights) {
            let t = lw + g.log_pdf(x, scratch);
            if t == f64::NEG_INFINITY {
                continue;
            }
            if t > max {
                sum = sum * (max - t).exp() + 1.0;
                max = t;
            } else {
                sum += (t - max).exp();
            }
        }
        Ok(max + sum.ln())
    }

    /// Mean of ln p(x) over `data` (the held-out score scikit-learn's `score()` reports for a
    /// `GaussianMixture`). NaN for empty data or any point [`Gmm::log_pdf`] rejects.
    pub fn mean_log_likelihood(&self, data: &[Vec<f64>]) -> f64 {
        if data.is_empty() {
            return f64::NAN;
        }
        data.iter().map(|x| self.log_pdf(x)).sum::<f64>() / data.len() as f64
    }

    /// `count` points drawn from the mixture.
    pub fn sample<R: Rng>(&self, count: usize, rng: &mut R) -> Vec<Vec<f64>> {
        let d = self.dim();
        (0..count)
            .map(|_| {
                let u: f64 = rng.random();
                let mut acc = 0.0;
                let k = self
                    .weights
                    .iter()
                    .position(|w| {
                        acc += w;
                        acc > u
                    })
                    .unwrap_or(self.weights.len() - 1);
                let g = &self.components[k];
                let z: Vec<f64> = (0..d).map(|_| rng.sample(StandardNormal)).collect();
                (0..d)
                    .map(|r| g.mean[r] + (0..=r).map(|c| g.chol[r * d + c] * z[c]).sum::<f64>())
                    .collect()
            })
            .collect()
    }
}
