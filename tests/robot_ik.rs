//! Inverse kinematics and reachability of the Panda: round trips on random reachable poses,
//! unreachable poses rejected, and the grasp + pre-grasp test on a top-down grasp.

use keygrasp::geometry::{Isometry3, Plane, UnitQuaternion, Vector3};
use keygrasp::robot::{
    default_world_from_base, franka_hand_flange_from_tcp, ik::pose_error, IkConfig, Reachability,
    Robot, DOF, POSITION_TOLERANCE_M, ROTATION_TOLERANCE_RAD,
};
use nalgebra::Translation3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::sync::Arc;

const OUR_URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/robots/panda.urdf");

fn robot() -> Robot {
    Robot::from_urdf(Path::new(OUR_URDF)).expect("our URDF parses")
}

fn random_q(robot: &Robot, rng: &mut ChaCha8Rng) -> [f64; DOF] {
    let mut q = [0.0; DOF];
    for (v, (lo, hi)) in q.iter_mut().zip(robot.joint_limits()) {
        *v = rng.random_range(*lo..*hi);
    }
    q
}

fn assert_solution(robot: &Robot, target: &Isometry3, q: &[f64; DOF]) {
    assert!(robot.within_limits(q), "{q:?} outside the limits");
    let (dp, dr) = pose_error(target, &robot.fk_flange(q));
    assert!(
        dp <= POSITION_TOLERANCE_M,
        "position error {:.3} mm",
        dp * 1e3
    );
    assert!(
        dr <= ROTATION_TOLERANCE_RAD,
        "rotation error {:.3} deg",
        dr.to_degrees()
    );
}

#[test]
fn ik_round_trips_random_reachable_poses() {
    let robot = robot();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let trials = 300;
    let mut solved = 0;
    for _ in 0..trials {
        let q = random_q(&robot, &mut rng);
        let target = robot.fk_flange(&q);
        if let Some(solution) = robot.ik_flange(&target, None) {
            assert_solution(&robot, &target, &solution);
            solved += 1;
        }
    }
    let rate = solved as f64 / trials as f64;
    println!("IK without a seed solved {solved}/{trials} random reachable poses");
    assert!(rate >= 0.95, "only {solved}/{trials} solved");
}

#[test]
fn ik_from_a_nearby_seed_stays_on_its_branch() {
    let robot = robot();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for _ in 0..50 {
        let q = random_q(&robot, &mut rng);
        let target = robot.fk_flange(&q);
        let mut seed = q;
        for v in seed.iter_mut() {
            *v += rng.random_range(-0.05..0.05);
        }
        let solution = robot
            .ik_flange(&target, Some(&seed))
            .expect("solved from a nearby seed");
        assert_solution(&robot, &target, &solution);
        let moved = solution
            .iter()
            .zip(&q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            moved < 0.5,
            "solution {moved:.2} rad from the pose's own joints"
        );
    }
}

#[test]
fn unreachable_poses_return_none() {
    let robot = robot();
    let far = Isometry3::translation(2.0, 0.0, 0.3);
    assert_eq!(robot.ik_flange(&far, None), None);
    // Inside the crude reach bound (0.986 m from the shoulder) but beyond the real arm's
    // 0.86 m: every seed must fail.
    assert!(robot.max_reach_m() > 0.95);
    let beyond = Isometry3::translation(0.95, 0.0, 0.333);
    assert_eq!(robot.ik_flange(&beyond, None), None);
    let nan = Isometry3::translation(f64::NAN, 0.0, 0.3);
    assert_eq!(robot.ik_flange(&nan, None), None);
}

