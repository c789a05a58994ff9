//! Forward kinematics and the geometric Jacobian of the arm, for the reachability test of
//! sec. III-D (the paper states no kinematics of its own).
//!
//! Poses are `base_from_*` with the base the URDF's root link (`panda_link0`). The Jacobian
//! is the geometric one at the flange origin, in the base frame, rows (v_x, v_y, v_z, ω_x,
//! ω_y, ω_z): column i is (a_i × (p_flange − o_i), a_i) for joint axis a_i through o_i.

use super::{Robot, DOF};
use crate::geometry::{Isometry3, Point3, UnitQuaternion, UnitVector3, Vector3};
use nalgebra::{Matrix3, Rotation3, SMatrix, Translation3};

/// The 6×7 geometric Jacobian (linear rows first), base frame, at the flange.
pub type Jacobian = SMatrix<f64, 6, DOF>;

/// Every frame of one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainFrames {
    /// `base_from_child_i`: the child link frame of joint i (after its rotation).
    pub base_from_joint: [Isometry3; DOF],
    /// `base_from_flange`.
    pub base_from_flange: Isometry3,
}

/// A rigid transform as a rotation matrix and a translation. The IK loop composes these
/// rather than quaternions: a rotation about z is then two column combinations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Rigid {
    pub(super) rotation: Matrix3<f64>,
    pub(super) translation: Vector3,
}

impl Rigid {
    pub(super) fn from_isometry(pose: &Isometry3) -> Rigid {
        Rigid {
            rotation: pose.rotation.to_rotation_matrix().into_inner(),
            translation: pose.translation.vector,
        }
    }

