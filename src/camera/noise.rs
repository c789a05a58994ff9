//! Per-pixel depth noise of an Intel RealSense D4xx (sec. IV-A a), eq. 7–9).
//!
//! σ²_sens = E_drms² + E_θ², with
//! - eq. 7: E_drms = 0.08·d² / (55·f) mm, d the depth in mm, f the focal length in pixels;
//! - eq. 8: f = 0.5·X_res / tan(HFOV / 2);
//! - eq. 9: E_θ = θ / (π/2 − θ)² mm, θ the angle between the viewing ray and the surface
//!   normal (0 = head-on).
//!
//! Departure from the paper: eq. 9 diverges at grazing incidence. A pixel whose incidence
//! exceeds `max_incidence_rad` (default 70°, where E_θ ≈ 10 mm, already twice the planner's
//! c_max) is dropped rather than fused with a huge variance: the D415 itself returns no
//! depth there, and a clamp would only smear the surface. The renderer in `sim` uses the
//! same threshold for its dropout so the two stay consistent.

use serde::{Deserialize, Serialize};

/// The noise model's parameters; configurable per camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NoiseModel {
    /// Horizontal resolution the depth unit runs at (X_res of eq. 8), pixels.
    pub x_res_px: f64,
    /// Horizontal field of view (HFOV of eq. 8), radians.
    pub hfov_rad: f64,
    /// Pixels seen at a larger incidence angle than this are dropped, radians.
    pub max_incidence_rad: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel::d415()
    }
}

impl NoiseModel {
    /// The paper's RealSense D415 setting: X_res = 1280, HFOV = 65°.
    pub fn d415() -> Self {
        NoiseModel {
            x_res_px: 1280.0,
            hfov_rad: 65.0f64.to_radians(),
            max_incidence_rad: 70.0f64.to_radians(),
        }
    }

    /// Focal length in pixels, eq. 8.
    pub fn focal_px(&self) -> f64 {
        0.5 * self.x_res_px / (0.5 * self.hfov_rad).tan()
    }

    /// RMS depth error on a fronto-parallel plane, eq. 7, in metres.
    pub fn e_drms_m(&self, depth_m: f64) -> f64 {
        let d_mm = depth_m * 1000.0;
        0.08 * d_mm * d_mm / (55.0 * self.focal_px()) / 1000.0
    }

    /// Incidence-angle error, eq. 9, in metres. `incidence_rad` is folded into [0, π/2]
    /// (a normal pointing away from the camera is the same surface seen from behind).
    pub fn e_theta_m(&self, incidence_rad: f64) -> f64 {
        let theta = fold_incidence(incidence_rad);
        let gap = std::f64::consts::FRAC_PI_2 - theta;
        theta / (gap * gap) / 1000.0
    }

    /// σ²_sens in m², or `None` if the pixel is dropped (grazing incidence or bad input).
    pub fn variance_m2(&self, depth_m: f64, incidence_rad: f64) -> Option<f64> {
        if !(depth_m.is_finite() && depth_m > 0.0 && incidence_rad.is_finite()) {
            return None;
        }
        if fold_incidence(incidence_rad) > self.max_incidence_rad {
            return None;
        }
        let e_drms = self.e_drms_m(depth_m);
        let e_theta = self.e_theta_m(incidence_rad);
        Some(e_drms * e_drms + e_theta * e_theta)
    }
}

fn fold_incidence(incidence_rad: f64) -> f64 {
    let theta = incidence_rad.abs() % std::f64::consts::PI;
    theta.min(std::f64::consts::PI - theta)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_hand_computed_equations() {
        let model = NoiseModel::d415();
        // eq. 8: 640 / tan(32.5°) = 640 / 0.637070 = 1004.599
        assert!((model.focal_px() - 1004.599).abs() < 1e-2);
        // eq. 7 at 500 mm: 0.08 · 250000 / (55 · 1004.597) = 0.361972 mm
        assert!((model.e_drms_m(0.5) * 1000.0 - 0.361972).abs() < 1e-5);
        // eq. 9 at 0.5 rad: 0.5 / (1.570796 − 0.5)² = 0.436070 mm
        assert!((model.e_theta_m(0.5) * 1000.0 - 0.436070).abs() < 1e-5);
        // head-on: only the plane noise remains
        let v = model.variance_m2(0.5, 0.0).unwrap();
        assert!((v.sqrt() - model.e_drms_m(0.5)).abs() < 1e-12);
        // sum of squares
        let v = model.variance_m2(0.5, 0.5).unwrap();
        let expected = 0.361972e-3f64.powi(2) + 0.436070e-3f64.powi(2);
        assert!((v - expected).abs() < 1e-12);
    }

    #[test]
    fn drops_grazing_pixels() {
        let model = NoiseModel::d415();
        assert!(model.variance_m2(0.5, 69f64.to_radians()).is_some());
        assert!(model.variance_m2(0.5, 71f64.to_radians()).is_none());
        assert!(model
            .variance_m2(0.5, std::f64::consts::FRAC_PI_2)
            .is_none());
        // back-facing normal folds to the same incidence
        let front = model.variance_m2(0.5, 0.3).unwrap();
        let back = model.variance_m2(0.5, std::f64::consts::PI - 0.3).unwrap();
        assert!((front - back).abs() < 1e-15);
        assert!(model.variance_m2(f64::NAN, 0.0).is_none());
    }
}
