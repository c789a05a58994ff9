//! P4 (the pads hold the estimated weight), honest refusals, and thin objects lying flat, on
//! analytic objects with a stand-in arm.

use keygrasp::geometry::{Isometry3, Plane, Point3, Surface, TriMesh, Vector3};
use keygrasp::grasp::analytic::{box_on_table, sampled_surface};
use keygrasp::grasp::{
    p4_hold, plan_in_scene, ArmReach, DensitySource, Gripper, PadGrip, PlanOutput, PlanOutputJson,
    PlannerConfig, PlanningScene, RefusalReason,
};

/// Reaches any pose within 0.85 m of its base whose approach points downward.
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
    Gripper::from_json(include_str!("../models/grippers/panda_hand.json")).unwrap()
}

/// A hammer lying on the table along x: a 250 × 24 × 20 mm wooden handle from x = −0.15 m,
/// and a 30 × 100 × 25 mm steel head across its +x end.
fn hammer() -> TriMesh {
    let mut mesh = box_on_table([0.25, 0.024, 0.02], [-0.025, 0.0]);
    mesh.append(&box_on_table([0.03, 0.1, 0.025], [0.115, 0.0]));
    mesh
}

fn hammer_density(p: &Point3) -> f64 {
    if p.x > 0.1 {
        7850.0
    } else {
        700.0
    }
}

fn indexed(mesh: &TriMesh, points: usize) -> (Surface, PlanningScene) {
    let surface = sampled_surface(mesh, points, 0.0005, 1);
    let scene = PlanningScene::new(&surface, mesh, &Plane::table_z0()).unwrap();
    (surface, scene)
}

#[test]
fn p4_ranks_a_hammer_grasp_near_its_centre_of_mass_above_one_at_the_handle_end() {
    let (_, mut scene) = indexed(&hammer(), 4000);
    scene.set_densities(hammer_density);
    let mass = *scene.mass().unwrap();
    assert_eq!(mass.source, DensitySource::ClassParts);
    // Handle 0.084 kg (120 cm³ of wood), head 0.589 kg (75 cm³ of steel), within the grid's 5 %.
    assert!((mass.mass_kg - 0.673).abs() < 0.035, "{} kg", mass.mass_kg);
    // The centre of mass: (0.084·(−0.025) + 0.589·0.115) / 0.673 = 0.0975 m.
    assert!(
        (mass.centre_of_mass.x - 0.0975).abs() < 0.004,
        "{}",
        mass.centre_of_mass
    );
    let gripper = panda();
    let grip = PadGrip {
        force_n: gripper.max_force_n,
        friction_coefficient: gripper.pad.friction_coefficient,
        torsion_radius_m: gripper.pad.torsion_radius_m,
    };
    let across_handle = |x: f64| {
        let a = Point3::new(x, 0.012, 0.01);
        let b = Point3::new(x, -0.012, 0.01);
        p4_hold(&a, &b, &mass, &-Vector3::z(), 1.5 * 9.81, &grip)
    };
    // The pad's edge 1 mm short of the head.
    let near_centre = across_handle(0.088);
    let handle_end = across_handle(-0.13);
    assert!(
        near_centre > 0.3,
        "near the centre of mass P4 = {near_centre}"
    );
    assert_eq!(
        handle_end, 0.0,
        "at the handle end the head turns in the hand"
    );
    // Uniform density moves the centre of mass towards the handle: the mass matters.
    let (_, uniform) = indexed(&hammer(), 4000);
    assert_eq!(uniform.mass().unwrap().source, DensitySource::Uniform);
    assert!(uniform.mass().unwrap().centre_of_mass.x < mass.centre_of_mass.x - 0.05);
}

fn plan_on(
    surface: &Surface,
    scene: &PlanningScene,
    scores: Option<&[f64]>,
    config: &PlannerConfig,
) -> PlanOutput {
    plan_in_scene(scene, surface, scores, &panda(), &TableTopArm, config).unwrap()
}

