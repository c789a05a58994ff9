//! The planner with the real Panda: every returned grasp is executable (its joints map back
//! by FK to its pose within 1 mm and 0.5°, within limits), clear of the table and the object,
//! with both contacts inside the friction cone.

use keygrasp::geometry::{Plane, Vector3};
use keygrasp::grasp::analytic::{box_on_table, cylinder_on_table, sampled_surface};
use keygrasp::grasp::{plan, Gripper, HandGeometry, PlannerConfig};
use keygrasp::robot::{default_world_from_base, Reachability, Robot};
use std::path::Path;
use std::sync::Arc;

fn arm(gripper: &Gripper) -> Reachability {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/models/robots/panda.urdf");
    let robot = Robot::from_urdf(Path::new(urdf)).expect("shipped URDF loads");
    Reachability::new(
        Arc::new(robot),
        default_world_from_base(),
        gripper.flange_from_tcp().expect("valid TCP"),
    )
}

fn gripper(name: &str) -> Gripper {
    let path = format!("{}/models/grippers/{name}.json", env!("CARGO_MANIFEST_DIR"));
    Gripper::load(Path::new(&path)).expect("shipped gripper loads")
}

#[test]
fn returned_grasps_are_executable_and_clear() {
    let hand = gripper("panda_hand");
    let reach = arm(&hand);
    let table = Plane::table_z0();
    let geometry = HandGeometry::new(&hand);
    for (name, mesh, scores_up) in [
        ("box", box_on_table([0.05, 0.07, 0.11], [0.05, 0.03]), false),
        ("cylinder", cylinder_on_table(0.03, 0.14, 48), true),
    ] {
        let surface = sampled_surface(&mesh, 4000, 0.0012, 9);
        let scores: Vec<f64> = surface
            .points
            .iter()
            .map(|p| (p.z / 0.14).clamp(0.0, 1.0))
            .collect();
        let config = PlannerConfig {
            baseline: !scores_up,
            max_grasps: 20,
            ..PlannerConfig::default()
        };
        let out = plan(
            &surface,
            &mesh,
            Some(&scores),
            &table,
            &hand,
            &reach,
            &config,
        )
        .unwrap();
        assert!(
            out.grasps.len() >= 3,
            "{name}: {} grasps, dropped {:?}",
            out.grasps.len(),
            out.dropped
        );
        let parry = mesh.to_parry().unwrap();
        for g in &out.grasps {
            let fk = reach.world_from_tcp(&g.joints);
            let position_err_m =
                (fk.translation.vector - g.world_from_tcp.translation.vector).norm();
            let angle_err_rad = fk.rotation.angle_to(&g.world_from_tcp.rotation);
            assert!(
                position_err_m < 1e-3,
                "{name}: FK off by {position_err_m} m"
            );
            assert!(
                angle_err_rad < 0.5f64.to_radians(),
                "{name}: FK off by {angle_err_rad} rad"
            );
            for (q, (lo, hi)) in g.joints.iter().zip(reach.robot.joint_limits()) {
                assert!(
                    *q >= *lo && *q <= *hi,
                    "{name}: joint {q} outside [{lo}, {hi}]"
                );
            }
            assert!(geometry.table_clearance_m(&g.world_from_tcp, g.width_m, &table) >= 0.0);
            assert!(
                !geometry.hits_mesh(&g.world_from_tcp, g.width_m, &parry),
                "{name}: penetrates"
            );
            let y = g.world_from_tcp.rotation * Vector3::y();
            for (c, push) in g.contacts.iter().zip([-y, y]) {
                let off_rad = std::f64::consts::PI - push.dot(&c.normal).clamp(-1.0, 1.0).acos();
                assert!(
                    off_rad < 0.27,
                    "{name}: contact {off_rad} rad off the normal"
                );
            }
        }
        // Ranked best first.
        assert!(out
            .grasps
            .windows(2)
            .all(|w| w[0].score.total >= w[1].score.total - 1e-12));
    }
}

#[test]
fn wider_gripper_file_changes_what_is_graspable() {
    // An 82 mm square column: too wide for the Panda hand (80 mm), fine for the 85 mm hand.
    let mesh = box_on_table([0.082, 0.082, 0.12], [0.0, 0.0]);
    let surface = sampled_surface(&mesh, 3000, 0.001, 2);
    let table = Plane::table_z0();
    let config = PlannerConfig {
        baseline: true,
        ..PlannerConfig::default()
    };
    let panda = gripper("panda_hand");
    let out = plan(&surface, &mesh, None, &table, &panda, &arm(&panda), &config).unwrap();
    assert!(out.grasps.is_empty());
    assert!(out.dropped["too_wide"] > 0, "{:?}", out.dropped);
    let wide = gripper("wide_2f85");
    let out = plan(&surface, &mesh, None, &table, &wide, &arm(&wide), &config).unwrap();
    assert!(!out.grasps.is_empty(), "{:?}", out.dropped);
    let g = &out.grasps[0];
    assert!(((g.contacts[0].point - g.contacts[1].point).norm() - 0.082).abs() < 0.003);
}

#[test]
fn bad_gripper_file_is_rejected_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.json");
    let text = std::fs::read_to_string(format!(
        "{}/models/grippers/panda_hand.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
    .replace("\"opening_min_m\": 0.0", "\"opening_min_m\": -0.01");
    std::fs::write(&path, text).unwrap();
    let err = Gripper::load(&path).unwrap_err().to_string();
    assert!(err.contains("negative opening"), "{err}");
}
