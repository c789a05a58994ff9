//! Planning alone (sec. III-D): surface, mesh and task scores given; 45 samples × 3
//! rotations = 135 candidates closed, collision-checked, scored and IK-checked, then 3
//! rounds of local optimisation. Goal: median ≤ 20 ms on the 2-core dev machine.

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::geometry::Plane;
use keygrasp::grasp::analytic::{cylinder_on_table, sampled_surface};
use keygrasp::grasp::{plan, Gripper, PlannerConfig};
use keygrasp::robot::{default_world_from_base, Reachability, Robot};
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
    c.bench_function("plan_135_candidates_plus_optimisation", |b| {
        b.iter(|| {
            plan(
                &surface,
                &mesh,
                Some(&scores),
                &table,
                &gripper,
                &reach,
                &config,
            )
            .map(|out| out.grasps.len())
            .unwrap_or(0)
        })
    });
}

criterion_group!(benches, bench_plan);
criterion_main!(benches);