#[test]
fn planned_hammer_grasps_hold_and_the_handle_end_alone_is_refused_naming_p4() {
    let mesh = hammer();
    let (surface, mut scene) = indexed(&mesh, 4000);
    scene.set_densities(hammer_density);
    // The paper's baseline reports P4 but ignores it: some of its grasps cannot hold the
    // head. The baseline with P4 returns only grasps whose pads hold it, or says why not.
    let paper = PlannerConfig {
        baseline: true,
        ..PlannerConfig::default()
    };
    let out = plan_on(&surface, &scene, None, &paper);
    assert!(!out.dropped.contains_key("p4_cannot_hold"));
    assert!(
        out.grasps.iter().any(|g| g.score.p4 == 0.0),
        "{:?}",
        out.grasps.iter().map(|g| g.score.p4).collect::<Vec<_>>()
    );
    let with_p4 = PlannerConfig {
        baseline_with_p4: true,
        ..paper.clone()
    };
    let out = plan_on(&surface, &scene, None, &with_p4);
    assert!(out.grasps.iter().all(|g| g.score.p4 > 0.0));
    assert!(out.dropped["p4_cannot_hold"] > 0);
    // A task region only at the handle's far end (x < −0.11 m): the pads cannot hold the
    // head from there, and the plan says so instead of returning a grasp that slips.
    let scores: Vec<f64> = surface
        .points
        .iter()
        .map(|p| if p.x < -0.11 { 1.0 } else { 0.0 })
        .collect();
    let out = plan_on(&surface, &scene, Some(&scores), &PlannerConfig::default());
    assert!(
        out.grasps.is_empty(),
        "{:?}",
        out.grasps.first().map(|g| g.score)
    );
    let refusal = out.refusal.expect("a refusal");
    assert_eq!(
        refusal.reason,
        RefusalReason::P4CannotHold,
        "{}",
        refusal.message
    );
    assert!(out.dropped["p4_cannot_hold"] > 0);
    assert!(refusal.message.contains("P4"), "{}", refusal.message);
}

#[test]
fn a_task_plan_below_the_p3_floor_is_a_refusal_with_the_best_grasp_apart() {
    let mesh = box_on_table([0.05, 0.05, 0.08], [0.1, 0.0]);
    let (surface, scene) = indexed(&mesh, 3000);
    let scores = vec![0.1; surface.len()];
    let out = plan_on(&surface, &scene, Some(&scores), &PlannerConfig::default());
    assert!(out.grasps.is_empty());
    let refusal = out.refusal.clone().expect("a refusal");
    assert_eq!(refusal.reason, RefusalReason::P3BelowFloor);
    assert!(refusal.message.contains("0.100"), "{}", refusal.message);
    let apart = out
        .not_task_suitable
        .as_ref()
        .expect("the best grasp apart");
    assert!((apart.score.p3 - 0.1).abs() < 1e-9);
    assert!(out.dropped["p3_below_floor"] > 0);
    let json = serde_json::to_value(PlanOutputJson::from(&out)).unwrap();
    assert_eq!(json["found"], false);
    assert_eq!(json["refusal"]["reason"], "p3_below_floor");
    assert!(json["not_task_suitable"]["score"]["p4"].as_f64().unwrap() > 0.0);
    // A floor of 0.05 lets the same grasps through as task grasps.
    let lenient = PlannerConfig {
        p3_floor: 0.05,
        ..PlannerConfig::default()
    };
    let out = plan_on(&surface, &scene, Some(&scores), &lenient);
    assert!(!out.grasps.is_empty() && out.refusal.is_none());
    assert!(out.not_task_suitable.is_none());
}

#[test]
fn a_flat_knife_like_bar_on_the_table_gets_a_pinch_near_the_table() {
    // 200 × 18 × 4 mm: lower than the pad's corner rays reach at the deepest hand pose.
    let mesh = box_on_table([0.2, 0.018, 0.004], [0.1, 0.0]);
    let (surface, scene) = indexed(&mesh, 3000);
    let config = PlannerConfig {
        baseline: true,
        ..PlannerConfig::default()
    };
    let out = plan_on(&surface, &scene, None, &config);
    let best = out
        .grasps
        .first()
        .unwrap_or_else(|| panic!("no grasp: {:?}", out.dropped));
    // Across the 18 mm width, with both contacts on the bar's sides below its 4 mm top.
    let across_m = (best.contacts[0].point - best.contacts[1].point).norm();
    assert!((across_m - 0.018).abs() < 0.001, "{across_m} m");
    for c in &best.contacts {
        assert!(c.point.z > 0.0 && c.point.z < 0.004, "{}", c.point);
        assert!(c.normal.z.abs() < 0.2, "{}", c.normal);
    }
    // The fingertips reach within a few millimetres of the table.
    let tip_z_m = (best.world_from_tcp * Point3::new(0.0, 0.0, panda().fingertip_z_m())).z;
    assert!(tip_z_m > 0.0 && tip_z_m < 0.004, "fingertip {tip_z_m} m");
}
