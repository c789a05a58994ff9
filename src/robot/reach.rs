//! Reachability of grasp poses (sec. III-D: a grasp is kept only if the robot can execute
//! it). Issue 4 defines executable as: the arm reaches the grasp pose and a pre-grasp pose
//! `retreat_m` back along the approach axis (−z of the TCP), both within joint limits, the
//! pre-grasp solved from the grasp's joints so the two are on one branch of the arm.
//!
//! What is checked: joint limits; FK of every returned solution within 1 mm / 0.5°; every
//! joint origin and every primitive collision shape of arm links 1–7 above the table plane.
//! What is not: self-collision, the arm against the object, and the hand (the planner checks
//! the gripper's own boxes, since the hand comes from the gripper file, not the URDF), nor
//! the path between pre-grasp and grasp beyond its two ends.

use super::{Robot, DOF};
use crate::geometry::{Isometry3, Plane, UnitQuaternion};
use nalgebra::Translation3;
use std::sync::Arc;

/// The default `world_from_base` (INTERFACES.md): base 0.45 m behind the world origin along
/// −x, unrotated, so the base x axis points at an object near the origin.
pub fn default_world_from_base() -> Isometry3 {
    Isometry3::translation(-0.45, 0.0, 0.0)
}

/// The Franka Hand's `flange_from_tcp`: rot_z(−π/4) · trans_z(0.1034 m).
pub fn franka_hand_flange_from_tcp() -> Isometry3 {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), -std::f64::consts::FRAC_PI_4),
    ) * Isometry3::translation(0.0, 0.0, 0.1034)
}

/// The joints of an executable grasp: at the grasp pose and at its pre-grasp pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// Joints at the grasp pose.
    pub grasp: [f64; DOF],
    /// Joints at the pre-grasp pose, found from `grasp`.
    pub pregrasp: [f64; DOF],
}

/// The arm placed in the world with a gripper's TCP.
#[derive(Debug, Clone)]
pub struct Reachability {
    /// The arm model.
    pub robot: Arc<Robot>,
    /// Where the arm's base stands in the world.
    pub world_from_base: Isometry3,
    /// The gripper's TCP relative to the flange (from the gripper file).
    pub flange_from_tcp: Isometry3,
    /// The table, world frame: solutions with an arm link through it are rejected.
    /// `None` skips the check.
    pub table: Option<Plane>,
}

impl Reachability {
    /// The arm at `world_from_base` with the given TCP, standing on the table `z = 0`.
    pub fn new(robot: Arc<Robot>, world_from_base: Isometry3, flange_from_tcp: Isometry3) -> Self {
        Reachability {
            robot,
            world_from_base,
            flange_from_tcp,
            table: Some(Plane::table_z0()),
        }
    }

    /// The same arm with another table plane (or none).
    pub fn with_table(mut self, table: Option<Plane>) -> Self {
        self.table = table;
        self
    }

    /// `base_from_flange` that puts the TCP at `world_from_tcp`.
    pub fn base_from_flange(&self, world_from_tcp: &Isometry3) -> Isometry3 {
        self.world_from_base.inverse() * world_from_tcp * self.flange_from_tcp.inverse()
    }

    /// `world_from_tcp` at joints `q` (FK through the gripper's TCP).
    pub fn world_from_tcp(&self, q: &[f64; DOF]) -> Isometry3 {
        self.world_from_base * self.robot.fk_flange(q) * self.flange_from_tcp
    }

    /// True when no joint origin and no collision primitive of arm links 1–7 is below the
    /// table (always true without a table).
    pub fn clears_table(&self, q: &[f64; DOF]) -> bool {
        let Some(table) = self.table else {
            return true;
        };
        // Work in the base frame: move the plane there once instead of every shape out.
        let normal = self
            .world_from_base
            .rotation
            .inverse_transform_vector(&table.normal);
        let offset_m = table.offset_m - table.normal.dot(&self.world_from_base.translation.vector);
        let chain = self.robot.rigid_chain(q);
        let origins_clear = chain
            .joints
            .iter()
            .chain(std::iter::once(&chain.flange))
            .all(|f| normal.dot(&f.translation) >= offset_m);
        origins_clear
            && self
                .robot
                .collisions()
                .iter()
                .filter(|c| c.after_joint >= 1 && !c.beyond_flange)
                .all(|c| {
                    let joint = &chain.joints[c.after_joint - 1];
                    let centre =
                        joint.rotation * c.frame_from_shape.translation.vector + joint.translation;
                    let normal_in_shape = c
                        .frame_from_shape
                        .rotation
                        .inverse_transform_vector(&(joint.rotation.transpose() * normal));
                    normal.dot(&centre) - offset_m >= c.shape.extent_along_m(&normal_in_shape)
                })
    }

    /// Joints that put the TCP at `world_from_tcp` within limits, tolerance and clear of the
    /// table; `seed` is tried first.
    pub fn reach(
        &self,
        world_from_tcp: &Isometry3,
        seed: Option<&[f64; DOF]>,
    ) -> Option<[f64; DOF]> {
        let target = self.base_from_flange(world_from_tcp);
        self.robot
            .ik_flange_where(&target, seed, &Default::default(), |q| self.clears_table(q))
    }

    /// Joints for the grasp and for the pre-grasp `retreat_m` back along the TCP's −z, both
    /// reachable and clear of the table; `None` if no seed gives both.
    pub fn reach_approach(&self, world_from_tcp: &Isometry3, retreat_m: f64) -> Option<Approach> {
        if !retreat_m.is_finite() {
            return None;
        }
        let world_from_pregrasp = world_from_tcp * Isometry3::translation(0.0, 0.0, -retreat_m);
        let pregrasp_target = self.base_from_flange(&world_from_pregrasp);
        let grasp_target = self.base_from_flange(world_from_tcp);
        let config = Default::default();
        let mut pregrasp = None;
        let mut grasp_reachable = false;
        let forward = self
            .robot
            .ik_flange_where(&grasp_target, None, &config, |q| {
                if !self.clears_table(q) {
                    return false;
                }
                grasp_reachable = true;
                // Only a local solve from the grasp: a pre-grasp on another branch of the arm
                // would need a reconfiguration, not a 10 cm retreat.
                pregrasp = self
                    .robot
                    .ik_flange_from(&pregrasp_target, q, &config)
                    .filter(|p| self.clears_table(p));
                pregrasp.is_some()
            });
        if let (Some(grasp), Some(pregrasp)) = (forward, pregrasp) {
            return Some(Approach { grasp, pregrasp });
        }
        if !grasp_reachable {
            return None;
        }
        // The grasp's seeds all led to postures that could not retreat (typically a joint
        // at its limit). Search from the other end: a pre-grasp posture that can descend.
        let mut grasp = None;
        let pregrasp = self
            .robot
            .ik_flange_where(&pregrasp_target, None, &config, |p| {
                if !self.clears_table(p) {
                    return false;
                }
                grasp = self
                    .robot
                    .ik_flange_from(&grasp_target, p, &config)
                    .filter(|q| self.clears_table(q));
                grasp.is_some()
            })?;
        Some(Approach {
            grasp: grasp?,
            pregrasp,
        })
    }

    /// The grasp's joints when both the grasp and its pre-grasp `retreat_m` back along the
    /// approach axis are reachable (see [`Reachability::reach_approach`]).
    pub fn reach_with_pregrasp(
        &self,
        world_from_tcp: &Isometry3,
        retreat_m: f64,
    ) -> Option<[f64; DOF]> {
        self.reach_approach(world_from_tcp, retreat_m)
            .map(|a| a.grasp)
    }
}