    pub(super) fn to_isometry(self) -> Isometry3 {
        Isometry3::from_parts(
            Translation3::from(self.translation),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation)),
        )
    }

    fn then(&self, other: &Rigid) -> Rigid {
        Rigid {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// `self` followed by a rotation of `angle_rad` about `axis` (of the child frame).
    fn rotated(&self, axis: &UnitVector3, z_axis: bool, angle_rad: f64) -> Rigid {
        let (s, c) = angle_rad.sin_cos();
        let rotation = if z_axis {
            let (x, y) = (self.rotation.column(0), self.rotation.column(1));
            Matrix3::from_columns(&[x * c + y * s, y * c - x * s, self.rotation.column(2).into()])
        } else {
            self.rotation * Rotation3::from_axis_angle(axis, angle_rad).into_inner()
        };
        Rigid {
            rotation,
            translation: self.translation,
        }
    }
}

/// The frames of one configuration as [`Rigid`]s: what the IK iterates on.
#[derive(Debug, Clone, Copy)]
pub(super) struct RigidChain {
    pub(super) joints: [Rigid; DOF],
    pub(super) flange: Rigid,
}

impl Robot {
    pub(super) fn rigid_chain(&self, q: &[f64; DOF]) -> RigidChain {
        let identity = Rigid {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        };
        let mut joints = [identity; DOF];
        let mut current = identity;
        for i in 0..DOF {
            current = current.then(&self.offsets_rigid[i]).rotated(
                &self.axes[i],
                self.axis_is_z[i],
                q[i],
            );
            joints[i] = current;
        }
        RigidChain {
            joints,
            flange: current.then(&self.last_from_flange_rigid),
        }
    }

    pub(super) fn jacobian_of(&self, chain: &RigidChain) -> Jacobian {
        let flange = chain.flange.translation;
        let mut jacobian = Jacobian::zeros();
        for i in 0..DOF {
            let frame = &chain.joints[i];
            let axis = frame.rotation * self.axes[i].into_inner();
            let linear = axis.cross(&(flange - frame.translation));
            jacobian.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
            jacobian.fixed_view_mut::<3, 1>(3, i).copy_from(&axis);
        }
        jacobian
    }

    /// All joint frames and the flange at `q`.
    pub fn chain_frames(&self, q: &[f64; DOF]) -> ChainFrames {
        let chain = self.rigid_chain(q);
        ChainFrames {
            base_from_joint: chain.joints.map(Rigid::to_isometry),
            base_from_flange: chain.flange.to_isometry(),
        }
    }

    /// `base_from_flange` (panda_link8) at `q`.
    pub fn fk_flange(&self, q: &[f64; DOF]) -> Isometry3 {
        self.rigid_chain(q).flange.to_isometry()
    }

    /// `base_from_tcp` of the URDF's TCP link (panda_hand_tcp) at `q`.
    pub fn fk_tcp(&self, q: &[f64; DOF]) -> Isometry3 {
        self.fk_flange(q) * self.flange_from_tcp
    }

    /// The origins of joints 1–7 (each on its axis) and the flange, base frame.
    pub fn joint_origins(&self, q: &[f64; DOF]) -> [Point3; DOF + 1] {
        let chain = self.rigid_chain(q);
        let mut out = [Point3::origin(); DOF + 1];
        for (o, f) in out.iter_mut().zip(chain.joints.iter()) {
            *o = Point3::from(f.translation);
        }
        out[DOF] = Point3::from(chain.flange.translation);
        out
    }

    /// The geometric Jacobian at the flange for already computed frames.
    pub fn jacobian_from_frames(&self, frames: &ChainFrames) -> Jacobian {
        let flange = frames.base_from_flange.translation.vector;
        let mut jacobian = Jacobian::zeros();
        for i in 0..DOF {
            let frame = &frames.base_from_joint[i];
            let axis = frame.rotation * self.axes[i].into_inner();
            let linear = axis.cross(&(flange - frame.translation.vector));
            jacobian.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
            jacobian.fixed_view_mut::<3, 1>(3, i).copy_from(&axis);
        }
        jacobian
    }

    /// The geometric Jacobian at the flange at `q`.
    pub fn jacobian_flange(&self, q: &[f64; DOF]) -> Jacobian {
        self.jacobian_of(&self.rigid_chain(q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vector3;

    const MINI_ARM: &str = r#"<robot name="mini">
      <link name="panda_link0"/>
      <link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/><link name="l5"/><link name="l6"/><link name="l7"/>
      <link name="panda_link8"/><link name="panda_hand_tcp"/>
      <joint name="j1" type="revolute"><origin xyz="0 0 0.1"/><parent link="panda_link0"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>
      <joint name="j2" type="revolute"><origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/><parent link="l1"/><child link="l2"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>
      <joint name="j3" type="revolute"><origin xyz="0.3 0 0"/><parent link="l2"/><child link="l3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>
      <joint name="j4" type="revolute"><origin xyz="0.2 0 0"/><parent link="l3"/><child link="l4"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" velocity="1"/></joint>
      <joint name="j5" type="revolute"><origin xyz="0.1 0 0"/><parent link="l4"/><child link="l5"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="1"/></joint>
      <joint name="j6" type="revolute"><origin xyz="0.1 0 0"/><parent link="l5"/><child link="l6"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>
      <joint name="j7" type="revolute"><origin xyz="0.05 0 0"/><parent link="l6"/><child link="l7"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" velocity="1"/></joint>
      <joint name="f" type="fixed"><origin xyz="0.05 0 0"/><parent link="l7"/><child link="panda_link8"/></joint>
      <joint name="t" type="fixed"><origin xyz="0 0 0.1"/><parent link="panda_link8"/><child link="panda_hand_tcp"/></joint>
    </robot>"#;

    fn mini() -> Robot {
        Robot::from_urdf_str(MINI_ARM, std::path::Path::new("mini.urdf")).unwrap()
    }

    #[test]
    fn straight_arm_and_a_quarter_turn() {
        let robot = mini();
        // j2 tilts the chain so that its x runs horizontally: the flange at q = 0 lies
        // 0.3 + 0.2 + 0.1 + 0.1 + 0.05 + 0.05 = 0.8 m along x, 0.3 m up.
        let flange = robot.fk_flange(&[0.0; DOF]).translation.vector;
        assert!((flange - Vector3::new(0.8, 0.0, 0.3)).norm() < 1e-12);
        // Turning j1 by 90° swings it onto y.
        let mut q = [0.0; DOF];
        q[0] = std::f64::consts::FRAC_PI_2;
        let flange = robot.fk_flange(&q).translation.vector;
        assert!((flange - Vector3::new(0.0, 0.8, 0.3)).norm() < 1e-12);
    }

    #[test]
    fn matrix_chain_agrees_with_quaternion_composition() {
        let robot = mini();
        let q = [0.3, -0.4, 0.5, 0.2, -0.7, 0.9, 0.1];
        let mut current = Isometry3::identity();
        for ((offset, axis), angle_rad) in robot.offsets.iter().zip(&robot.axes).zip(q) {
            current = current * offset * UnitQuaternion::from_axis_angle(axis, angle_rad);
        }
        let expected = current * robot.last_from_flange_rigid.to_isometry();
        let got = robot.fk_flange(&q);
        assert!((got.translation.vector - expected.translation.vector).norm() < 1e-12);
        assert!(got.rotation.angle_to(&expected.rotation) < 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let robot = mini();
        let q = [0.3, -0.4, 0.5, 0.2, -0.7, 0.9, 0.1];
        let jacobian = robot.jacobian_flange(&q);
        let h = 1e-6;
        let base = robot.fk_flange(&q);
        for i in 0..DOF {
            let mut qh = q;
            qh[i] += h;
            let moved = robot.fk_flange(&qh);
            let linear = (moved.translation.vector - base.translation.vector) / h;
            let angular = (moved.rotation * base.rotation.inverse()).scaled_axis() / h;
            for r in 0..3 {
                assert!(
                    (jacobian[(r, i)] - linear[r]).abs() < 1e-5,
                    "v{r} of joint {i}"
                );
                assert!(
                    (jacobian[(r + 3, i)] - angular[r]).abs() < 1e-5,
                    "w{r} of joint {i}"
                );
            }
        }
    }
}
