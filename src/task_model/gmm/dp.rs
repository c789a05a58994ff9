//! Variational Dirichlet-process Gaussian mixture (truncated stick-breaking, full
//! covariances), the model scikit-learn's `BayesianGaussianMixture` fits with
//! `weight_concentration_prior_type="dirichlet_process"`.
//!
//! Variational posterior per component k of the truncation K: stick fraction
//! vₖ ~ Beta(aₖ, bₖ), precision Λₖ ~ Wishart(Wₖ, νₖ), mean μₖ | Λₖ ~ N(mₖ, (βₖΛₖ)⁻¹).
//! Coordinate ascent alternates responsibilities (E-step) with those posteriors (M-step,
//! Bishop, PRML §10.2, with the stick-breaking weights of Blei & Jordan 2006). As in
//! scikit-learn, the covariance carried around is Cₖ = (νₖWₖ)⁻¹, the lower bound drops the
//! terms that do not change during the fit, and its change (in total nats, not per point)
//! is the convergence test.

use super::kmeans::kmeans_labels;
use super::linalg::{add_outer, e_step, Data, Gaussian, Stats};
use super::special::{digamma, ln_beta, ln_gamma};
use super::{FitReport, Gmm, GmmError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Settings of [`fit_dp`]. `None` priors take scikit-learn's defaults, stated per field.
#[derive(Debug, Clone, PartialEq)]
pub struct DpConfig {
    /// Truncation level K: the most components the posterior may use (≥ 1). Lowered to the
    /// number of distinct data points if there are fewer.
    pub max_components: usize,
    /// Concentration α of the stick-breaking prior (> 0); default 1 / K. Smaller values favour
    /// fewer components.
    pub weight_concentration_prior: Option<f64>,
    /// β₀ of the Normal prior on means (> 0); default 1. The prior mean is the data mean.
    pub mean_precision_prior: Option<f64>,
    /// ν₀ of the Wishart prior (> d − 1); default d. Its scale W₀⁻¹ is the data covariance.
    pub degrees_of_freedom_prior: Option<f64>,
    /// Coordinate-ascent iterations at most (≥ 1). Default 500, not scikit-learn's 100: the
    /// sweeps that merge a component split across two often run past 100 (scikit-learn then
    /// stops with a ConvergenceWarning and keeps the split), and here a sweep costs
    /// microseconds.
    pub max_iter: usize,
    /// Stop when the lower bound changes by less than this (total nats, as scikit-learn).
    pub tol: f64,
    /// Added to covariance diagonals (≥ 0).
    pub reg_covar: f64,
    /// Components with an expected weight below this are removed (in [0, 1)).
    pub prune_weight: f64,
    /// Seed of the k-means++ initialisation.
    pub seed: u64,
}

impl Default for DpConfig {
    fn default() -> Self {
        DpConfig {
            max_components: 10,
            weight_concentration_prior: None,
            mean_precision_prior: None,
            degrees_of_freedom_prior: None,
            max_iter: 500,
            tol: 1e-3,
            reg_covar: 1e-6,
            prune_weight: 0.01,
            seed: 0,
        }
    }
}

/// The prior, resolved against the data.
struct Prior {
    alpha: f64,
    beta: f64,
    nu: f64,
    mean: Vec<f64>,
    /// W₀⁻¹, d × d row-major.
    scale: Vec<f64>,
}

impl DpConfig {
    fn prior(&self, data: &Data, k: usize) -> Result<Prior, GmmError> {
        let bad = |m: String| Err(GmmError::InvalidConfig(m));
        let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if self.max_components == 0 {
            return bad("max_components must be at least 1".into());
        }
        if self.max_iter == 0 {
            return bad("max_iter must be at least 1".into());
        }
        if !finite_nonneg(self.tol) || !finite_nonneg(self.reg_covar) {
            return bad(format!(
                "tol ({}) and reg_covar ({}) must be finite and ≥ 0",
                self.tol, self.reg_covar
            ));
        }
        if !(finite_nonneg(self.prune_weight) && self.prune_weight < 1.0) {
            return bad(format!(
                "prune_weight must be in [0, 1), got {}",
                self.prune_weight
            ));
        }
        let d = data.d as f64;
        let alpha = self.weight_concentration_prior.unwrap_or(1.0 / k as f64);
        let beta = self.mean_precision_prior.unwrap_or(1.0);
        let nu = self.degrees_of_freedom_prior.unwrap_or(d);
        if !(alpha.is_finite() && alpha > 0.0) {
            return bad(format!(
                "weight_concentration_prior must be > 0, got {alpha}"
            ));
        }
        if !(beta.is_finite() && beta > 0.0) {
            return bad(format!("mean_precision_prior must be > 0, got {beta}"));
        }
        if !(nu.is_finite() && nu > d - 1.0) {
            return bad(format!(
                "degrees_of_freedom_prior must be > dimension − 1 = {}, got {nu}",
                d - 1.0
            ));
        }
        let mut scale = data.covariance();
        (0..data.d).for_each(|i| scale[i * data.d + i] += self.reg_covar);
        Ok(Prior {
            alpha,
            beta,
            nu,
            mean: data.mean(),
            scale,
        })
    }
}

/// Variational posterior parameters.
struct Posterior {
    /// Beta(aₖ, bₖ) of the stick fractions.
    a: Vec<f64>,
    b: Vec<f64>,
    /// βₖ, νₖ.
    beta: Vec<f64>,
    nu: Vec<f64>,
    /// N(mₖ, Cₖ) with Cₖ = (νₖWₖ)⁻¹.
    components: Vec<Gaussian>,
    /// Cₖ, K × d × d row-major.
    covs: Vec<f64>,
}

/// Fits a Dirichlet-process mixture to `data` and returns the predictive mixture of
/// Gaussians at the posterior (see the module header), pruned of unused components.
///
/// Errors: bad configuration or prior, empty / ragged / non-finite data, or a covariance that
/// cannot be factored (only possible with `reg_covar` = 0 on degenerate data).
pub fn fit_dp(data: &[Vec<f64>], config: &DpConfig) -> Result<Gmm, GmmError> {
    fit_dp_report(data, config).map(|r| r.gmm)
}

/// [`fit_dp`] with iteration count, convergence flag, lower-bound trace and pruned count.
pub fn fit_dp_report(rows: &[Vec<f64>], config: &DpConfig) -> Result<FitReport, GmmError> {
    let data = Data::from_rows(rows)?;
    let k = config.max_components.min(data.distinct_rows());
    let prior = config.prior(&data, k.max(1))?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let labels = kmeans_labels(&data, k, &mut rng)?;
    let mut resp = vec![0.0; data.n * k];
    for (i, &l) in labels.iter().enumerate() {
        resp[i * k + l] = 1.0;
    }
    let mut log_norm = vec![0.0; data.n];
    let mut post = update(&data, &resp, k, &prior, config.reg_covar)?;
    let mut objective = Vec::new();
    let mut previous = f64::NEG_INFINITY;
    let mut converged = false;
    for _ in 0..config.max_iter {
        let offsets = log_offsets(&post, data.d);
        e_step(&data, &post.components, &offsets, &mut resp, &mut log_norm);
        post = update(&data, &resp, k, &prior, config.reg_covar)?;
        let bound = lower_bound(&resp, &post, data.d);
        objective.push(bound);
        if (bound - previous).abs() < config.tol {
            converged = true;
            break;
        }
        previous = bound;
    }
    let (gmm, pruned) = predictive(post, config.prune_weight, data.d);
    Ok(FitReport {
        gmm,
        iterations: objective.len(),
        converged,
        objective,
        pruned,
    })
}

/// M-step: posterior parameters from the responsibilities (PRML eq. 10.58–10.63; νₖ = ν₀ + Nₖ).
fn update(
    data: &Data,
    resp: &[f64],
    k: usize,
    prior: &Prior,
    reg_covar: f64,
) -> Result<Posterior, GmmError> {
    let d = data.d;
    let stats = Stats::new(data, resp, k, reg_covar);
    let nk = &stats.nk;
    let a: Vec<f64> = nk.iter().map(|n| 1.0 + n).collect();
    // bₖ = α + Σ_{j>k} Nⱼ: the mass the later sticks took.
    let mut b = vec![prior.alpha; k];
    let mut tail = 0.0;
    for j in (0..k).rev() {
        b[j] += tail;
        tail += nk[j];
    }
    let beta: Vec<f64> = nk.iter().map(|n| prior.beta + n).collect();
    let nu: Vec<f64> = nk.iter().map(|n| prior.nu + n).collect();
    let mut covs = vec![0.0; k * d * d];
    let mut components = Vec::with_capacity(k);
    let mut diff = vec![0.0; d];
    for j in 0..k {
        let xk = stats.mean(j, d);
        let mean: Vec<f64> = xk
            .iter()
            .zip(&prior.mean)
            .map(|(x, m0)| (prior.beta * m0 + nk[j] * x) / beta[j])
            .collect();
        let cov = &mut covs[j * d * d..(j + 1) * d * d];
        for ((c, p), s) in cov.iter_mut().zip(&prior.scale).zip(stats.cov(j, d)) {
            *c = p + nk[j] * s;
        }
        for ((t, x), m0) in diff.iter_mut().zip(xk).zip(&prior.mean) {
            *t = x - m0;
        }
        add_outer(cov, &diff, nk[j] * prior.beta / beta[j]);
        cov.iter_mut().for_each(|c| *c /= nu[j]);
        let g = Gaussian::new(mean, cov).ok_or(GmmError::NotPositiveDefinite { component: j })?;
        components.push(g);
    }
    Ok(Posterior {
        a,
        b,
        beta,
        nu,
        components,
        covs,
    })
}

/// Per-component additive terms of the E-step: E[ln πₖ] + ½ E[ln det Λₖ] − ½ ln det Cₖ⁻¹
/// − d / (2βₖ), so that adding ln N(x | mₖ, Cₖ) gives E[ln πₖ N(x | μₖ, Λₖ⁻¹)].
fn log_offsets(post: &Posterior, d: usize) -> Vec<f64> {
    let df = d as f64;
    let mut stick_tail = 0.0;
    (0..post.a.len())
        .map(|k| {
            let ds = digamma(post.a[k] + post.b[k]);
            let log_weight = digamma(post.a[k]) - ds + stick_tail;
            stick_tail += digamma(post.b[k]) - ds;
            let nu = post.nu[k];
            // E[ln det Λ] − ln det(νW) = Σᵢ ψ((ν − i)/2) + d ln 2 − d ln ν
            let log_lambda =
                df * 2f64.ln() + (0..d).map(|i| digamma(0.5 * (nu - i as f64))).sum::<f64>();
            log_weight - 0.5 * df * nu.ln() + 0.5 * (log_lambda - df / post.beta[k])
        })
        .collect()
}

/// scikit-learn's variational lower bound (up to constants): entropy of the responsibilities
/// plus the Wishart and Beta normalisers and the mean-precision term of the posterior.
fn lower_bound(resp: &[f64], post: &Posterior, d: usize) -> f64 {
    let df = d as f64;
    let entropy: f64 = -resp
        .iter()
        .filter(|&&r| r > 0.0)
        .map(|r| r * r.ln())
        .sum::<f64>();
    let mut wishart = 0.0;
    for (g, &nu) in post.components.iter().zip(&post.nu) {
        // ½ ln det W = −½ ln det C − (d/2) ln ν
        let half_log_det_w = -g.half_log_det_cov() - 0.5 * df * nu.ln();
        let log_norm = -(nu * half_log_det_w
            + 0.5 * nu * df * 2f64.ln()
            + (0..d).map(|i| ln_gamma(0.5 * (nu - i as f64))).sum::<f64>());
        wishart += log_norm;
    }
    let beta_norm: f64 = post
        .a
        .iter()
        .zip(&post.b)
        .map(|(a, b)| ln_beta(*a, *b))
        .sum();
    let mean_precision: f64 = post.beta.iter().map(|b| b.ln()).sum();
    entropy - wishart + beta_norm - 0.5 * df * mean_precision
}

/// Expected stick-breaking weights E[vₖ] Πⱼ<ₖ E[1 − vⱼ], renormalised; then drops components
/// below `prune_weight` (keeping at least the heaviest) and renormalises again.
fn predictive(post: Posterior, prune_weight: f64, d: usize) -> (Gmm, usize) {
    let k = post.a.len();
    let mut weights = Vec::with_capacity(k);
    let mut remaining = 1.0;
    for j in 0..k {
        let s = post.a[j] + post.b[j];
        weights.push(remaining * post.a[j] / s);
        remaining *= post.b[j] / s;
    }
    let total: f64 = weights.iter().sum();
    weights.iter_mut().for_each(|w| *w /= total);
    let heaviest = (0..k).fold(
        0,
        |best, j| if weights[j] > weights[best] { j } else { best },
    );
    let keep: Vec<usize> = (0..k)
        .filter(|&j| j == heaviest || weights[j] >= prune_weight)
        .collect();
    let kept_total: f64 = keep.iter().map(|&j| weights[j]).sum();
    let kept_weights = keep.iter().map(|&j| weights[j] / kept_total).collect();
    let mut covs = Vec::with_capacity(keep.len() * d * d);
    for &j in &keep {
        covs.extend_from_slice(&post.covs[j * d * d..(j + 1) * d * d]);
    }
    let mut components: Vec<Option<Gaussian>> = post.components.into_iter().map(Some).collect();
    let kept_components = keep.iter().filter_map(|&j| components[j].take()).collect();
    (
        Gmm::from_factored(kept_weights, kept_components, &covs),
        k - keep.len(),
    )
}
