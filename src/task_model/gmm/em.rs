//! Maximum-likelihood mixture fit by expectation–maximisation with full covariances.

use super::kmeans::kmeans_labels;
use super::linalg::{e_step, Data, Gaussian, Stats};
use super::{FitReport, Gmm, GmmError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A component whose soft count falls below this (a millionth of a point) is empty.
const EMPTY_COMPONENT: f64 = 1e-6;

/// Settings of [`fit_em`]; the defaults are scikit-learn's `GaussianMixture` defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct EmConfig {
    /// Number of components K (≥ 1).
    pub components: usize,
    /// EM iterations per restart at most (≥ 1).
    pub max_iter: usize,
    /// Stop when the mean log-likelihood per point changes by less than this (nats).
    pub tol: f64,
    /// Added to every covariance diagonal, keeping covariances positive definite (≥ 0).
    pub reg_covar: f64,
    /// Restarts from different k-means++ seeds; the best final log-likelihood is kept (≥ 1).
    pub n_init: usize,
    /// Seed of the k-means++ draws.
    pub seed: u64,
}

impl Default for EmConfig {
    fn default() -> Self {
        EmConfig {
            components: 1,
            max_iter: 100,
            tol: 1e-3,
            reg_covar: 1e-6,
            n_init: 1,
            seed: 0,
        }
    }
}

impl EmConfig {
    fn validate(&self) -> Result<(), GmmError> {
        let bad = |m: &str| Err(GmmError::InvalidConfig(m.to_string()));
        if self.components == 0 {
            return bad("components must be at least 1");
        }
        if self.max_iter == 0 {
            return bad("max_iter must be at least 1");
        }
        if self.n_init == 0 {
            return bad("n_init must be at least 1");
        }
        if !(self.tol.is_finite() && self.tol >= 0.0) {
            return bad("tol must be a finite number ≥ 0");
        }
        if !(self.reg_covar.is_finite() && self.reg_covar >= 0.0) {
            return bad("reg_covar must be a finite number ≥ 0");
        }
        Ok(())
    }
}

/// Fits a K-component full-covariance mixture to `data` (one row per point) by EM.
///
/// Errors: bad configuration, empty / ragged / non-finite data, fewer distinct points than
/// components, or a covariance that cannot be factored (only possible with `reg_covar` = 0).
pub fn fit_em(data: &[Vec<f64>], config: &EmConfig) -> Result<Gmm, GmmError> {
    fit_em_report(data, config).map(|r| r.gmm)
}

/// [`fit_em`] with iteration count, convergence flag and the log-likelihood trace.
pub fn fit_em_report(rows: &[Vec<f64>], config: &EmConfig) -> Result<FitReport, GmmError> {
    config.validate()?;
    let data = Data::from_rows(rows)?;
    let distinct = data.distinct_rows();
    if distinct < config.components {
        return Err(GmmError::TooFewPoints {
            components: config.components,
            distinct,
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut best: Option<Run> = None;
    let mut first_error = None;
    for _ in 0..config.n_init {
        match run_once(&data, config, &mut rng) {
            Ok(run) => {
                if best
                    .as_ref()
                    .is_none_or(|b| run.final_objective() > b.final_objective())
                {
                    best = Some(run);
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    match (best, first_error) {
        (Some(run), _) => Ok(FitReport {
            gmm: Gmm::from_factored(run.state.weights, run.state.components, &run.state.covs),
            iterations: run.objective.len(),
            converged: run.converged,
            objective: run.objective,
            pruned: 0,
        }),
        (None, Some(e)) => Err(e),
        (None, None) => Err(GmmError::InvalidConfig("n_init must be at least 1".into())),
    }
}

/// Mixture parameters between iterations.
struct State {
    weights: Vec<f64>,
    log_weights: Vec<f64>,
    components: Vec<Gaussian>,
    /// K × d × d row-major.
    covs: Vec<f64>,
}

struct Run {
    state: State,
    objective: Vec<f64>,
    converged: bool,
}

impl Run {
    fn final_objective(&self) -> f64 {
        self.objective.last().copied().unwrap_or(f64::NEG_INFINITY)
    }
}

fn run_once(data: &Data, config: &EmConfig, rng: &mut ChaCha8Rng) -> Result<Run, GmmError> {
    let (n, k) = (data.n, config.components);
    let labels = kmeans_labels(data, k, rng)?;
    let mut resp = vec![0.0; n * k];
    for (i, &l) in labels.iter().enumerate() {
        resp[i * k + l] = 1.0;
    }
    let mut log_norm = vec![0.0; n];
    let mut state = m_step(data, &resp, k, config.reg_covar, None)?;
    let mut objective = Vec::new();
    let mut previous = f64::NEG_INFINITY;
    let mut converged = false;
    for _ in 0..config.max_iter {
        let total = e_step(
            data,
            &state.components,
            &state.log_weights,
            &mut resp,
            &mut log_norm,
        );
        let mean_ll = total / n as f64;
        state = m_step(data, &resp, k, config.reg_covar, Some(&log_norm))?;
        objective.push(mean_ll);
        if (mean_ll - previous).abs() < config.tol {
            converged = true;
            break;
        }
        previous = mean_ll;
    }
    Ok(Run {
        state,
        objective,
        converged,
    })
}

/// M-step: weights, means and regularised covariances from the responsibilities. Empty
/// components are re-seeded at the worst-explained points (lowest `log_norm`) with the mean
/// covariance of the others, so K stays as asked and nothing divides by zero.
fn m_step(
    data: &Data,
    resp: &[f64],
    k: usize,
    reg_covar: f64,
    log_norm: Option<&[f64]>,
) -> Result<State, GmmError> {
    let d = data.d;
    let mut stats = Stats::new(data, resp, k, reg_covar);
    let empty: Vec<usize> = (0..k).filter(|&j| stats.nk[j] < EMPTY_COMPONENT).collect();
    if !empty.is_empty() {
        let used: Vec<usize> = (0..k).filter(|&j| stats.nk[j] >= EMPTY_COMPONENT).collect();
        let mut pooled = vec![0.0; d * d];
        for &j in &used {
            pooled
                .iter_mut()
                .zip(stats.cov(j, d))
                .for_each(|(p, c)| *p += c / used.len() as f64);
        }
        if used.is_empty() {
            pooled = data.covariance();
            (0..d).for_each(|i| pooled[i * d + i] += reg_covar);
        }
        let mut worst: Vec<usize> = (0..data.n).collect();
        if let Some(ln) = log_norm {
            worst.sort_by(|&a, &b| ln[a].total_cmp(&ln[b]));
        }
        for (&j, &i) in empty.iter().zip(&worst) {
            stats.nk[j] = 1.0;
            stats.means[j * d..(j + 1) * d].copy_from_slice(data.row(i));
            stats.covs[j * d * d..(j + 1) * d * d].copy_from_slice(&pooled);
        }
    }
    let total: f64 = stats.nk.iter().sum();
    let weights: Vec<f64> = stats.nk.iter().map(|c| c / total).collect();
    let log_weights = weights.iter().map(|w| w.ln()).collect();
    let components = (0..k)
        .map(|j| {
            Gaussian::new(stats.mean(j, d).to_vec(), stats.cov(j, d))
                .ok_or(GmmError::NotPositiveDefinite { component: j })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(State {
        weights,
        log_weights,
        components,
        covs: stats.covs,
    })
}
