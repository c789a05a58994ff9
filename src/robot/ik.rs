//! Inverse kinematics of the flange pose: Levenberg–Marquardt on the 6-D pose error with
//! joint limits as box constraints, restarted from a fixed list of seeds.
//!
//! Each step solves `(J Jᵀ + λ I) y = e`, `Δq = Jᵀ y` (the 6×6 form, cheaper than 7×7),
//! with λ proportional to the squared error plus a floor, as in Sugihara's
//! "solvability-unconcerned" LM IK: large steps are damped far from the goal and the
//! iteration becomes Gauss–Newton near it. We use a tenth of his gain (λ = 0.1·E + 10⁻⁶),
//! which took about 20 % less time on planner-like poses at the same success rate, and
//! raise it by 8× whenever a step fails to reduce the error. Joints are clamped to their limits after each
//! step; a joint held at a limit whose step points outward drops out of that step (an
//! active set), so the other six keep making progress instead of fighting the clamp.
//!
//! A solution is returned only if FK maps it to the target within
//! [`POSITION_TOLERANCE_M`] and [`ROTATION_TOLERANCE_RAD`] and it lies within the limits.
//! Seeds are deterministic: the caller's seed first, then a fixed list around Franka's
//! "ready" posture turned toward the target, so the same target always gives the same
//! answer.

use super::kinematics::{Rigid, RigidChain};
use super::{Robot, DOF};
use crate::geometry::{Isometry3, UnitQuaternion, Vector3};
use nalgebra::{Matrix3, Matrix6, Rotation3, Vector6};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Largest position error of an accepted solution, metres (1 mm).
pub const POSITION_TOLERANCE_M: f64 = 1e-3;
/// Largest rotation error of an accepted solution, radians (0.5°).
pub const ROTATION_TOLERANCE_RAD: f64 = 0.5 * PI / 180.0;

/// Tuning of the solver. The defaults are what the tests and benches use.
#[derive(Debug, Clone, PartialEq)]
pub struct IkConfig {
    /// Iterations per seed.
    pub max_iterations: usize,
    /// A seed stops early once the position error is below this, metres.
    pub converged_position_m: f64,
    /// ... and the rotation error below this, radians.
    pub converged_rotation_rad: f64,
    /// Damping floor (λ = gain × squared error + floor), in (m or rad)².
    pub damping_floor: f64,
    /// The gain on the squared error in λ; a failed step multiplies it by 8 until one works.
    pub damping_gain: f64,
    /// Largest change of one joint in one step, radians.
    pub max_step_rad: f64,
    /// How many of the fixed seeds to try after the caller's.
    pub fixed_seeds: usize,
    /// Every this many iterations a seed must have cut its squared error ...
    pub stall_window: usize,
    /// ... to this fraction, or it is abandoned as a local minimum.
    pub stall_ratio: f64,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig {
            max_iterations: 60,
            converged_position_m: 1e-6,
            converged_rotation_rad: 1e-5,
            damping_floor: 1e-6,
            damping_gain: 0.1,
            max_step_rad: 0.5,
            fixed_seeds: FIXED_SEED_POSTURES.len(),
            stall_window: 10,
            stall_ratio: 0.25,
        }
    }
}

/// Arm postures (joints 2–7) of the fixed seeds; joint 1 is turned toward the target.
/// Elbow-up postures that cover reaching low and far, high and near, and the wrist flipped.
const FIXED_SEED_POSTURES: [[f64; DOF - 1]; 8] = [
    [-FRAC_PI_4, 0.0, -3.0 * FRAC_PI_4, 0.0, FRAC_PI_2, FRAC_PI_4],
    [0.4, 0.0, -2.0, 0.0, 2.4, FRAC_PI_4],
    [0.0, 0.0, -1.2, 0.0, 1.2, -FRAC_PI_4],
    [0.7, 0.0, -1.0, 0.0, 1.7, 2.0],
    [-0.3, 0.0, -2.4, 0.0, 2.1, -1.8],
    [0.2, 1.2, -1.8, -1.2, 1.6, 0.0],
    [0.2, -1.2, -1.8, 1.2, 1.6, 0.0],
    [-0.8, 0.0, -2.6, 0.0, 3.0, FRAC_PI_4],
];

