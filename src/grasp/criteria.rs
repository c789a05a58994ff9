//! The grasp criteria of sec. III-B: P1 (eq. 3), P2 (eq. 4), P3 (eq. 5) and their weighted
//! sum (eq. 2).

use super::GraspError;
use crate::geometry::Vector3;

/// P1 (eq. 3): mean over the k contacts of `1 − (2/θ)|π − α_i|`, where α_i is the angle
/// between finger i's contact (pushing) direction and the outward surface normal; zero unless
/// every contact is inside the friction cone (|π − α_i| < θ/2).
///
/// `contacts` holds (pushing direction, outward normal) pairs; neither needs to be unit
/// length. Zero-length vectors count as outside the cone.
pub fn p1_contact_angle(contacts: &[(Vector3, Vector3)], friction_cone_rad: f64) -> f64 {
    if contacts.is_empty() || friction_cone_rad.is_nan() || friction_cone_rad <= 0.0 {
        return 0.0;
    }
    let mut sum = 0.0;
    for (push, normal) in contacts {
        let (Some(push), Some(normal)) = (push.try_normalize(1e-12), normal.try_normalize(1e-12))
        else {
            return 0.0;
        };
        let alpha_rad = push.dot(&normal).clamp(-1.0, 1.0).acos();
        let off_rad = (std::f64::consts::PI - alpha_rad).abs();
        if off_rad >= friction_cone_rad / 2.0 {
            return 0.0;
        }
        sum += 1.0 - 2.0 / friction_cone_rad * off_rad;
    }
    sum / contacts.len() as f64
}

/// P2 (eq. 4): `∏ (1 − c_i/c_max)(1 − 3u_i)` over the contacts, zero if any `c_i ≥ c_max`.
///
/// `contacts` holds (c_i in metres, u_i) pairs.
pub fn p2_surface_quality(contacts: &[(f64, f64)], c_max_m: f64) -> f64 {
    if contacts.is_empty() {
        return 0.0;
    }
    let mut product = 1.0;
    for &(c_m, u) in contacts {
        if !(c_m.is_finite() && u.is_finite()) || c_m >= c_max_m {
            return 0.0;
        }
        product *= (1.0 - c_m.max(0.0) / c_max_m) * (1.0 - 3.0 * u).clamp(0.0, 1.0);
    }
    product
}

/// P3 (eq. 5) for one constraint: the geometric mean of the task score T at the contacts
/// (see the module header for why the mean rather than a plain product).
pub fn p3_task(contact_scores: &[f64]) -> f64 {
    if contact_scores.is_empty() {
        return 0.0;
    }
    let mut product = 1.0;
    for &t in contact_scores {
        if !t.is_finite() {
            return 0.0;
        }
        product *= t.clamp(0.0, 1.0);
    }
    product.powf(1.0 / contact_scores.len() as f64)
}

/// The weights of eq. 2, non-negative and summing to 1, and P4's weight (see
/// `PlannerConfig::p4_weight`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights(pub [f64; 3], pub f64);

impl Weights {
    /// Validates raw weights: finite, non-negative, summing to 1 within 1e-6.
    pub fn new(weights: [f64; 3]) -> Result<Self, GraspError> {
        if weights.iter().any(|w| !w.is_finite() || *w < 0.0) {
            return Err(GraspError::InvalidConfig(format!(
                "weights must be finite and non-negative, got {weights:?}"
            )));
        }
        let sum: f64 = weights.iter().sum();
        if (sum - 1.0).abs() > 1e-6 {
            return Err(GraspError::InvalidConfig(format!(
                "weights must sum to 1 (eq. 2), got {weights:?} summing to {sum}"
            )));
        }
        Ok(Weights(weights, 0.0))
    }

    /// The same weights with P4 weighted by `w4` (the other three scaled by 1 − w4).
    pub fn with_p4(self, w4: f64) -> Self {
        Weights(self.0, w4)
    }

