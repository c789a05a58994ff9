//! The arm: a Franka Emika Panda model parsed from our own URDF, forward and inverse
//! kinematics within joint limits, and the reachability test of sec. III-D.
//!
//! The paper (sec. III-D, IV) only uses the arm to discard grasps it cannot execute: "the
//! robot must reach the grasp pose". Issue 4 makes that concrete: a grasp is reachable if
//! the arm reaches both the grasp pose and a pre-grasp pose 10 cm back along the approach
//! axis, within joint limits. The paper does not say how its IK works; we depart from
//! "whatever MoveIt does" with a damped least-squares (Levenberg–Marquardt) solver on the
//! 6-D pose error, restarted from a fixed list of seeds, because it is deterministic, needs
//! no external library and takes tens of microseconds per solve.
//!
//! - [`model`]: the kinematic chain from `models/robots/panda.urdf` (urdf-rs), validated.
//! - [`kinematics`]: forward kinematics to the flange and TCP, the geometric Jacobian.
//! - [`ik`]: inverse kinematics, accepted only within 1 mm / 0.5° and the joint limits.
//! - [`reach`]: [`Reachability`], the robot placed in the world with a gripper's TCP.
//! - [`collision`]: the URDF's primitive collision shapes and their clearance to a plane.

pub mod collision;
pub mod ik;
pub mod kinematics;
pub mod model;
pub mod reach;

pub use collision::Primitive;
pub use ik::{IkConfig, POSITION_TOLERANCE_M, ROTATION_TOLERANCE_RAD};
pub use model::{JointInfo, LinkCollision, Robot, FLANGE_LINK, TCP_LINK};
pub use reach::{default_world_from_base, franka_hand_flange_from_tcp, Approach, Reachability};

use std::path::PathBuf;

/// Where the Panda URDF lives under the model store root (`models/`).
pub const URDF_RELATIVE_PATH: &str = "robots/panda.urdf";

/// The number of actuated joints of the arm.
pub const DOF: usize = 7;

/// A joint configuration, radians, joint 1 first.
pub type Joints = [f64; DOF];

/// Why a robot description was rejected. Every variant names the file it came from.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The file could not be read.
    #[error("cannot read robot description {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The text is not a URDF urdf-rs can parse.
    #[error("robot description {path} is not valid URDF: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What urdf-rs reported.
        message: String,
    },
    /// A link the model needs (the flange, the TCP, a joint's parent or child) is absent.
    #[error("robot description {path}: link '{link}' is missing ({why})")]
    MissingLink {
        /// The file.
        path: PathBuf,
        /// The link name.
        link: String,
        /// Which part of the model needed it.
        why: String,
    },
    /// The chain from the root link to the TCP is not seven revolute joints plus fixed ones.
    #[error("robot description {path}: the chain from '{root}' to '{tip}' is not a 7-revolute arm: {problem}")]
    NotSevenRevolute {
        /// The file.
        path: PathBuf,
        /// The root link of the chain.
        root: String,
        /// The link the chain was followed from.
        tip: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A joint's limits are absent, not finite, or empty.
    #[error("robot description {path}: joint '{joint}' has bad limits [{lower}, {upper}] rad")]
    BadLimits {
        /// The file.
        path: PathBuf,
        /// The joint name.
        joint: String,
        /// Lower limit as read.
        lower: f64,
        /// Upper limit as read.
        upper: f64,
    },
    /// A joint's origin, axis or a collision shape has a zero, negative or non-finite value.
    #[error("robot description {path}: {what}")]
    BadValue {
        /// The file.
        path: PathBuf,
        /// The offending element and value.
        what: String,
    },
}