/// The pose error of `actual` against `target`: position (m) and rotation angle (rad).
pub fn pose_error(target: &Isometry3, actual: &Isometry3) -> (f64, f64) {
    let e = error_vector(target, actual);
    (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm())
}

/// (target − actual) position, and the rotation taking actual to target as a scaled axis,
/// both in the base frame: the residual the Jacobian maps joint steps to.
fn error_vector(target: &Isometry3, actual: &Isometry3) -> Vector6<f64> {
    let dp = target.translation.vector - actual.translation.vector;
    let dr = (target.rotation * actual.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// [`error_vector`] on rotation matrices, as the IK loop holds them.
fn rigid_error(target: &Rigid, actual: &Rigid) -> Vector6<f64> {
    let dp = target.translation - actual.translation;
    let dr = rotation_vector(&(target.rotation * actual.rotation.transpose()));
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// The scaled axis (axis × angle) of a rotation matrix.
fn rotation_vector(m: &Matrix3<f64>) -> Vector3 {
    // The skew part is sin θ · axis; the trace gives cos θ.
    let skew = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) * 0.5;
    let cos = ((m.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let sin = skew.norm();
    if sin < 1e-6 {
        if cos > 0.0 {
            return skew;
        }
        // Near a half turn the skew part loses the axis: take the quaternion's.
        return UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*m))
            .scaled_axis();
    }
    skew * (sin.atan2(cos) / sin)
}

impl Robot {
    /// A joint solution putting the flange at `base_from_flange`, or `None` if none was
    /// found within the limits and tolerances. Tries `seed` first, then the fixed seeds.
    pub fn ik_flange(
        &self,
        base_from_flange: &Isometry3,
        seed: Option<&[f64; DOF]>,
    ) -> Option<[f64; DOF]> {
        self.ik_flange_where(base_from_flange, seed, &IkConfig::default(), |_| true)
    }

    /// Like [`Robot::ik_flange`], but a solution is only returned if `accept` agrees;
    /// otherwise the next seed is tried (a rejected posture, e.g. an elbow through the
    /// table, often has an alternative from another seed).
    pub fn ik_flange_where(
        &self,
        base_from_flange: &Isometry3,
        seed: Option<&[f64; DOF]>,
        config: &IkConfig,
        mut accept: impl FnMut(&[f64; DOF]) -> bool,
    ) -> Option<[f64; DOF]> {
        let t = base_from_flange.translation.vector;
        let q = base_from_flange.rotation.quaternion();
        if !(t.iter().all(|v| v.is_finite()) && q.coords.iter().all(|v| v.is_finite())) {
            return None;
        }
        // Beyond the chain's total length no posture can help: fail in nanoseconds.
        let shoulder = self.offsets[0].translation.vector;
        if (t - shoulder).norm() > self.max_reach_m + POSITION_TOLERANCE_M {
            return None;
        }
        let heading = t.y.atan2(t.x).clamp(self.limits[0].0, self.limits[0].1);
        let fixed = FIXED_SEED_POSTURES
            .iter()
            .take(config.fixed_seeds)
            .map(|posture| {
                let mut s = [heading; DOF];
                s[1..].copy_from_slice(posture);
                s
            });
        seed.copied()
            .into_iter()
            .chain(fixed)
            .filter_map(|start| self.ik_flange_from(base_from_flange, &start, config))
            .find(|solution| accept(solution))
    }

    /// One local solve from `start` (clamped into the limits): the nearest solution the
    /// iteration converges to, or `None`.
    pub fn ik_flange_from(
        &self,
        base_from_flange: &Isometry3,
        start: &[f64; DOF],
        config: &IkConfig,
    ) -> Option<[f64; DOF]> {
        if !start.iter().all(|v| v.is_finite()) {
            return None;
        }
        let target = Rigid::from_isometry(base_from_flange);
        let mut q = self.clamp_to_limits(start);
        let mut chain = self.rigid_chain(&q);
        let mut e = rigid_error(&target, &chain.flange);
        let mut cost = e.norm_squared();
        let mut cost_checkpoint = cost;
        // Multiplies the damping after a step that made things worse (LM's trust region).
        let mut damping_scale = config.damping_gain;
        for iteration in 0..config.max_iterations {
            if e.fixed_rows::<3>(0).norm() < config.converged_position_m
                && e.fixed_rows::<3>(3).norm() < config.converged_rotation_rad
            {
                break;
            }
            // A seed that stops improving is in a local minimum (often a limit): give up on
            // it early rather than spend the whole budget.
            if iteration % config.stall_window.max(1) == config.stall_window.max(1) - 1 {
                if cost > config.stall_ratio * cost_checkpoint {
                    break;
                }
                cost_checkpoint = cost;
            }
            let damping = damping_scale * cost + config.damping_floor;
            let step = self.lm_step(&q, &chain, &e, damping, config);
            let mut next = q;
            for i in 0..DOF {
                next[i] = (q[i] + step[i]).clamp(self.limits[i].0, self.limits[i].1);
            }
            let next_chain = self.rigid_chain(&next);
            let next_e = rigid_error(&target, &next_chain.flange);
            let next_cost = next_e.norm_squared();
            if next_cost.is_nan() || next_cost >= cost {
                // Shrink the step and retry; past a point the linearisation is hopeless.
                damping_scale *= 8.0;
                if damping_scale > 1e6 * config.damping_gain {
                    break;
                }
                continue;
            }
            damping_scale = (damping_scale * 0.5).max(config.damping_gain);
            q = next;
            chain = next_chain;
            e = next_e;
            cost = next_cost;
        }
        let (position_m, rotation_rad) = pose_error(base_from_flange, &chain.flange.to_isometry());
        (position_m <= POSITION_TOLERANCE_M
            && rotation_rad <= ROTATION_TOLERANCE_RAD
            && self.within_limits(&q))
        .then_some(q)
    }

    /// One damped step; joints at a limit whose step points outward are frozen and the step
    /// recomputed without them.
    fn lm_step(
        &self,
        q: &[f64; DOF],
        chain: &RigidChain,
        e: &Vector6<f64>,
        damping: f64,
        config: &IkConfig,
    ) -> [f64; DOF] {
        let mut jacobian = self.jacobian_of(chain);
        let mut step = [0.0; DOF];
        for pass in 0..2 {
            let a = jacobian * jacobian.transpose() + Matrix6::identity() * damping;
            let Some(cholesky) = a.cholesky() else {
                return [0.0; DOF];
            };
            let dq = jacobian.transpose() * cholesky.solve(e);
            let largest = dq.amax();
            let scale = if largest > config.max_step_rad {
                config.max_step_rad / largest
            } else {
                1.0
            };
            let mut blocked = false;
            for i in 0..DOF {
                step[i] = dq[i] * scale;
                let (lo, hi) = self.limits[i];
                let pushes_out = (q[i] <= lo && step[i] < 0.0) || (q[i] >= hi && step[i] > 0.0);
                if pushes_out && pass == 0 {
                    jacobian.column_mut(i).fill(0.0);
                    blocked = true;
                }
            }
            if !blocked {
                break;
            }
        }
        step
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_vector_matches_the_quaternion_one_up_to_a_half_turn() {
        for (axis, angle) in [
            (Vector3::new(1.0, 2.0, 3.0), 0.3),
            (Vector3::new(-1.0, 0.5, 0.0), 1e-8),
            (Vector3::new(0.0, 1.0, 1.0), 3.0),
            (Vector3::new(0.2, -1.0, 0.4), PI - 1e-7),
        ] {
            let q = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            let got = rotation_vector(&q.to_rotation_matrix().into_inner());
            let expected = q.scaled_axis();
            assert!(
                (got - expected).norm() < 1e-6,
                "{angle}: {got:?} vs {expected:?}"
            );
        }
    }
}