fn top_down_at(x: f64, y: f64, z: f64) -> Isometry3 {
    // TCP z (approach) pointing down, closing axis along world y.
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

#[test]
fn top_down_grasp_in_front_of_the_robot_is_reachable_with_its_pregrasp() {
    let reach = Reachability::new(
        Arc::new(robot()),
        default_world_from_base(),
        franka_hand_flange_from_tcp(),
    );
    let grasp = top_down_at(0.0, 0.0, 0.05);
    let approach = reach.reach_approach(&grasp, 0.10).expect("reachable");
    for (q, pose) in [
        (approach.grasp, grasp),
        (
            approach.pregrasp,
            grasp * Isometry3::translation(0.0, 0.0, -0.10),
        ),
    ] {
        assert!(reach.robot.within_limits(&q));
        assert!(reach.clears_table(&q));
        let (dp, dr) = pose_error(&pose, &reach.world_from_tcp(&q));
        assert!(
            dp <= POSITION_TOLERANCE_M && dr <= ROTATION_TOLERANCE_RAD,
            "{dp} m {dr} rad"
        );
    }
    // The pre-grasp is 10 cm straight up from the grasp.
    let rise = reach.world_from_tcp(&approach.pregrasp).translation.vector
        - reach.world_from_tcp(&approach.grasp).translation.vector;
    assert!(
        (rise - Vector3::new(0.0, 0.0, 0.10)).norm() < 2e-3,
        "{rise:?}"
    );
    // The two postures are on one branch: a small joint motion.
    let moved = approach
        .grasp
        .iter()
        .zip(&approach.pregrasp)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(moved < 0.6, "{moved} rad");
    assert_eq!(
        reach.reach_with_pregrasp(&grasp, 0.10),
        Some(approach.grasp)
    );
    // The plain reach agrees it is reachable.
    assert!(reach.reach(&grasp, None).is_some());
}

#[test]
fn out_of_reach_and_through_the_table_are_rejected() {
    let reach = Reachability::new(
        Arc::new(robot()),
        default_world_from_base(),
        franka_hand_flange_from_tcp(),
    );
    // 2 m away from the base.
    assert_eq!(
        reach.reach_with_pregrasp(&top_down_at(1.6, 0.0, 0.05), 0.10),
        None
    );
    // A TCP 12 cm under the table puts the flange below it.
    assert_eq!(reach.reach(&top_down_at(0.0, 0.0, -0.12), None), None);
    // Without the table the same pose is fine for the arm's kinematics.
    let no_table = reach.clone().with_table(None);
    assert!(no_table
        .reach(&top_down_at(0.0, 0.0, -0.12), None)
        .is_some());
    // A table raised to 12 cm: a TCP at 0 puts the flange (0.1034 m up) inside it, a TCP at
    // 6 cm does not (the hand itself is the planner's check, not the arm's).
    let raised = reach.clone().with_table(Plane::new(Vector3::z(), 0.12));
    assert_eq!(raised.reach(&top_down_at(0.0, 0.0, 0.0), None), None);
    assert!(raised.reach(&top_down_at(0.0, 0.0, 0.06), None).is_some());
}

#[test]
fn the_tcp_comes_from_the_gripper_not_the_urdf() {
    let robot = Arc::new(robot());
    let franka = Reachability::new(
        robot.clone(),
        default_world_from_base(),
        franka_hand_flange_from_tcp(),
    );
    // A longer hand (TCP 0.15 m from the flange) must put the flange higher for the same grasp.
    let longer = Reachability::new(
        robot.clone(),
        default_world_from_base(),
        Isometry3::translation(0.0, 0.0, 0.15),
    );
    let grasp = top_down_at(0.05, 0.0, 0.1);
    let qa = franka.reach(&grasp, None).expect("franka hand reaches");
    let qb = longer.reach(&grasp, None).expect("longer hand reaches");
    let za = (franka.world_from_base * robot.fk_flange(&qa))
        .translation
        .z;
    let zb = (longer.world_from_base * robot.fk_flange(&qb))
        .translation
        .z;
    assert!(
        (za - (0.1 + 0.1034)).abs() < 1e-3 && (zb - 0.25).abs() < 1e-3,
        "{za} {zb}"
    );
    // And the Franka hand TCP equals the URDF's.
    let (dp, dr) = pose_error(&franka_hand_flange_from_tcp(), robot.urdf_flange_from_tcp());
    assert!(dp < 1e-12 && dr < 1e-9);
}

#[test]
fn table_check_uses_the_collision_shapes_not_just_the_joint_origins() {
    let reach = Reachability::new(
        Arc::new(robot()),
        default_world_from_base(),
        franka_hand_flange_from_tcp(),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut shape_only = 0;
    for _ in 0..3000 {
        let q = random_q(&reach.robot, &mut rng);
        let origins_above = reach
            .robot
            .joint_origins(&q)
            .iter()
            .all(|p| (reach.world_from_base * p).z >= 0.0);
        if !origins_above {
            assert!(
                !reach.clears_table(&q),
                "{q:?}: a joint origin is under the table"
            );
        } else if !reach.clears_table(&q) {
            // Then some shape must really reach below z = 0.
            let frames = reach.robot.chain_frames(&q);
            let lowest = reach
                .robot
                .collisions()
                .iter()
                .filter(|c| c.after_joint >= 1 && !c.beyond_flange)
                .map(|c| {
                    let pose = reach.world_from_base
                        * frames.base_from_joint[c.after_joint - 1]
                        * c.frame_from_shape;
                    c.shape.clearance_to_plane_m(&pose, &Plane::table_z0())
                })
                .fold(f64::INFINITY, f64::min);
            assert!(lowest < 0.0);
            shape_only += 1;
        }
    }
    assert!(
        shape_only > 0,
        "no posture had only a link's shape under the table"
    );
}

#[test]
fn a_moved_and_turned_base_still_reaches_the_same_world_pose() {
    // Base beside the table on the world's −y side, its x axis turned toward +y.
    let world_from_base = Isometry3::from_parts(
        Translation3::new(0.0, -0.45, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
    );
    let reach = Reachability::new(
        Arc::new(robot()),
        world_from_base,
        franka_hand_flange_from_tcp(),
    );
    let grasp = top_down_at(0.0, 0.0, 0.05);
    let q = reach
        .reach_with_pregrasp(&grasp, 0.10)
        .expect("reachable from the side");
    let (dp, dr) = pose_error(&grasp, &reach.world_from_tcp(&q));
    assert!(dp <= POSITION_TOLERANCE_M && dr <= ROTATION_TOLERANCE_RAD);
    // The object is straight ahead of the turned base, so joint 1 stays near 0.
    assert!(q[0].abs() < 0.6, "q1 = {}", q[0]);
}

/// A planner-like grasp candidate: TCP over the object area, approach within ~70° of
/// straight down, any rotation about it.
fn candidate(rng: &mut ChaCha8Rng) -> Isometry3 {
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let tilt_y = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), rng.random_range(-1.2..1.2));
    let tilt_x = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rng.random_range(-1.2..1.2));
    let spin = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-3.1..3.1));
    Isometry3::from_parts(
        Translation3::new(
            rng.random_range(-0.15..0.15),
            rng.random_range(-0.15..0.15),
            rng.random_range(0.02..0.25),
        ),
        tilt_x * tilt_y * down * spin,
    )
}

