//! Planner behaviour on analytic objects, with a stand-in arm (the real Panda's
//! reachability is exercised in `tests/planner_*.rs`).

use super::analytic::{box_on_table, cylinder_on_table, sampled_surface};
use super::hand::HandGeometry;
use super::*;
use crate::geometry::{Plane, Surface, TriMesh};

/// A stand-in arm: reaches any pose within 0.85 m of its base whose approach points
/// downward (the hand above the object), returning all-zero joints.
struct TableTopArm;

impl ArmReach for TableTopArm {
    fn world_from_base(&self) -> Isometry3 {
        Isometry3::translation(-0.45, 0.0, 0.0)
    }
    fn reach_with_pregrasp(&self, world_from_tcp: &Isometry3, _retreat_m: f64) -> Option<[f64; 7]> {
        let approach = world_from_tcp.rotation * Vector3::z();
        let far =
            (world_from_tcp.translation.vector - self.world_from_base().translation.vector).norm();
        (approach.z < -0.2 && far < 0.85).then_some([0.0; 7])
    }
}

fn panda() -> Gripper {
    Gripper::from_json(include_str!("../../models/grippers/panda_hand.json")).unwrap()
}

fn wide() -> Gripper {
    Gripper::from_json(include_str!("../../models/grippers/wide_2f85.json")).unwrap()
}

fn baseline() -> PlannerConfig {
    PlannerConfig {
        baseline: true,
        ..PlannerConfig::default()
    }
}

/// Plans on the table plane z = 0 with the stand-in arm; the input must be valid.
fn plan_on_table(
    surface: &Surface,
    mesh: &TriMesh,
    scores: Option<&[f64]>,
    gripper: &Gripper,
    config: &PlannerConfig,
) -> PlanOutput {
    plan(
        surface,
        mesh,
        scores,
        &Plane::table_z0(),
        gripper,
        &TableTopArm,
        config,
    )
    .unwrap()
}

fn check_grasps(out: &PlanOutput, mesh: &TriMesh, gripper: &Gripper, config: &PlannerConfig) {
    let hand = HandGeometry::new(gripper);
    let parry = mesh.to_parry().unwrap();
    let table = Plane::table_z0();
    for g in &out.grasps {
        assert!(g.width_m <= gripper.opening_max_m + 1e-12);
        assert!(
            hand.table_clearance_m(&g.world_from_tcp, g.width_m, &table)
                >= config.table_clearance_m
        );
        assert!(
            !hand.hits_mesh(&g.world_from_tcp, g.width_m, &parry),
            "grasp penetrates the object"
        );
        let y = g.world_from_tcp.rotation * Vector3::y();
        for (c, push) in g.contacts.iter().zip([-y, y]) {
            let off = std::f64::consts::PI - push.dot(&c.normal).clamp(-1.0, 1.0).acos();
            assert!(
                off.abs() < config.cone_rad(gripper) / 2.0,
                "contact {off} rad outside the cone"
            );
        }
        assert!(g.score.total > 0.0 && g.score.total <= 1.0 + 1e-12);
    }
}

#[test]
fn box_grasps_are_opposite_faces_and_clear_everything() {
    // 40 mm (x) × 60 mm (y) × 100 mm box: a pinch across x is 40 mm, across y 60 mm.
    let mesh = box_on_table([0.04, 0.06, 0.1], [0.0, 0.0]);
    let surface = sampled_surface(&mesh, 3000, 0.001, 1);
    let config = baseline();
    let out = plan_on_table(&surface, &mesh, None, &panda(), &config);
    assert!(!out.grasps.is_empty(), "dropped: {:?}", out.dropped);
    check_grasps(&out, &mesh, &panda(), &config);
    for g in &out.grasps {
        let d = (g.contacts[0].point - g.contacts[1].point).norm();
        let across_x = (d - 0.04).abs() < 0.004;
        let across_y = (d - 0.06).abs() < 0.004;
        assert!(
            across_x || across_y,
            "contact width {d} m is neither face pair"
        );
        // Opening before closing: contact width + 2 × 5 mm clearance.
        assert!(
            (g.width_m - (d + 0.01)).abs() < 0.004,
            "width {} for contacts {d}",
            g.width_m
        );
        // The palm stays 45 mm above the contacts, so they lie in the top 45 mm + clearance.
        assert!(g.world_from_tcp.translation.vector.z > 0.1 - 0.045 - 0.01);
    }
    // Bottom-face and top-face samples close vertically: 100 mm, too wide for the hand.
    assert!(out.dropped.values().sum::<usize>() > 0);
    let total: usize = out.dropped.values().sum::<usize>() + out.grasps.len();
    assert!(total <= 135 + 1);
    // Sampling, candidates and optimisation are timed.
    assert!(out.timings_ms.contains_key("candidates"));
}

