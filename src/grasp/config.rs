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
    /// Weight w4 of P4 (the pads hold the weight, `mass`) in [0, 1): the total is
    /// `(1 − w4)(w1·P1 + w2·P2 + w3·P3) + w4·P4`, so the paper's three weights keep their
    /// ratios. Ignored by the paper's baseline unless `baseline_with_p4`.
    pub p4_weight: f64,
    /// Total acceleration P4's load must be held against, in g: gravity and the peak of
    /// the lift (1.06: 10 cm in 1 s on a minimum-jerk profile, the lift the evaluation
    /// simulates). A faster lift, or a margin for the mass estimate, raises it.
    pub p4_load_factor_g: f64,
    /// The paper's baseline plus P4 (weight `p4_weight`, and grasps whose pads cannot hold
    /// the weight dropped): the evaluation's "baseline + P4" column.
    pub baseline_with_p4: bool,
    /// Least P3 of a task grasp; a task-guided plan whose grasps all score below it is a
    /// refusal (the best of them offered apart, marked not task-suitable).
    pub p3_floor: f64,
    /// θ of eq. 3, the friction cone's full aperture, radians; `None` (the default) takes it
    /// from the gripper file's pad friction, θ = 2·atan(μ). The paper's 0.54 rad is
    /// μ = tan(0.27) ≈ 0.28, a far more slippery pad than rubber's 0.5 (θ = 0.93 rad).
    pub friction_cone_rad: Option<f64>,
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
    /// On a scene with the fused grid's space map (`PlanningScene::set_space`), close on
    /// observed and completed surface against unknown space near the object (`unknown`);
    /// off (the default), close on the observed mesh and its table walls as for a scene
    /// without a map. Off by default because, on the simulated Table I, the rule leaves the
    /// lying spoon and the screwdriver's shaft without any grasp: their sides below the
    /// seen rim are unknown and not completed, so every pad stops on unknown space (README,
    /// Known problems).
    pub close_against_unknown: bool,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            samples: 45,
            rotations_deg: vec![0.0, 20.0, -20.0],
            weights: DEFAULT_WEIGHTS,
            p4_weight: DEFAULT_P4_WEIGHT,
            p4_load_factor_g: 1.06,
            baseline_with_p4: false,
            p3_floor: 0.2,
            friction_cone_rad: None,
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
            close_against_unknown: false,
            seed: 0,
        }
    }
}

/// Default weights of (P1, P2, P3). The task term carries the most weight so that the
/// optimiser cannot trade the task region for a slightly better contact angle; P1 and P2
/// still rank grasps within the region. See the planner tests on unseen instances.
pub const DEFAULT_WEIGHTS: [f64; 3] = [0.25, 0.15, 0.6];

/// Default weight of P4. P4 already drops the grasps the pads cannot hold; its weight only
/// prefers, among those that hold, the ones with more margin, and stays below the task
/// term's so that it cannot pull a grasp out of the task region.
pub const DEFAULT_P4_WEIGHT: f64 = 0.2;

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
        if self
            .friction_cone_rad
            .is_some_and(|t| !(t > 0.0 && t < std::f64::consts::PI))
        {
            return bad("friction_cone_rad must be in (0, π)");
        }
        if !(self.p4_weight >= 0.0 && self.p4_weight < 1.0) {
            return bad("p4_weight must be in [0, 1)");
        }
        if !(self.p4_load_factor_g.is_finite() && self.p4_load_factor_g > 0.0) {
            return bad("p4_load_factor_g must be positive");
        }
        if !(0.0..=1.0).contains(&self.p3_floor) {
            return bad("p3_floor must be in [0, 1]");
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
        let weights = if self.baseline {
            weights.baseline()?
        } else {
            weights
        };
        Ok(weights.with_p4(if self.p4_active() {
            self.p4_weight
        } else {
            0.0
        }))
    }

    /// True when P4 weighs in and drops grasps that cannot hold: task-guided plans, and the
    /// baseline only as "baseline + P4".
    pub fn p4_active(&self) -> bool {
        !self.baseline || self.baseline_with_p4
    }

    /// θ of eq. 3 for `gripper`: the configured one, or 2·atan(μ) of its pads.
    pub fn cone_rad(&self, gripper: &super::Gripper) -> f64 {
        self.friction_cone_rad
            .unwrap_or_else(|| 2.0 * gripper.pad.friction_coefficient.atan())
    }
}
