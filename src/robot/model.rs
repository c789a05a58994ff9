//! The kinematic chain of a 7-revolute arm read from a URDF with urdf-rs. The paper uses a
//! Panda (sec. IV) but states no model; ours is written from Franka's published parameters.
//!
//! We follow the chain back from the TCP link ([`TCP_LINK`]) to the root, so the fingers,
//! which hang off the hand on prismatic joints, are not part of it: the gripper file, not the
//! URDF, describes the hand the planner uses. Fixed joints between the revolute ones are
//! folded into constant offsets once, so forward kinematics is seven rotations and eight
//! constant transforms.

use super::collision::Primitive;
use super::kinematics::Rigid;
use super::{RobotError, DOF};
use crate::geometry::{Isometry3, UnitQuaternion, UnitVector3, Vector3};
use nalgebra::Translation3;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

/// The flange link (the tool mounting face) of the Panda URDF.
pub const FLANGE_LINK: &str = "panda_link8";
/// The tool centre point link of the Panda URDF (between the fingertips).
pub const TCP_LINK: &str = "panda_hand_tcp";

/// One revolute joint of the arm, as the URDF states it.
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    /// Joint name.
    pub name: String,
    /// Parent link name.
    pub parent_link: String,
    /// Child link name.
    pub child_link: String,
    /// `parent_from_joint`: the URDF `<origin>` (xyz then rpy).
    pub parent_from_joint: Isometry3,
    /// Rotation axis in the joint frame, unit length.
    pub axis: UnitVector3,
    /// Lower position limit, radians.
    pub lower_rad: f64,
    /// Upper position limit, radians.
    pub upper_rad: f64,
    /// Velocity limit, rad/s.
    pub velocity_rad_s: f64,
    /// Effort limit, N·m.
    pub effort_nm: f64,
}

/// A collision primitive attached to a link of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkCollision {
    /// The link it belongs to.
    pub link: String,
    /// How many revolute joints precede the link (0: rigid with the base, 7: after joint 7).
    pub after_joint: usize,
    /// True for links at or beyond the flange (the hand), which belong to the gripper.
    pub beyond_flange: bool,
    /// `moving_frame_from_shape`: from the shape to the child frame of joint `after_joint`
    /// (or to the base frame when `after_joint` is 0).
    pub frame_from_shape: Isometry3,
    /// The shape.
    pub shape: Primitive,
}

/// A 7-revolute arm with a flange and a TCP, read from a URDF.
#[derive(Debug, Clone)]
pub struct Robot {
    pub(super) source: PathBuf,
    pub(super) root_link: String,
    pub(super) joints: Vec<JointInfo>,
    pub(super) limits: [(f64, f64); DOF],
    /// `offsets[i]`: from the child frame of joint i-1 (the base for i = 0) to joint i's frame.
    pub(super) offsets: [Isometry3; DOF],
    pub(super) axes: [UnitVector3; DOF],
    /// The same offsets as matrices, for the IK loop.
    pub(super) offsets_rigid: [Rigid; DOF],
    pub(super) last_from_flange_rigid: Rigid,
    /// Joints whose axis is exactly z (all of the Panda's) take a faster rotation.
    pub(super) axis_is_z: [bool; DOF],
    pub(super) flange_from_tcp: Isometry3,
    pub(super) collisions: Vec<LinkCollision>,
    pub(super) mesh_collisions_skipped: usize,
    /// Upper bound on the distance from joint 1's origin to the flange, over all q.
    pub(super) max_reach_m: f64,
}

fn pose_from_urdf(pose: &urdf_rs::Pose) -> Option<Isometry3> {
    let [x, y, z] = *pose.xyz;
    let [roll, pitch, yaw] = *pose.rpy;
    if ![x, y, z, roll, pitch, yaw].iter().all(|v| v.is_finite()) {
        return None;
    }
    // URDF rpy is extrinsic x, then y, then z: R = Rz(yaw) Ry(pitch) Rx(roll), which is
    // nalgebra's convention for `from_euler_angles`.
    Some(Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    ))
}