#[test]
fn wide_gripper_file_grasps_what_the_panda_hand_cannot() {
    // 82 mm square column: wider than the Panda hand's 80 mm, within the 85 mm hand.
    let mesh = box_on_table([0.082, 0.082, 0.12], [0.0, 0.0]);
    let surface = sampled_surface(&mesh, 3000, 0.001, 2);
    let config = baseline();
    let with_panda = plan_on_table(&surface, &mesh, None, &panda(), &config);
    assert!(
        with_panda.grasps.is_empty(),
        "{:?}",
        with_panda.grasps.first()
    );
    assert!(with_panda.dropped.get("too_wide").copied().unwrap_or(0) > 0);
    let with_wide = plan_on_table(&surface, &mesh, None, &wide(), &config);
    assert!(
        !with_wide.grasps.is_empty(),
        "dropped: {:?}",
        with_wide.dropped
    );
    check_grasps(&with_wide, &mesh, &wide(), &config);
    let g = &with_wide.grasps[0];
    let d = (g.contacts[0].point - g.contacts[1].point).norm();
    assert!((d - 0.082).abs() < 0.003, "{d}");
    assert!(
        (g.width_m - 0.085).abs() < 1e-9,
        "opening capped at 85 mm: {}",
        g.width_m
    );
}

#[test]
fn task_scores_steer_the_contacts_and_the_baseline_ignores_them() {
    // A cylinder of radius 25 mm, 160 mm tall; the task wants the top 50 mm.
    let mesh = cylinder_on_table(0.025, 0.16, 48);
    let surface = sampled_surface(&mesh, 4000, 0.001, 3);
    let scores: Vec<f64> = surface
        .points
        .iter()
        .map(|p| if p.z > 0.11 { 1.0 } else { 0.02 })
        .collect();
    let guided = plan_on_table(
        &surface,
        &mesh,
        Some(&scores),
        &panda(),
        &PlannerConfig::default(),
    );
    let best = &guided.grasps[0];
    assert!(
        best.contacts.iter().all(|c| c.point.z > 0.11),
        "{:?}",
        best.contacts
    );
    assert!((best.score.p3 - 1.0).abs() < 1e-12);
    check_grasps(&guided, &mesh, &panda(), &PlannerConfig::default());
    let base = plan_on_table(&surface, &mesh, Some(&scores), &panda(), &baseline());
    // The baseline scores on P1 and P2 only: renormalised weights, P3 reported but unweighted.
    let b = &base.grasps[0].score;
    let [w1, w2, _] = DEFAULT_WEIGHTS;
    assert!((b.total - (w1 * b.p1 + w2 * b.p2) / (w1 + w2)).abs() < 1e-9);
}

#[test]
fn planning_is_deterministic_for_a_seed() {
    let mesh = box_on_table([0.05, 0.05, 0.08], [0.02, -0.01]);
    let surface = sampled_surface(&mesh, 2000, 0.0015, 4);
    let config = PlannerConfig {
        seed: 11,
        ..baseline()
    };
    let a = plan_on_table(&surface, &mesh, None, &panda(), &config);
    let b = plan_on_table(&surface, &mesh, None, &panda(), &config);
    assert_eq!(a.grasps, b.grasps);
    assert_eq!(a.dropped, b.dropped);
}

#[test]
fn bad_input_is_an_error_that_says_so() {
    let mesh = box_on_table([0.04, 0.04, 0.08], [0.0, 0.0]);
    let surface = sampled_surface(&mesh, 500, 0.001, 5);
    let table = Plane::table_z0();
    let run = |s: &Surface, scores: Option<&[f64]>, c: &PlannerConfig| {
        plan(s, &mesh, scores, &table, &panda(), &TableTopArm, c)
            .unwrap_err()
            .to_string()
    };
    assert!(run(&Surface::default(), None, &baseline()).contains("empty"));
    assert!(run(&surface, None, &PlannerConfig::default()).contains("needs task scores"));
    assert!(run(&surface, Some(&[0.5; 3]), &PlannerConfig::default()).contains("3 scores for 500"));
    let zeros = vec![0.0; surface.len()];
    assert!(run(&surface, Some(&zeros), &PlannerConfig::default())
        .contains("scores every surface point 0"));
    let bad_weights = PlannerConfig {
        weights: [0.5, 0.5, 0.5],
        ..PlannerConfig::default()
    };
    assert!(run(&surface, None, &bad_weights).contains("sum to 1"));
}

#[test]
fn a_built_scene_plans_as_a_fresh_one_and_rejects_another_surface() {
    let mesh = cylinder_on_table(0.03, 0.09, 64);
    let surface = sampled_surface(&mesh, 3000, 0.001, 2);
    let table = Plane::table_z0();
    let config = baseline();
    let scene = PlanningScene::new(&surface, &mesh, &table).unwrap();
    let fresh = plan_on_table(&surface, &mesh, None, &panda(), &config);
    // Twice on one scene: a cached scene carries no state from one plan to the next.
    for _ in 0..2 {
        let reused =
            plan_in_scene(&scene, &surface, None, &panda(), &TableTopArm, &config).unwrap();
        assert!(!reused.grasps.is_empty());
        assert_eq!(reused.grasps, fresh.grasps);
        assert_eq!(reused.dropped, fresh.dropped);
    }
    let other = sampled_surface(&mesh, 1000, 0.001, 3);
    let err = plan_in_scene(&scene, &other, None, &panda(), &TableTopArm, &config).unwrap_err();
    assert!(
        err.to_string()
            .contains("indexes 3000 surface points, the surface has 1000"),
        "{err}"
    );
}
