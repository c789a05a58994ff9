//! Gaussian mixture models for the task models (sec. III-C): the paper fits one mixture per
//! keypoint over the encoded exemplar grasp points with "an existing software implementation
//! of Dirichlet Process inference and Expectation Maximisation" (scikit-learn, ref. [34]).
//! This module reimplements both in Rust so nothing runs Python at run time.
//!
//! * [`fit_em`]: maximum likelihood by EM with full covariances, as scikit-learn's
//!   `GaussianMixture(covariance_type="full", init_params="kmeans")`: greedy k-means++ and
//!   Lloyd iterations give hard initial responsibilities, `reg_covar` is added to every
//!   covariance diagonal, convergence is on the change of the mean log-likelihood, and the best
//!   of `n_init` restarts is kept.
//! * [`fit_dp`]: variational inference for a truncated Dirichlet-process mixture with a
//!   stick-breaking prior and Normal–Wishart component priors, following scikit-learn's
//!   `BayesianGaussianMixture(weight_concentration_prior_type="dirichlet_process",
//!   covariance_type="full")` update for update (same defaults, same lower bound, same
//!   convergence test), then pruning components the data did not use.
//!
//! Departures, and why:
//! * **Predictive density.** The `Gmm` a DP fit returns is the mixture of Gaussians at the
//!   variational posterior: weights are the expected stick-breaking weights, means the
//!   posterior means mₖ, covariances (νₖWₖ)⁻¹, the inverse of the expected precision. These
//!   are exactly scikit-learn's `weights_`, `means_` and `covariances_`. The exact posterior
//!   predictive would be a mixture of Student-t densities; with hundreds of points per
//!   component (νₖ large) the two differ negligibly, and the Gaussian form shares one `Gmm`
//!   type, JSON file and density code with EM. Note that scikit-learn's
//!   `BayesianGaussianMixture.score()` is *not* this density: it averages
//!   ln Σₖ exp(E[ln πₖ] + E[ln N(x | μₖ, Λₖ)]), which by Jensen's inequality lies below the
//!   log of a normalised density. The benchmark script compares both against ours.
//! * **Pruning.** Components whose weight falls below `prune_weight` are removed and the
//!   weights renormalised, so a model file holds only the components the data supports.
//! * **Robustness.** scikit-learn raises on data with fewer distinct points than components;
//!   `fit_em` returns [`GmmError::TooFewPoints`], while `fit_dp` (whose component count is only
//!   an upper bound) truncates to the number of distinct points. `reg_covar` is also added to
//!   the DP's covariance prior so duplicate or collinear data cannot make an unused
//!   component's covariance singular. A component EM empties completely is re-seeded at the
//!   worst-explained point instead of dividing by zero.
//!
//! Everything random draws from `ChaCha8Rng::seed_from_u64(seed)`, and the fits are
//! sequential, so a seed fixes the result bit for bit.

mod dp;
mod em;
mod kmeans;
mod linalg;
mod model;
mod special;
#[cfg(test)]
mod tests;

pub use dp::{fit_dp, fit_dp_report, DpConfig};
pub use em::{fit_em, fit_em_report, EmConfig};
pub use model::Gmm;

/// What can go wrong fitting, building or evaluating a mixture.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GmmError {
    /// No data points.
    #[error("no data points to fit a mixture to")]
    EmptyData,
    /// Points with no coordinates.
    #[error("data points have no coordinates (dimension 0)")]
    ZeroDimension,
    /// A point of the wrong dimension.
    #[error("data point {index} has {found} coordinates, expected {expected}")]
    DimensionMismatch {
        /// Which point.
        index: usize,
        /// Dimension of the first point (or of the mixture).
        expected: usize,
        /// Dimension of this point.
        found: usize,
    },
    /// A NaN or infinite coordinate.
    #[error("data point {index} has a non-finite coordinate {coordinate} ({value})")]
    NonFinite {
        /// Which point.
        index: usize,
        /// Which coordinate.
        coordinate: usize,
        /// Its value.
        value: f64,
    },
    /// Not enough distinct points for the requested number of components.
    #[error(
        "{components} components need at least {components} distinct data points, got {distinct}"
    )]
    TooFewPoints {
        /// Components requested.
        components: usize,
        /// Distinct points in the data.
        distinct: usize,
    },
    /// A configuration value out of range.
    #[error("invalid mixture configuration: {0}")]
    InvalidConfig(String),
    /// A covariance could not be factored.
    #[error("covariance of component {component} is not positive definite (increase reg_covar, or the data are degenerate)")]
    NotPositiveDefinite {
        /// Which component.
        component: usize,
    },
    /// Parameters that do not form a mixture (e.g. from a bad model file).
    #[error("invalid mixture parameters: {0}")]
    InvalidModel(String),
}

/// A fitted mixture with how the fit went, for diagnostics and benchmarks.
#[derive(Debug, Clone)]
pub struct FitReport {
    /// The fitted mixture (after pruning, for the DP fit).
    pub gmm: Gmm,
    /// Iterations of the kept run.
    pub iterations: usize,
    /// Whether the kept run met its tolerance before `max_iter`.
    pub converged: bool,
    /// The convergence objective per iteration of the kept run: mean log-likelihood (EM) or
    /// the variational lower bound as scikit-learn computes it (DP).
    pub objective: Vec<f64>,
    /// Components removed for falling below `prune_weight` (always 0 for EM).
    pub pruned: usize,
}
