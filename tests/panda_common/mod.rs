//! The shipped Panda hand and arm, as the planner tests load them.

use keygrasp::grasp::Gripper;
use keygrasp::robot::{default_world_from_base, Reachability, Robot};
use std::path::Path;
use std::sync::Arc;

/// The shipped `panda_hand.json` and the arm at the default base pose (no table check).
pub fn panda() -> (Gripper, Reachability) {
    let root = env!("CARGO_MANIFEST_DIR");
    let gripper = Gripper::load(Path::new(&format!(
        "{root}/models/grippers/panda_hand.json"
    )))
    .unwrap();
    let robot = Robot::from_urdf(Path::new(&format!("{root}/models/robots/panda.urdf"))).unwrap();
    let reach = Reachability::new(
        Arc::new(robot),
        default_world_from_base(),
        gripper.flange_from_tcp().unwrap(),
    );
    (gripper, reach)
}