#[test]
fn fixed_seeds_find_nearly_every_approach_a_random_search_finds() {
    let reach = Reachability::new(
        Arc::new(robot()),
        default_world_from_base(),
        franka_hand_flange_from_tcp(),
    );
    let config = IkConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut ours, mut searched, mut ours_only) = (0, 0, 0);
    for _ in 0..120 {
        let grasp = candidate(&mut rng);
        let found = reach.reach_approach(&grasp, 0.10);
        if let Some(a) = found {
            let (dp, dr) = pose_error(&grasp, &reach.world_from_tcp(&a.grasp));
            assert!(dp <= POSITION_TOLERANCE_M && dr <= ROTATION_TOLERANCE_RAD);
        }
        // The comparison: 150 random seeds, each followed by the same local pre-grasp solve.
        let grasp_target = reach.base_from_flange(&grasp);
        let pregrasp_target =
            reach.base_from_flange(&(grasp * Isometry3::translation(0.0, 0.0, -0.10)));
        let by_search = (0..150).any(|_| {
            let seed = random_q(&reach.robot, &mut rng);
            reach
                .robot
                .ik_flange_from(&grasp_target, &seed, &config)
                .filter(|q| reach.clears_table(q))
                .and_then(|q| reach.robot.ik_flange_from(&pregrasp_target, &q, &config))
                .is_some_and(|p| reach.clears_table(&p))
        });
        ours += found.is_some() as usize;
        searched += by_search as usize;
        ours_only += (found.is_some() && !by_search) as usize;
    }
    println!("approaches found: fixed seeds {ours}/120, 150 random seeds {searched}/120 ({ours_only} only by ours)");
    assert!(
        searched > 80,
        "the candidates should be mostly reachable: {searched}/120"
    );
    assert!(
        ours as f64 >= 0.95 * searched as f64,
        "fixed seeds found {ours}, random search {searched}"
    );
}
