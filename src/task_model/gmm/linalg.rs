//! Dense helpers for the mixture fits: validated data matrix, Cholesky-factored Gaussians,
//! log-sum-exp, weighted sufficient statistics.
//!
//! The features are small (3–5-D) and the inner loops run n × K times per iteration, so
//! everything works on flat row-major `f64` slices instead of allocating nalgebra vectors per
//! point; nalgebra types appear only at the `Gmm` boundary.

use super::GmmError;
use std::f64::consts::PI;

/// Training data as an n × d row-major matrix, checked to be finite and rectangular.
#[derive(Debug, Clone)]
pub(crate) struct Data {
    pub n: usize,
    pub d: usize,
    pub x: Vec<f64>,
}

impl Data {
    /// Checks the rows (non-empty, same non-zero length, finite) and packs them.
    pub fn from_rows(rows: &[Vec<f64>]) -> Result<Data, GmmError> {
        let first = rows.first().ok_or(GmmError::EmptyData)?;
        let d = first.len();
        if d == 0 {
            return Err(GmmError::ZeroDimension);
        }
        let mut x = Vec::with_capacity(rows.len() * d);
        for (index, row) in rows.iter().enumerate() {
            if row.len() != d {
                return Err(GmmError::DimensionMismatch {
                    index,
                    expected: d,
                    found: row.len(),
                });
            }
            if let Some((coordinate, &value)) = row.iter().enumerate().find(|(_, v)| !v.is_finite())
            {
                return Err(GmmError::NonFinite {
                    index,
                    coordinate,
                    value,
                });
            }
            x.extend_from_slice(row);
        }
        Ok(Data {
            n: rows.len(),
            d,
            x,
        })
    }

    /// Row `i` of the matrix.
    #[inline]
    pub fn row(&self, i: usize) -> &[f64] {
        &self.x[i * self.d..(i + 1) * self.d]
    }

    /// Column means.
    pub fn mean(&self) -> Vec<f64> {
        let mut mean = vec![0.0; self.d];
        for i in 0..self.n {
            for (m, v) in mean.iter_mut().zip(self.row(i)) {
                *m += v;
            }
        }
        mean.iter_mut().for_each(|m| *m /= self.n as f64);
        mean
    }

    /// Sample covariance with the n − 1 divisor (numpy's `np.cov`); zero for a single point.
    pub fn covariance(&self) -> Vec<f64> {
        let d = self.d;
        let mean = self.mean();
        let mut cov = vec![0.0; d * d];
        if self.n < 2 {
            return cov;
        }
        let mut diff = vec![0.0; d];
        for i in 0..self.n {
            for ((t, v), m) in diff.iter_mut().zip(self.row(i)).zip(&mean) {
                *t = v - m;
            }
            add_outer(&mut cov, &diff, 1.0);
        }
        let scale = 1.0 / (self.n - 1) as f64;
        cov.iter_mut().for_each(|c| *c *= scale);
        cov
    }

    /// Number of distinct rows (bitwise comparison), the most clusters any partition can have.
    pub fn distinct_rows(&self) -> usize {
        let mut order: Vec<usize> = (0..self.n).collect();
        order.sort_by(|&a, &b| {
            self.row(a)
                .iter()
                .zip(self.row(b))
                .map(|(p, q)| p.total_cmp(q))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        1 + order
            .windows(2)
            .filter(|w| self.row(w[0]) != self.row(w[1]))
            .count()
    }
}

/// `m += scale · v vᵀ` for a d × d row-major `m`.
#[inline]
pub(crate) fn add_outer(m: &mut [f64], v: &[f64], scale: f64) {
    let d = v.len();
    for (r, &vr) in v.iter().enumerate() {
        let s = scale * vr;
        for (c, &vc) in v.iter().enumerate() {
            m[r * d + c] += s * vc;
        }
    }
}

/// Lower Cholesky factor L (row-major) with L Lᵀ = a, or `None` when `a` is not positive
/// definite (or not finite).
pub(crate) fn cholesky(a: &[f64], d: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; d * d];
    for r in 0..d {
        for c in 0..=r {
            let mut s = a[r * d + c];
            for k in 0..c {
                s -= l[r * d + k] * l[c * d + k];
            }
            if r == c {
                if !(s.is_finite() && s > 0.0) {
                    return None;
                }
                l[r * d + c] = s.sqrt();
            } else {
                l[r * d + c] = s / l[c * d + c];
            }
        }
    }
    Some(l)
}

/// A Gaussian kept as mean and the Cholesky factor of its covariance, for fast log densities.
#[derive(Debug, Clone)]
pub(crate) struct Gaussian {
    pub mean: Vec<f64>,
    /// Lower Cholesky factor of the covariance, row-major.
    pub chol: Vec<f64>,
    /// −(d/2) ln 2π − ½ ln det Σ: the log density at the mean.
    pub log_norm: f64,
}

impl Gaussian {
    /// Factors `cov`; `None` if it is not positive definite.
    pub fn new(mean: Vec<f64>, cov: &[f64]) -> Option<Gaussian> {
        let d = mean.len();
        let chol = cholesky(cov, d)?;
        let half_log_det: f64 = (0..d).map(|i| chol[i * d + i].ln()).sum();
        let log_norm = -0.5 * d as f64 * (2.0 * PI).ln() - half_log_det;
        Some(Gaussian {
            mean,
            chol,
            log_norm,
        })
    }

