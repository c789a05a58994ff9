//! Per-pixel depth noise of an Intel RealSense D4xx (sec. IV-A a), eq. 7–9).
//!
//! σ²_sens = E_drms² + E_θ², with
//! - eq. 7: E_drms = 0.08·d² / (55·f) mm, d the depth in mm, f the focal length in pixels;
//! - eq. 8: f = 0.5·X_res / tan(HFOV / 2);
//! - eq. 9: E_θ = θ / (π/2 − θ)² mm, θ the angle between the viewing ray and the surface
//!   normal (0 = head-on).
//!
//! Eq. 9 diverges at grazing incidence, and the model has two uses there:
//! - the *sensor*: [`NoiseModel::variance_m2`] returns nothing beyond `max_incidence_rad`
//!   (default 70°), the way a D415 returns no depth near grazing; the renderer in `sim` uses
//!   it for its dropout;
//! - *fusion*: [`NoiseModel::fusion_variance_m2`] never drops a pixel for its incidence. It
//!   clamps θ at [`FUSION_MAX_INCIDENCE_RAD`], just short of π/2, as the paper does, so a
//!   grazing measurement weighs next to nothing in eq. 1 against any better one but still
//!   gives shape where it is the only one (silhouettes of handles, shafts and rims). The
//!   incidence fusion sees is estimated from the depth image and overshoots the true one,
//!   so a fixed cut would also throw away pixels the sensor measured well.

use serde::{Deserialize, Serialize};

/// Largest incidence eq. 9 is evaluated at in fusion, radians (88°: E_θ ≈ 1.3 m, so such a
/// pixel is outvoted by any measurement of ordinary quality, yet keeps a finite variance).
pub const FUSION_MAX_INCIDENCE_RAD: f64 = 88.0 * std::f64::consts::PI / 180.0;

/// The noise model's parameters; configurable per camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NoiseModel {
    /// Horizontal resolution the depth unit runs at (X_res of eq. 8), pixels.
    pub x_res_px: f64,
    /// Horizontal field of view (HFOV of eq. 8), radians.
    pub hfov_rad: f64,
    /// The sensor returns no depth at a larger incidence angle than this, radians (the
    /// renderer's dropout; fusion does not drop on incidence, see
    /// [`NoiseModel::fusion_variance_m2`]).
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

    /// σ²_sens in m² for fusing a measurement: eq. 7–9 with θ (folded into [0, π/2])
    /// clamped at [`FUSION_MAX_INCIDENCE_RAD`], whatever `max_incidence_rad` says. `None`
    /// only for a non-finite or non-positive depth or a non-finite angle.
    pub fn fusion_variance_m2(&self, depth_m: f64, incidence_rad: f64) -> Option<f64> {
        if !(depth_m.is_finite() && depth_m > 0.0 && incidence_rad.is_finite()) {
            return None;
        }
        let theta = fold_incidence(incidence_rad).min(FUSION_MAX_INCIDENCE_RAD);
        let e_drms = self.e_drms_m(depth_m);
        let e_theta = self.e_theta_m(theta);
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
    fn the_sensor_drops_grazing_pixels() {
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

    #[test]
    fn fusion_keeps_grazing_pixels_with_a_clamped_variance() {
        let model = NoiseModel::d415();
        // Below the sensor's limit both agree.
        let at_60 = 60f64.to_radians();
        assert_eq!(
            model.fusion_variance_m2(0.5, at_60),
            model.variance_m2(0.5, at_60)
        );
        // Beyond it fusion still weighs the pixel, by eq. 9, growing towards the clamp.
        let at_75 = model.fusion_variance_m2(0.5, 75f64.to_radians()).unwrap();
        let at_85 = model.fusion_variance_m2(0.5, 85f64.to_radians()).unwrap();
        let clamped = model
            .fusion_variance_m2(0.5, std::f64::consts::FRAC_PI_2)
            .unwrap();
        // eq. 9 at 75°: 1.309 / (0.2618)² = 19.10 mm.
        assert!((at_75.sqrt() * 1000.0 - 19.10).abs() < 0.05);
        assert!(at_75 < at_85 && at_85 < clamped);
        // At the clamp (88°): 1.5359 / (0.034907)² mm = 1.2605 m.
        assert!((clamped.sqrt() - 1.2605).abs() < 1e-3, "{}", clamped.sqrt());
        assert!(clamped.is_finite());
        assert_eq!(
            model.fusion_variance_m2(0.5, 89.5f64.to_radians()),
            Some(clamped)
        );
        // One grazing measurement against one head-on: eq. 1's weight of the grazing one
        // is σ²_head-on / (σ²_head-on + σ²_grazing), below one part in a million.
        let head_on = model.fusion_variance_m2(0.5, 0.0).unwrap();
        assert!(head_on / (head_on + clamped) < 1e-6);
        assert!(model.fusion_variance_m2(0.0, 0.0).is_none());
        assert!(model.fusion_variance_m2(0.5, f64::NAN).is_none());
    }
}