impl Robot {
    /// Reads and validates a URDF file. Errors name the file and what is wrong (unreadable,
    /// not URDF, missing flange/TCP link, a chain that is not 7 revolute joints, bad limits).
    pub fn from_urdf(path: &Path) -> Result<Robot, RobotError> {
        let text = std::fs::read_to_string(path).map_err(|source| RobotError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_urdf_str(&text, path)
    }

    /// Parses URDF text; `source` is only used to name the origin in errors.
    pub fn from_urdf_str(text: &str, source: &Path) -> Result<Robot, RobotError> {
        let path = source.to_path_buf();
        let urdf = urdf_rs::read_from_string(text).map_err(|e| RobotError::Parse {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let bad_value = |what: String| RobotError::BadValue {
            path: path.clone(),
            what,
        };
        let links: HashMap<&str, &urdf_rs::Link> =
            urdf.links.iter().map(|l| (l.name.as_str(), l)).collect();
        for joint in &urdf.joints {
            for (link, role) in [(&joint.parent.link, "parent"), (&joint.child.link, "child")] {
                if !links.contains_key(link.as_str()) {
                    return Err(RobotError::MissingLink {
                        path: path.clone(),
                        link: link.clone(),
                        why: format!("{role} of joint '{}'", joint.name),
                    });
                }
            }
        }
        for (link, why) in [
            (FLANGE_LINK, "the flange"),
            (TCP_LINK, "the tool centre point"),
        ] {
            if !links.contains_key(link) {
                return Err(RobotError::MissingLink {
                    path: path.clone(),
                    link: link.to_string(),
                    why: why.to_string(),
                });
            }
        }

        // Walk from the TCP to the root through each link's parent joint.
        let parent_joint: HashMap<&str, &urdf_rs::Joint> = urdf
            .joints
            .iter()
            .map(|j| (j.child.link.as_str(), j))
            .collect();
        let mut chain: Vec<&urdf_rs::Joint> = Vec::new();
        let mut seen: HashSet<&str> = HashSet::new();
        let mut link = TCP_LINK;
        while let Some(joint) = parent_joint.get(link) {
            if !seen.insert(link) {
                return Err(bad_value(format!(
                    "the joints form a cycle through link '{link}'"
                )));
            }
            chain.push(joint);
            link = joint.parent.link.as_str();
        }
        let root_link = link.to_string();
        chain.reverse();

        let not_seven = |problem: String| RobotError::NotSevenRevolute {
            path: path.clone(),
            root: root_link.clone(),
            tip: TCP_LINK.to_string(),
            problem,
        };
        let revolute: Vec<&str> = chain
            .iter()
            .filter(|j| j.joint_type == urdf_rs::JointType::Revolute)
            .map(|j| j.name.as_str())
            .collect();
        if let Some(other) = chain.iter().find(|j| {
            !matches!(
                j.joint_type,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Fixed
            )
        }) {
            return Err(not_seven(format!(
                "joint '{}' is {:?}; only revolute and fixed joints may lie on the arm",
                other.name, other.joint_type
            )));
        }
        if revolute.len() != DOF {
            return Err(not_seven(format!(
                "found {} revolute joints {:?} (a joint is missing or extra; the chain starts at '{}')",
                revolute.len(),
                revolute,
                root_link
            )));
        }

        let mut joints = Vec::with_capacity(DOF);
        let mut offsets = [Isometry3::identity(); DOF];
        let mut axes = [UnitVector3::new_unchecked(Vector3::z()); DOF];
        let mut limits = [(0.0, 0.0); DOF];
        let mut collisions = Vec::new();
        let mut mesh_collisions_skipped = 0;
        // Accumulates fixed transforms since the last revolute joint's child frame.
        let mut pending = Isometry3::identity();
        let mut flange: Option<Isometry3> = None;
        let mut flange_from_tcp = Isometry3::identity();
        let mut add_collisions = |link_name: &str,
                                  after_joint: usize,
                                  beyond_flange: bool,
                                  frame_from_link: &Isometry3|
         -> Result<(), RobotError> {
            let Some(link) = links.get(link_name) else {
                return Ok(());
            };
            for (k, collision) in link.collision.iter().enumerate() {
                let link_from_shape = pose_from_urdf(&collision.origin).ok_or_else(|| {
                    bad_value(format!(
                        "collision {k} of link '{link_name}' has a non-finite origin"
                    ))
                })?;
                match Primitive::from_urdf(&collision.geometry)
                    .map_err(|e| bad_value(format!("collision {k} of link '{link_name}': {e}")))?
                {
                    Some(shape) => collisions.push(LinkCollision {
                        link: link_name.to_string(),
                        after_joint,
                        beyond_flange,
                        frame_from_shape: frame_from_link * link_from_shape,
                        shape,
                    }),
                    None => mesh_collisions_skipped += 1,
                }
            }
            Ok(())
        };
        add_collisions(&root_link, 0, false, &Isometry3::identity())?;
        for joint in &chain {
            let parent_from_joint = pose_from_urdf(&joint.origin).ok_or_else(|| {
                bad_value(format!("joint '{}' has a non-finite origin", joint.name))
            })?;
            let i = joints.len();
            let beyond_flange = flange.is_some();
            if joint.joint_type == urdf_rs::JointType::Fixed {
                pending *= parent_from_joint;
                if beyond_flange {
                    flange_from_tcp *= parent_from_joint;
                }
            } else {
                if beyond_flange {
                    return Err(not_seven(format!(
                        "revolute joint '{}' lies beyond the flange '{FLANGE_LINK}'",
                        joint.name
                    )));
                }
                let [ax, ay, az] = *joint.axis.xyz;
                let axis = Vector3::new(ax, ay, az);
                let norm = axis.norm();
                if !(norm.is_finite() && norm > 1e-9) {
                    return Err(bad_value(format!(
                        "joint '{}' has a zero or non-finite axis",
                        joint.name
                    )));
                }
                let (lower, upper) = (joint.limit.lower, joint.limit.upper);
                if !(lower.is_finite() && upper.is_finite() && lower < upper) {
                    return Err(RobotError::BadLimits {
                        path: path.clone(),
                        joint: joint.name.clone(),
                        lower,
                        upper,
                    });
                }
                offsets[i] = pending * parent_from_joint;
                pending = Isometry3::identity();
                axes[i] = UnitVector3::new_normalize(axis);
                limits[i] = (lower, upper);
                joints.push(JointInfo {
                    name: joint.name.clone(),
                    parent_link: joint.parent.link.clone(),
                    child_link: joint.child.link.clone(),
                    parent_from_joint,
                    axis: axes[i],
                    lower_rad: lower,
                    upper_rad: upper,
                    velocity_rad_s: joint.limit.velocity,
                    effort_nm: joint.limit.effort,
                });
            }
            let after_joint = joints.len();
            if joint.child.link == FLANGE_LINK {
                if after_joint != DOF {
                    return Err(not_seven(format!(
                        "the flange '{FLANGE_LINK}' comes after only {after_joint} revolute joints"
                    )));
                }
                flange = Some(pending);
            }
            add_collisions(&joint.child.link, after_joint, flange.is_some(), &pending)?;
        }
        let Some(last_from_flange) = flange else {
            return Err(not_seven(format!(
                "the flange '{FLANGE_LINK}' is not on the chain to '{TCP_LINK}'"
            )));
        };

        // Joint i's rotation never moves joint i's origin, so the offsets' lengths bound how
        // far the flange can get from joint 1.
        let max_reach_m = offsets[1..]
            .iter()
            .map(|o| o.translation.vector.norm())
            .sum::<f64>()
            + last_from_flange.translation.vector.norm();

        Ok(Robot {
            offsets_rigid: offsets.map(|o| Rigid::from_isometry(&o)),
            last_from_flange_rigid: Rigid::from_isometry(&last_from_flange),
            axis_is_z: axes.map(|a| a.into_inner() == Vector3::z()),
            source: path,
            root_link,
            joints,
            limits,
            offsets,
            axes,
            flange_from_tcp,
            collisions,
            mesh_collisions_skipped,
            max_reach_m,
        })
    }

    /// The file the model was read from.
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// The root link (the base frame of all `base_from_*` poses).
    pub fn root_link(&self) -> &str {
        &self.root_link
    }

    /// The seven revolute joints, joint 1 first.
    pub fn joints(&self) -> &[JointInfo] {
        &self.joints
    }

    /// `(lower, upper)` position limits of the seven joints, radians.
    pub fn joint_limits(&self) -> &[(f64, f64); DOF] {
        &self.limits
    }

    /// `flange_from_tcp` as the URDF states it (the Franka Hand's TCP for our URDF).
    pub fn urdf_flange_from_tcp(&self) -> &Isometry3 {
        &self.flange_from_tcp
    }

    /// The primitive collision shapes of the chain's links (mesh collisions are skipped).
    pub fn collisions(&self) -> &[LinkCollision] {
        &self.collisions
    }

    /// How many mesh collision elements were skipped because they are not primitives.
    pub fn mesh_collisions_skipped(&self) -> usize {
        self.mesh_collisions_skipped
    }

    /// An upper bound on the distance from joint 1's origin to the flange, metres.
    pub fn max_reach_m(&self) -> f64 {
        self.max_reach_m
    }

    /// True when every joint is finite and within its limits.
    pub fn within_limits(&self, q: &[f64; DOF]) -> bool {
        q.iter()
            .zip(self.limits.iter())
            .all(|(v, (lo, hi))| v.is_finite() && *v >= *lo && *v <= *hi)
    }

    /// `q` with every joint clamped into its limits.
    pub fn clamp_to_limits(&self, q: &[f64; DOF]) -> [f64; DOF] {
        let mut out = *q;
        for (v, (lo, hi)) in out.iter_mut().zip(self.limits.iter()) {
            *v = v.clamp(*lo, *hi);
        }
        out
    }
}