    /// ½ ln det Σ.
    pub fn half_log_det_cov(&self) -> f64 {
        let d = self.mean.len();
        (0..d).map(|i| self.chol[i * d + i].ln()).sum()
    }

    /// (x − μ)ᵀ Σ⁻¹ (x − μ) by forward substitution L y = x − μ; `scratch` has length d.
    #[inline]
    pub fn mahalanobis_sq(&self, x: &[f64], scratch: &mut [f64]) -> f64 {
        let d = self.mean.len();
        let mut total = 0.0;
        for r in 0..d {
            let row = &self.chol[r * d..r * d + r + 1];
            let mut s = x[r] - self.mean[r];
            for (k, l) in row[..r].iter().enumerate() {
                s -= l * scratch[k];
            }
            let y = s / row[r];
            scratch[r] = y;
            total += y * y;
        }
        total
    }

    /// ln N(x | μ, Σ).
    #[inline]
    pub fn log_pdf(&self, x: &[f64], scratch: &mut [f64]) -> f64 {
        self.log_norm - 0.5 * self.mahalanobis_sq(x, scratch)
    }
}

/// ln Σ exp(vᵢ) without overflow; −∞ for an empty slice or when every term is −∞.
pub(crate) fn log_sum_exp(v: &[f64]) -> f64 {
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY || max.is_nan() {
        return max;
    }
    if max == f64::INFINITY {
        return f64::INFINITY;
    }
    max + v.iter().map(|x| (x - max).exp()).sum::<f64>().ln()
}

/// One E-step: `log_resp[i·K + k] = offsets[k] + ln N(xᵢ | component k)` normalised over k,
/// then exponentiated in place into responsibilities. Writes each point's normaliser into
/// `log_norm` and returns their sum.
pub(crate) fn e_step(
    data: &Data,
    components: &[Gaussian],
    offsets: &[f64],
    resp: &mut [f64],
    log_norm: &mut [f64],
) -> f64 {
    let k = components.len();
    let mut scratch = vec![0.0; data.d];
    let mut total = 0.0;
    for i in 0..data.n {
        let x = data.row(i);
        let row = &mut resp[i * k..(i + 1) * k];
        for ((r, g), off) in row.iter_mut().zip(components).zip(offsets) {
            *r = off + g.log_pdf(x, &mut scratch);
        }
        let norm = log_sum_exp(row);
        if norm.is_finite() {
            row.iter_mut().for_each(|r| *r = (*r - norm).exp());
        } else {
            // Every component underflowed: share the point equally rather than produce NaN.
            row.iter_mut().for_each(|r| *r = 1.0 / k as f64);
        }
        log_norm[i] = norm;
        total += norm;
    }
    total
}

/// Responsibility-weighted sufficient statistics (scikit-learn's
/// `_estimate_gaussian_parameters`): per component the soft count `nk` (plus 10 ε so empty
/// components divide safely), the weighted mean, and the weighted covariance with `reg_covar`
/// added to its diagonal.
pub(crate) struct Stats {
    pub nk: Vec<f64>,
    /// K × d, row-major.
    pub means: Vec<f64>,
    /// K × d × d, row-major.
    pub covs: Vec<f64>,
}

impl Stats {
    /// Statistics of `data` under the n × K responsibilities `resp`.
    pub fn new(data: &Data, resp: &[f64], k: usize, reg_covar: f64) -> Stats {
        let d = data.d;
        let mut nk = vec![10.0 * f64::EPSILON; k];
        let mut means = vec![0.0; k * d];
        for i in 0..data.n {
            let x = data.row(i);
            for (j, &r) in resp[i * k..(i + 1) * k].iter().enumerate() {
                if r == 0.0 {
                    continue;
                }
                nk[j] += r;
                for (m, v) in means[j * d..(j + 1) * d].iter_mut().zip(x) {
                    *m += r * v;
                }
            }
        }
        for j in 0..k {
            means[j * d..(j + 1) * d]
                .iter_mut()
                .for_each(|m| *m /= nk[j]);
        }
        let mut covs = vec![0.0; k * d * d];
        let mut diff = vec![0.0; d];
        for i in 0..data.n {
            let x = data.row(i);
            for (j, &r) in resp[i * k..(i + 1) * k].iter().enumerate() {
                if r == 0.0 {
                    continue;
                }
                for ((t, v), m) in diff.iter_mut().zip(x).zip(&means[j * d..(j + 1) * d]) {
                    *t = v - m;
                }
                add_outer(&mut covs[j * d * d..(j + 1) * d * d], &diff, r);
            }
        }
        for j in 0..k {
            let cov = &mut covs[j * d * d..(j + 1) * d * d];
            cov.iter_mut().for_each(|c| *c /= nk[j]);
            for i in 0..d {
                cov[i * d + i] += reg_covar;
            }
        }
        Stats { nk, means, covs }
    }

