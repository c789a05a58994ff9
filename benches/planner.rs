//! Planning alone (sec. III-D): surface, mesh and task scores given; 45 samples × 3
//! rotations = 135 candidates closed, collision-checked, scored and IK-checked, then 3
//! rounds of local optimisation. Goal: median ≤ 20 ms on the 2-core dev machine.

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::geometry::{Isometry3, Plane, Vector3};
use keygrasp::grasp::analytic::{cylinder_on_table, sampled_surface};
use keygrasp::grasp::{plan, ArmReach, Gripper, PlannerConfig};

/// Stand-in arm used until the benchmark is pointed at `robot::Reachability`.
struct TableTopArm;

impl ArmReach for TableTopArm {
    fn world_from_base(&self) -> Isometry3 {
        Isometry3::translation(-0.45, 0.0, 0.0)
    }
    fn reach_with_pregrasp(&self, world_from_tcp: &Isometry3, _retreat_m: f64) -> Option<[f64; 7]> {
        let approach = world_from_tcp.rotation * Vector3::z();
        (approach.z < -0.2).then_some([0.0; 7])
    }
}

fn bench_plan(c: &mut Criterion) {
    let gripper_path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/grippers/panda_hand.json"
    );
    let gripper = match Gripper::load(std::path::Path::new(gripper_path)) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("skipping planner bench: {e}");
            return;
        }
    };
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
    c.bench_function("plan_135_candidates_plus_optimisation", |b| {
        b.iter(|| {
            plan(
                &surface,
                &mesh,
                Some(&scores),
                &table,
                &gripper,
                &TableTopArm,
                &config,
            )
            .map(|out| out.grasps.len())
            .unwrap_or(0)
        })
    });
}

criterion_group!(benches, bench_plan);
criterion_main!(benches);
