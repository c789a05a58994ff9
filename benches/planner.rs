//! Planning alone (sec. III-D): surface, mesh and task scores given; 45 samples × 3
//! rotations = 135 candidates closed, collision-checked, scored and IK-checked, then 3
//! rounds of local optimisation. Goal: median ≤ 20 ms on the 2-core dev machine. Two
//! workloads side by side: an analytic mug-sized cylinder, and a cup fused from four noisy
//! 640×360 views and scored by the shipped cup/handover model (what a session plans on).
//! The fused cup is timed twice: with the surface indexed in every call (`plan`, a first
//! plan), and on a `PlanningScene` indexed once (`plan_in_scene`, what a session's later
//! plans and the evaluation's other models pay). The volume columns of P4's mass estimate,
//! part of the indexing, are timed on their own. The indexed fused cup is timed both ways
//! the planner closes: on the table walls (a scene without a space map) and against the
//! fused grid's unknown space (`PlanningScene::set_space`, what a session plans on).

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::eval::protocol::eval_render_config;
use keygrasp::fusion::{reconstruct, ExtractConfig, FusionConfig, SpaceMap};
use keygrasp::geometry::{Plane, Surface, TriMesh};
use keygrasp::grasp::analytic::{cylinder_on_table, sampled_surface};
use keygrasp::grasp::{
    plan, plan_in_scene, volume_samples, ClosingMesh, Gripper, PlannerConfig, PlanningScene,
};
use keygrasp::robot::{default_world_from_base, Reachability, Robot};
use keygrasp::sim::{render_scene, SceneSpec};
use keygrasp::store::ModelStore;
use keygrasp::task_model::ModelRegistry;
use std::path::Path;
use std::sync::Arc;

fn bench_plan(c: &mut Criterion) {
    let gripper_path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/grippers/panda_hand.json"
    );
    let urdf_path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/robots/panda.urdf");
    let (gripper, robot) = match (
        Gripper::load(Path::new(gripper_path)),
        Robot::from_urdf(Path::new(urdf_path)),
    ) {
        (Ok(g), Ok(r)) => (g, r),
        (Err(e), _) => return eprintln!("skipping planner bench: {e}"),
        (_, Err(e)) => return eprintln!("skipping planner bench: {e}"),
    };
    let Ok(flange_from_tcp) = gripper.flange_from_tcp() else {
        return eprintln!("skipping planner bench: bad TCP");
    };
    let reach = Reachability::new(Arc::new(robot), default_world_from_base(), flange_from_tcp);
    // A mug-sized cylinder (r = 35 mm, 100 mm tall) at the marching-cubes density of a
    // 2 mm grid (~9000 points); the task favours the upper half.
    let mesh = cylinder_on_table(0.035, 0.10, 96);
    let surface = sampled_surface(&mesh, 9000, 0.001, 1);
    let scores: Vec<f64> = surface
        .points
        .iter()
        .map(|p| (p.z / 0.1).clamp(0.0, 1.0))
        .collect();
    let table = Plane::table_z0();
    let config = PlannerConfig::default();
    if let Ok(out) = plan(
        &surface,
        &mesh,
        Some(&scores),
        &table,
        &gripper,
        &reach,
        &config,
    ) {
        eprintln!(
            "{} grasps, dropped {:?}, best {:?}",
            out.grasps.len(),
            out.dropped,
            out.grasps.first().map(|g| g.score)
        );
    }
    let run = |surface: &Surface, mesh: &TriMesh, scores: &[f64]| {
        plan(
            surface,
            mesh,
            Some(scores),
            &table,
            &gripper,
            &reach,
            &config,
        )
        .map(|out| out.grasps.len())
        .unwrap_or(0)
    };
    if let Some((surface, mesh, scores, space)) = fused_cup() {
        c.bench_function("plan_fused_cup_handover", |b| {
            b.iter(|| run(&surface, &mesh, &scores))
        });
        // P4's share of the indexing: the completed shape's volume columns.
        if let Ok(closing) = ClosingMesh::new(&mesh, &table) {
            c.bench_function("volume_samples_fused_cup", |b| {
                b.iter(|| volume_samples(&closing, &table).len())
            });
        }
        // What a session's second plan costs: the scene is cached with its perception.
        if let Ok(scene) = PlanningScene::new(&surface, &mesh, &table) {
            let planned = plan_in_scene(&scene, &surface, Some(&scores), &gripper, &reach, &config);
            if let Ok(out) = &planned {
                eprintln!(
                    "fused cup: {} grasps, dropped {:?}, stages {:?}",
                    out.grasps.len(),
                    out.dropped,
                    out.timings_ms
                );
            }
            c.bench_function("plan_in_scene_fused_cup_handover", |b| {
                b.iter(|| {
                    plan_in_scene(&scene, &surface, Some(&scores), &gripper, &reach, &config)
                        .map(|out| out.grasps.len())
                        .unwrap_or(0)
                })
            });
        }
        // The same against the fused grid's unknown space instead of the table walls.
        let config = PlannerConfig {
            close_against_unknown: true,
            ..config.clone()
        };
        if let Ok(mut scene) = PlanningScene::new(&surface, &mesh, &table) {
            if scene.set_space(&surface, space, None).is_ok() {
                let planned =
                    plan_in_scene(&scene, &surface, Some(&scores), &gripper, &reach, &config);
                if let Ok(out) = &planned {
                    eprintln!(
                        "fused cup, unknown space: {} grasps, dropped {:?}, stages {:?}",
                        out.grasps.len(),
                        out.dropped,
                        out.timings_ms
                    );
                }
                c.bench_function("plan_in_scene_fused_cup_handover_unknown_space", |b| {
                    b.iter(|| {
                        plan_in_scene(&scene, &surface, Some(&scores), &gripper, &reach, &config)
                            .map(|out| out.grasps.len())
                            .unwrap_or(0)
                    })
                });
            }
        }
    }
    c.bench_function("plan_135_candidates_plus_optimisation", |b| {
        b.iter(|| run(&surface, &mesh, &scores))
    });
}

/// Surface, mesh, cup/handover scores and space map of cup instance 1 fused from the
/// evaluation's views.
fn fused_cup() -> Option<(Surface, TriMesh, Vec<f64>, SpaceMap)> {
    let spec = SceneSpec {
        class: "cup".into(),
        instance: 1,
        seed: 3,
        yaw_rad: 0.7,
        scale: 1.0,
    };
    let scene = render_scene(&spec, &eval_render_config()).ok()?;
    let extraction = reconstruct(
        &scene.capture.frames,
        &FusionConfig::default(),
        &ExtractConfig::default(),
    )
    .ok()?;
    let store = ModelStore::open(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/models"))).ok()?;
    let registry = ModelRegistry::load(&store).ok()?;
    let model = registry.resolve("cup", "handover").ok()?;
    let scores = model
        .score(&extraction.surface.points, &scene.object.keypoints)
        .ok()?;
    Some((
        extraction.surface,
        extraction.mesh,
        scores,
        extraction.space,
    ))
}

criterion_group!(benches, bench_plan);
criterion_main!(benches);
