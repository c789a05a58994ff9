//! Special functions the variational Dirichlet-process fit needs: ln Γ, ψ (digamma) and ln B.
//!
//! Written here rather than pulled in as a dependency: three short series are all the
//! lower bound and the expected log-weights use, and they only ever see arguments > 0.

use std::f64::consts::PI;

/// Below this argument both series shift upward by recurrence first; at x ≥ 10 the truncated
/// asymptotic series are accurate to about 1e-14.
const SHIFT_TO: f64 = 10.0;

/// ln Γ(x) for x > 0 (NaN otherwise), by recurrence to x ≥ 10 and Stirling's series.
pub(crate) fn ln_gamma(x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 || x.is_infinite() {
        return f64::NAN;
    }
    let mut z = x;
    // ln Γ(x) = ln Γ(x + m) − ln(x (x + 1) … (x + m − 1)); the product stays tiny (m ≤ 10).
    let mut product = 1.0;
    while z < SHIFT_TO {
        product *= z;
        z += 1.0;
    }
    let log_product = product.ln();
    let inv = 1.0 / z;
    let inv2 = inv * inv;
    let series = inv
        * (1.0 / 12.0
            - inv2 * (1.0 / 360.0 - inv2 * (1.0 / 1260.0 - inv2 * (1.0 / 1680.0 - inv2 / 1188.0))));
    (z - 0.5) * z.ln() - z + 0.5 * (2.0 * PI).ln() + series - log_product
}

/// ψ(x) = d ln Γ(x) / dx for x > 0 (NaN otherwise), by recurrence and the asymptotic series.
pub(crate) fn digamma(x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 || x.is_infinite() {
        return f64::NAN;
    }
    let mut z = x;
    let mut shift = 0.0;
    while z < SHIFT_TO {
        shift -= 1.0 / z;
        z += 1.0;
    }
    let inv2 = 1.0 / (z * z);
    let series = inv2
        * (1.0 / 12.0
            - inv2 * (1.0 / 120.0 - inv2 * (1.0 / 252.0 - inv2 * (1.0 / 240.0 - inv2 / 132.0))));
    shift + z.ln() - 0.5 / z - series
}

/// ln B(a, b) = ln Γ(a) + ln Γ(b) − ln Γ(a + b).
pub(crate) fn ln_beta(a: f64, b: f64) -> f64 {
    ln_gamma(a) + ln_gamma(b) - ln_gamma(a + b)
}

#[cfg(test)]
mod tests {
    use super::*;

    const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;

    #[test]
    fn ln_gamma_matches_factorials_and_half_integers() {
        assert!(ln_gamma(1.0).abs() < 1e-12);
        assert!(ln_gamma(2.0).abs() < 1e-12);
        assert!((ln_gamma(10.0) - 362_880f64.ln()).abs() < 1e-12);
        assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-12);
        // Γ(3.5) = 15 √π / 8
        assert!((ln_gamma(3.5) - (15.0 * PI.sqrt() / 8.0).ln()).abs() < 1e-12);
        // Large arguments: ln Γ(101) = ln(100!)
        let ln_fact_100: f64 = (1..=100).map(|k| (k as f64).ln()).sum();
        assert!((ln_gamma(101.0) - ln_fact_100).abs() < 1e-10);
        assert!(ln_gamma(0.0).is_nan() && ln_gamma(-1.0).is_nan());
    }

    #[test]
    fn digamma_matches_known_values() {
        assert!((digamma(1.0) + EULER_GAMMA).abs() < 1e-12);
        assert!((digamma(0.5) + EULER_GAMMA + 2.0 * 2f64.ln()).abs() < 1e-12);
        // ψ(n + 1) = H_n − γ
        let h10: f64 = (1..=10).map(|k| 1.0 / k as f64).sum();
        assert!((digamma(11.0) - (h10 - EULER_GAMMA)).abs() < 1e-12);
        // ψ is the derivative of ln Γ: a central difference agrees at a small argument.
        let x = 0.3;
        let h = 1e-5;
        let numeric = (ln_gamma(x + h) - ln_gamma(x - h)) / (2.0 * h);
        assert!((digamma(x) - numeric).abs() < 1e-7);
    }

    #[test]
    fn ln_beta_is_symmetric_and_exact_for_integers() {
        // B(2, 3) = 1! 2! / 4! = 1 / 12
        assert!((ln_beta(2.0, 3.0) - (1.0f64 / 12.0).ln()).abs() < 1e-12);
        assert!((ln_beta(0.1, 7.5) - ln_beta(7.5, 0.1)).abs() < 1e-12);
    }
}
