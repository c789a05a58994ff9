//! The planner's settings: the paper's values (sec. III-B, III-D) where it gives them, and
//! ours, with the reason, where it does not.

use super::criteria::Weights;
use super::GraspError;

/// Planner settings; the defaults are the paper's (sec. III-B, III-D) where it gives them.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    /// Starting points sampled on the surface (45).
    pub samples: usize,
    /// Hand rotations about the closing axis per starting point, degrees (0, ±20).
    pub rotations_deg: Vec<f64>,
    /// Weights (w1, w2, w3) of P1, P2, P3 in eq. 2; must sum to 1.
    pub weights: [f64; 3],
    /// θ of eq. 3: the friction cone's full aperture, radians (0.54).
    pub friction_cone_rad: f64,
    /// c_max of eq. 4, metres (0.005).
    pub c_max_m: f64,
    /// The paper's baseline: uniform sampling, P1 and P2 only.
    pub baseline: bool,
    /// Most grasps returned.
    pub max_grasps: usize,
    /// Rounds of local optimisation (3).
    pub optimise_rounds: usize,
    /// First round's rotation step, degrees (15).
    pub optimise_rotation_deg: f64,
    /// First round's position step, metres (0.005).
    pub optimise_position_m: f64,
    /// Gap left between each pad and the surface in the opening before closing, metres.
    pub approach_clearance_m: f64,
    /// The least gap per side that must fit within the opening range, metres.
    pub min_clearance_m: f64,
    /// How far every hand box must stay above the table, metres.
    pub table_clearance_m: f64,
    /// Pre-grasp retreat along −z of the TCP, metres (0.10).
    pub pregrasp_retreat_m: f64,
    /// Spacing of the depths each candidate is tried at along its approach, metres.
    pub depth_step_m: f64,
    /// Deepest advance beyond the sampled point, metres (0 = the paper's single depth).
    pub max_depth_m: f64,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            samples: 45,
            rotations_deg: vec![0.0, 20.0, -20.0],
            weights: DEFAULT_WEIGHTS,
            friction_cone_rad: 0.54,
            c_max_m: 0.005,
            baseline: false,
            max_grasps: 10,
            optimise_rounds: 3,
            optimise_rotation_deg: 15.0,
            optimise_position_m: 0.005,
            approach_clearance_m: 0.005,
            min_clearance_m: 0.001,
            table_clearance_m: 0.002,
            pregrasp_retreat_m: 0.10,
            depth_step_m: 0.004,
            max_depth_m: 0.028,
            seed: 0,
        }
    }
}

/// Default weights of (P1, P2, P3). The task term carries the most weight so that the
/// optimiser cannot trade the task region for a slightly better contact angle; P1 and P2
/// still rank grasps within the region. See the planner tests on unseen instances.
pub const DEFAULT_WEIGHTS: [f64; 3] = [0.25, 0.15, 0.6];

impl PlannerConfig {
    /// Checks the settings and returns the effective weights (renormalised for the baseline).
    pub fn effective_weights(&self) -> Result<Weights, GraspError> {
        let bad = |m: &str| Err(GraspError::InvalidConfig(m.to_string()));
        if self.samples == 0 {
            return bad("samples must be at least 1");
        }
        if self.rotations_deg.is_empty() || self.rotations_deg.iter().any(|r| !r.is_finite()) {
            return bad("rotations_deg must hold at least one finite angle");
        }
        if !(self.friction_cone_rad > 0.0 && self.friction_cone_rad < std::f64::consts::PI) {
            return bad("friction_cone_rad must be in (0, π)");
        }
        if !(self.c_max_m > 0.0 && self.c_max_m.is_finite()) {
            return bad("c_max_m must be positive");
        }
        if self.max_grasps == 0 {
            return bad("max_grasps must be at least 1");
        }
        let lengths = [
            self.optimise_position_m,
            self.approach_clearance_m,
            self.min_clearance_m,
            self.table_clearance_m,
            self.pregrasp_retreat_m,
            self.optimise_rotation_deg,
            self.depth_step_m,
            self.max_depth_m,
        ];
        if lengths.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return bad("steps, clearances and the retreat must be finite and non-negative");
        }
        if self.max_depth_m > 0.0 && self.depth_step_m <= 0.0 {
            return bad("depth_step_m must be positive when max_depth_m is");
        }
        let weights = Weights::new(self.weights)?;
        if self.baseline {
            weights.baseline()
        } else {
            Ok(weights)
        }
    }
}