    /// The baseline's weights: P3 dropped, P1 and P2 renormalised to sum to 1.
    pub fn baseline(&self) -> Result<Self, GraspError> {
        let [w1, w2, _] = self.0;
        let sum = w1 + w2;
        if sum <= 0.0 {
            return Err(GraspError::InvalidConfig(
                "baseline needs a positive weight on P1 or P2".into(),
            ));
        }
        Ok(Weights([w1 / sum, w2 / sum, 0.0], self.1))
    }

    /// Eq. 2, with P4 weighted in: `(1 − w4)(w1·p1 + w2·p2 + w3·p3) + w4·p4`.
    pub fn total(&self, p1: f64, p2: f64, p3: f64, p4: f64) -> f64 {
        (1.0 - self.1) * (self.0[0] * p1 + self.0[1] * p2 + self.0[2] * p3) + self.1 * p4
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const THETA: f64 = 0.54;

    #[test]
    fn p1_matches_hand_computed_values() {
        let n = Vector3::z();
        // Finger pushing straight into the surface: α = π, P1 = 1.
        assert!((p1_contact_angle(&[(-n, n), (-n, n)], THETA) - 1.0).abs() < 1e-12);
        // One contact tilted by 0.1 rad: its term is 1 − 2·0.1/0.54 = 0.62963; mean 0.81481.
        let tilted = Vector3::new(0.1f64.sin(), 0.0, -0.1f64.cos());
        let p1 = p1_contact_angle(&[(-n, n), (tilted, n)], THETA);
        assert!((p1 - (1.0 + (1.0 - 0.2 / 0.54)) / 2.0).abs() < 1e-9, "{p1}");
        // 0.28 rad off is outside the 0.27 rad half-cone: the whole grasp scores 0.
        let outside = Vector3::new(0.28f64.sin(), 0.0, -0.28f64.cos());
        assert_eq!(p1_contact_angle(&[(-n, n), (outside, n)], THETA), 0.0);
        assert_eq!(p1_contact_angle(&[], THETA), 0.0);
    }

    #[test]
    fn p2_matches_hand_computed_values() {
        // c = 1 mm, u = 0.05 and c = 2.5 mm, u = 0: (0.8·0.85)·(0.5·1) = 0.34.
        let p2 = p2_surface_quality(&[(0.001, 0.05), (0.0025, 0.0)], 0.005);
        assert!((p2 - 0.34).abs() < 1e-12, "{p2}");
        assert_eq!(
            p2_surface_quality(&[(0.001, 0.0), (0.005, 0.0)], 0.005),
            0.0
        );
        assert_eq!(p2_surface_quality(&[(0.0, 0.34)], 0.005), 0.0);
    }

    #[test]
    fn p3_is_the_geometric_mean() {
        assert!((p3_task(&[0.81, 1.0]) - 0.9).abs() < 1e-12);
        assert_eq!(p3_task(&[0.9, 0.0]), 0.0);
        assert!((p3_task(&[0.25, 0.25]) - 0.25).abs() < 1e-12);
    }

    #[test]
    fn weights_validate_and_renormalise() {
        let w = Weights::new([0.2, 0.2, 0.6]).unwrap();
        assert!((w.total(1.0, 0.5, 0.25, 0.0) - (0.2 + 0.1 + 0.15)).abs() < 1e-12);
        let b = w.baseline().unwrap();
        assert_eq!(b.0, [0.5, 0.5, 0.0]);
        // P4 at 0.2 scales the rest by 0.8: 0.8·0.45 + 0.2·0.5.
        let w4 = w.with_p4(0.2);
        assert!((w4.total(1.0, 0.5, 0.25, 0.5) - (0.36 + 0.1)).abs() < 1e-12);
        assert!(Weights::new([0.5, 0.5, 0.5])
            .unwrap_err()
            .to_string()
            .contains("sum to 1"));
        assert!(Weights::new([1.2, -0.2, 0.0]).is_err());
    }
}