    /// Mean of component `j`.
    pub fn mean(&self, j: usize, d: usize) -> &[f64] {
        &self.means[j * d..(j + 1) * d]
    }

    /// Covariance of component `j` (d × d row-major).
    pub fn cov(&self, j: usize, d: usize) -> &[f64] {
        &self.covs[j * d * d..(j + 1) * d * d]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_reconstructs_and_rejects_indefinite() {
        let a = [4.0, 2.0, 0.4, 2.0, 5.0, 1.0, 0.4, 1.0, 3.0];
        let l = cholesky(&a, 3).expect("positive definite");
        for r in 0..3 {
            for c in 0..3 {
                let s: f64 = (0..3).map(|k| l[r * 3 + k] * l[c * 3 + k]).sum();
                assert!((s - a[r * 3 + c]).abs() < 1e-12);
            }
        }
        assert!(cholesky(&[1.0, 2.0, 2.0, 1.0], 2).is_none());
        assert!(cholesky(&[f64::NAN], 1).is_none());
    }

    #[test]
    fn gaussian_log_pdf_matches_closed_form() {
        // Diagonal 2-D Gaussian, σ = (0.5, 2): ln N = −ln 2π − ln(σ₁σ₂) − ½ Σ (Δ/σ)².
        let g = Gaussian::new(vec![1.0, -1.0], &[0.25, 0.0, 0.0, 4.0]).expect("pd");
        let mut s = [0.0; 2];
        let x = [1.5, 3.0];
        let expected = -(2.0 * PI).ln() - (0.5f64 * 2.0).ln() - 0.5 * (1.0 + 4.0);
        assert!((g.log_pdf(&x, &mut s) - expected).abs() < 1e-12);
    }

    #[test]
    fn log_sum_exp_is_safe_at_extremes() {
        assert!((log_sum_exp(&[-1000.0, -1000.0]) - (-1000.0 + 2f64.ln())).abs() < 1e-12);
        assert!((log_sum_exp(&[1000.0, 0.0]) - 1000.0).abs() < 1e-12);
        assert_eq!(log_sum_exp(&[]), f64::NEG_INFINITY);
        assert_eq!(log_sum_exp(&[f64::NEG_INFINITY; 3]), f64::NEG_INFINITY);
    }

    #[test]
    fn distinct_rows_counts_duplicates_once() {
        let rows = vec![
            vec![1.0, 2.0],
            vec![0.0, 0.0],
            vec![1.0, 2.0],
            vec![1.0, 2.5],
        ];
        let data = Data::from_rows(&rows).expect("valid");
        assert_eq!(data.distinct_rows(), 3);
    }
}
