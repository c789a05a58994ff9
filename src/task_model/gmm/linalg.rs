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

/// `m += scale · v vᵀ` for a d × d row-major `m`, adding the same value to both triangles so
/// a symmetric `m` stays exactly symmetric (the factor reads one triangle, files store both).
#[inline]
pub(crate) fn add_outer(m: &mut [f64], v: &[f64], scale: f64) {
    let d = v.len();
    for (r, &vr) in v.iter().enumerate() {
        let s = scale * vr;
        for (c, &vc) in v.iter().enumerate().skip(r) {
            let add = s * vc;
            m[r * d + c] += add;
            if c != r {
                m[c * d + r] += add;
            }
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
    /// 1 / Lᵢᵢ, so the triangular solve multiplies instead of divides.
    pub inv_diag: Vec<f64>,
}

impl Gaussian {
    /// Factors `cov`; `None` if it is not positive definite.
    pub fn new(mean: Vec<f64>, cov: &[f64]) -> Option<Gaussian> {
        let d = mean.len();
        let chol = cholesky(cov, d)?;
        let half_log_det: f64 = (0..d).map(|i| chol[i * d + i].ln()).sum();
        let log_norm = -0.5 * d as f64 * (2.0 * PI).ln() - half_log_det;
        let inv_diag = (0..d).map(|i| 1.0 / chol[i * d + i]).collect();
        Some(Gaussian {
            mean,
            chol,
            log_norm,
            inv_diag,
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
            let y = s * self.inv_diag[r];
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

/// One E-step: `log_resp[i·K + k] = offsets[k] + ln N(xᵢ | component k)` normalised over k,
/// then exponentiated in place into responsibilities. Writes each point's normaliser into
/// `log_norm` and returns their sum and Σᵢₖ rᵢₖ ln rᵢₖ (the negative entropy).
pub(crate) fn e_step(
    data: &Data,
    components: &[Gaussian],
    offsets: &[f64],
    resp: &mut [f64],
    log_norm: &mut [f64],
) -> (f64, f64) {
    let k = components.len();
    let mut scratch = vec![0.0; data.d];
    let mut total = (0.0, 0.0);
    for i in 0..data.n {
        let x = data.row(i);
        let row = &mut resp[i * k..(i + 1) * k];
        for ((r, g), off) in row.iter_mut().zip(components).zip(offsets) {
            *r = off + g.log_pdf(x, &mut scratch);
        }
        let max = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !max.is_finite() {
            // Every component underflowed: share the point equally rather than produce NaN.
            row.iter_mut().for_each(|r| *r = 1.0 / k as f64);
            log_norm[i] = max;
            total.0 += max;
            continue;
        }
        // One exp per term serves both the normaliser and the responsibilities, and the
        // entropy term r ln r = r (ln ρ − norm) needs no logarithm per term.
        let mut sum = 0.0;
        let mut weighted_log = 0.0;
        for r in row.iter_mut() {
            let shifted = *r - max;
            let e = shifted.exp();
            if e > 0.0 {
                weighted_log += e * shifted;
            }
            *r = e;
            sum += e;
        }
        let inv = 1.0 / sum;
        row.iter_mut().for_each(|r| *r *= inv);
        let ln_sum = sum.ln();
        let norm = max + ln_sum;
        // Σ r ln r = Σ (e/sum)(shifted − ln sum) = weighted_log / sum − ln sum
        total.1 += weighted_log * inv - ln_sum;
        log_norm[i] = norm;
        total.0 += norm;
    }
    total
}

/// Responsibilities below this are left out of the sufficient statistics: with K components
/// most points belong to one or two, and the rest add less than 1e-12 of a point each (the
/// counts move by < n·1e-12, far inside any convergence tolerance) while costing most of the
/// M-step's time.
const NEGLIGIBLE_RESP: f64 = 1e-12;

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
        // One pass over the data: Σ r x and Σ r x xᵀ about the data mean (centring keeps the
        // E[xxᵀ] − μμᵀ subtraction well conditioned), instead of a second pass for Σ r (x−μ)(x−μ)ᵀ.
        let centre = data.mean();
        let mut nk = vec![10.0 * f64::EPSILON; k];
        let mut means = vec![0.0; k * d];
        let mut covs = vec![0.0; k * d * d];
        let mut xc = vec![0.0; d];
        for i in 0..data.n {
            for ((t, v), c) in xc.iter_mut().zip(data.row(i)).zip(&centre) {
                *t = v - c;
            }
            for (j, &r) in resp[i * k..(i + 1) * k].iter().enumerate() {
                if r < NEGLIGIBLE_RESP {
                    continue;
                }
                nk[j] += r;
                for (m, v) in means[j * d..(j + 1) * d].iter_mut().zip(&xc) {
                    *m += r * v;
                }
                // Upper triangle only; mirrored below.
                let cov = &mut covs[j * d * d..(j + 1) * d * d];
                for (a, &da) in xc.iter().enumerate() {
                    let s = r * da;
                    for (c, &db) in cov[a * d + a..(a + 1) * d].iter_mut().zip(&xc[a..]) {
                        *c += s * db;
                    }
                }
            }
        }
        for j in 0..k {
            let mean = &mut means[j * d..(j + 1) * d];
            mean.iter_mut().for_each(|m| *m /= nk[j]);
            let cov = &mut covs[j * d * d..(j + 1) * d * d];
            for a in 0..d {
                for b in a..d {
                    let v = cov[a * d + b] / nk[j] - mean[a] * mean[b];
                    cov[a * d + b] = v;
                    cov[b * d + a] = v;
                }
                cov[a * d + a] += reg_covar;
            }
            mean.iter_mut().zip(&centre).for_each(|(m, c)| *m += c);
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
    fn e_step_normalises_and_returns_the_entropy_term() {
        let rows = vec![vec![0.0], vec![0.9], vec![400.0]];
        let data = Data::from_rows(&rows).expect("valid");
        let comps = [
            Gaussian::new(vec![0.0], &[1.0]).expect("pd"),
            Gaussian::new(vec![1.0], &[0.25]).expect("pd"),
        ];
        let offsets = [0.3f64.ln(), 0.7f64.ln()];
        let (mut resp, mut log_norm) = (vec![0.0; 6], vec![0.0; 3]);
        let (total, r_ln_r) = e_step(&data, &comps, &offsets, &mut resp, &mut log_norm);
        let mut s = [0.0];
        let mut expected_total = 0.0;
        let mut expected_r_ln_r = 0.0;
        for (i, x) in rows.iter().enumerate() {
            let p: Vec<f64> = (0..2)
                .map(|k| offsets[k] + comps[k].log_pdf(x, &mut s))
                .collect();
            let m = p[0].max(p[1]);
            let norm = m + ((p[0] - m).exp() + (p[1] - m).exp()).ln();
            assert!((log_norm[i] - norm).abs() < 1e-9 * norm.abs().max(1.0));
            assert!((resp[2 * i] + resp[2 * i + 1] - 1.0).abs() < 1e-12);
            expected_total += norm;
            for lp in &p {
                let r = (lp - norm).exp();
                if r > 0.0 {
                    expected_r_ln_r += r * (lp - norm);
                }
            }
        }
        // The far point (400 σ out) stays finite and goes wholly to the wider component.
        assert!(total.is_finite() && resp[4] > 0.999_999);
        assert!((total - expected_total).abs() < 1e-9 * expected_total.abs());
        assert!((r_ln_r - expected_r_ln_r).abs() < 1e-9);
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
