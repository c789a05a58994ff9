//! Task-specific grasps on unseen instances (sim instances 1–3) with the shipped task models:
//! the chosen grasp's contacts are judged by the ground-truth part label of the nearest true
//! triangle. Surfaces are sampled on the true meshes with the true keypoints, as the task
//! model tests do; `tests/planner_fused.rs` plans on fused reconstructions.

mod panda_common;

use keygrasp::geometry::{Isometry3, Plane, Point3, Vector3};
use keygrasp::grasp::analytic::sampled_surface;
use keygrasp::grasp::{plan, PlannerConfig};
use keygrasp::sim::{make_instance, task_region};
use keygrasp::store::ModelStore;
use keygrasp::task_model::ModelRegistry;
use parry3d_f64::shape::CompositeShapeRef;
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Part labels of the best grasp's two contacts for (class, task) on `instance`, task-guided
/// or baseline.
fn best_contact_parts(class: &str, task: &str, instance: u32, baseline: bool) -> Vec<String> {
    let (hand, reach) = panda_common::panda();
    let store = ModelStore::open(Path::new(&format!("{ROOT}/models"))).unwrap();
    let registry = ModelRegistry::load(&store).unwrap();
    let model = registry.resolve(class, task).unwrap();
    // Turned so the handle (if any) is not pointing straight at the robot.
    let yaw = Isometry3::rotation(Vector3::z() * (0.4 + 0.3 * instance as f64));
    let object = make_instance(class, instance).unwrap().placed(&yaw, 1.0);
    let surface = sampled_surface(&object.mesh, 6000, 0.001, instance as u64);
    let scores = model.score(&surface.points, &object.keypoints).unwrap();
    let config = PlannerConfig {
        baseline,
        ..PlannerConfig::default()
    };
    let out = plan(
        &surface,
        &object.mesh,
        Some(&scores),
        &Plane::table_z0(),
        &hand,
        &reach,
        &config,
    )
    .unwrap();
    let Some(best) = out.grasps.first() else {
        return vec![format!("no grasp (dropped {:?})", out.dropped)];
    };
    let parry = object.mesh.to_parry().unwrap();
    best.contacts
        .iter()
        .map(|c: &keygrasp::grasp::Contact| {
            let p: Point3 = c.point;
            let (tri, _) = CompositeShapeRef(&parry).project_local_point_and_get_feature(&p);
            object.part_name(tri as usize).to_string()
        })
        .collect()
}

/// Asserts both contacts of the best grasp lie on the parts the ground-truth task region
/// (`sim::task_region`) wants grasped, on every unseen instance.
fn assert_lands_in_region(class: &str, task: &str) {
    let region = task_region(class, task).unwrap();
    let wanted: Vec<&str> = region.grasp_parts.iter().map(String::as_str).collect();
    for instance in 1..=3 {
        let parts = best_contact_parts(class, task, instance, false);
        println!("{class}/{task} instance {instance}: {parts:?}");
        assert!(
            parts.iter().all(|p| wanted.contains(&p.as_str())),
            "{class}/{task} instance {instance}: contacts on {parts:?}, wanted {wanted:?}"
        );
    }
}

#[test]
fn cup_pour_grasps_the_handle_and_handover_the_body() {
    // pour: handle; handover: body, rim or inside (the handle left to the receiver).
    assert_lands_in_region("cup", "pour");
    assert_lands_in_region("cup", "handover");
}

#[test]
fn screwdriver_tool_use_grasps_the_handle_and_handover_the_shaft_end() {
    // tool_use: handle; handover: shaft.
    assert_lands_in_region("screwdriver", "tool_use");
    assert_lands_in_region("screwdriver", "handover");
}

#[test]
fn baseline_does_not_follow_the_task() {
    // Task-guided planning lands on the handle for pouring on every instance (above); the
    // baseline, blind to the task, lands there on fewer instances.
    let on_handle = (1..=3)
        .filter(|&i| {
            best_contact_parts("cup", "pour", i, true)
                .iter()
                .all(|p| p == "handle")
        })
        .count();
    println!("baseline on the cup's handle: {on_handle}/3");
    assert!(on_handle < 3);
    let on_handle = (1..=3)
        .filter(|&i| {
            best_contact_parts("screwdriver", "handover", i, true)
                .iter()
                .all(|p| p == "shaft" || p == "tip")
        })
        .count();
    println!("baseline on the screwdriver's shaft/tip: {on_handle}/3");
    assert!(on_handle < 3);
}
