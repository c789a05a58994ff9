//! Cost of the physics judge: decomposing a sim object into convex pieces (once per scene)
//! and one simulated grasp trial (close at 70 N, lift 10 cm, hold 10 s) on a mug held across
//! its body and on a steel block. `cargo bench --bench physics`.

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::eval::physics::{PhysicsConfig, PhysicsJudge, RigidObject};
use keygrasp::eval::Judge;
use keygrasp::geometry::{Isometry3, Plane, Point3, UnitQuaternion, Vector3};
use keygrasp::grasp::Gripper;
use keygrasp::sim::make_instance;
use nalgebra::{Matrix3, Rotation3, Translation3};
use std::hint::black_box;
use std::path::Path;

fn gripper() -> Gripper {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/grippers/panda_hand.json"
    );
    Gripper::load(Path::new(path)).expect("shipped gripper loads")
}

/// TCP pose from its closing axis y and approach z (world), origin at `at`.
fn tcp(at: Point3, y: Vector3, z: Vector3) -> Isometry3 {
    let (y, z) = (y.normalize(), z.normalize());
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[y.cross(&z), y, z]));
    Isometry3::from_parts(
        Translation3::from(at.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

fn bench_physics(c: &mut Criterion) {
    let gripper = gripper();
    let table = Plane::table_z0();
    let cup = make_instance("cup", 1).expect("cup 1");
    c.bench_function("decompose_cup_1", |b| {
        b.iter(|| RigidObject::from_sim(black_box(&cup)).expect("decomposes"))
    });
    let hammer = make_instance("hammer", 1).expect("hammer 1");
    c.bench_function("decompose_hammer_1", |b| {
        b.iter(|| RigidObject::from_sim(black_box(&hammer)).expect("decomposes"))
    });

    // The mug's body from the side, across its diameter, at half its height.
    let (lo, hi) = cup.mesh.bounds().expect("cup has vertices");
    let body_centre = Point3::new(0.0, 0.0, 0.5 * (lo.z + hi.z));
    let pose = tcp(body_centre, Vector3::y(), Vector3::x());
    let opening = gripper.opening_max_m;
    let judge = PhysicsJudge::new(
        RigidObject::from_sim(&cup).expect("decomposes"),
        &table,
        &gripper,
        PhysicsConfig::default(),
    )
    .expect("judge builds");
    let quasi_static = Judge::new(&cup, &table, &gripper, Default::default()).expect("judge");
    let verdict = judge.judge(&pose, opening);
    eprintln!(
        "cup 1 across the body: engine {:?} ({}), quasi-static {:?}",
        verdict.outcome,
        verdict.reason,
        quasi_static.judge(&pose, opening).outcome
    );
    let mut group = c.benchmark_group("physics_trial");
    group.sample_size(10);
    group.bench_function("cup_1_across_body", |b| {
        b.iter(|| judge.judge(black_box(&pose), opening))
    });
    group.finish();
}

criterion_group!(benches, bench_physics);
criterion_main!(benches);
