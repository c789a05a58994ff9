//! Speed of the arm model: FK, IK from the fixed seeds and from a nearby seed, the grasp +
//! pre-grasp reachability test the planner runs per candidate, and a failing solve.
//! `cargo bench --bench ik`.

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::geometry::{Isometry3, UnitQuaternion, Vector3};
use keygrasp::robot::{
    default_world_from_base, franka_hand_flange_from_tcp, Reachability, Robot, DOF,
};
use nalgebra::Translation3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;

const OUR_URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/robots/panda.urdf");

fn random_q(robot: &Robot, rng: &mut ChaCha8Rng) -> [f64; DOF] {
    let mut q = [0.0; DOF];
    for (v, (lo, hi)) in q.iter_mut().zip(robot.joint_limits()) {
        *v = rng.random_range(*lo..*hi);
    }
    q
}

fn bench_ik(c: &mut Criterion) {
    let robot = Robot::from_urdf(Path::new(OUR_URDF)).expect("our URDF parses");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let configurations: Vec<[f64; DOF]> = (0..64).map(|_| random_q(&robot, &mut rng)).collect();
    let targets: Vec<Isometry3> = configurations.iter().map(|q| robot.fk_flange(q)).collect();
    let nearby: Vec<[f64; DOF]> = configurations
        .iter()
        .map(|q| q.map(|v| v + rng.random_range(-0.1..0.1)))
        .collect();

    c.bench_function("fk_flange", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % configurations.len();
            black_box(robot.fk_flange(black_box(&configurations[i])))
        })
    });
    c.bench_function("ik_flange random pose, no seed", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % targets.len();
            black_box(robot.ik_flange(black_box(&targets[i]), None))
        })
    });
    c.bench_function("ik_flange random pose, seed within 0.1 rad", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % targets.len();
            black_box(robot.ik_flange(black_box(&targets[i]), Some(&nearby[i])))
        })
    });
    let beyond = Isometry3::translation(0.95, 0.0, 0.333);
    c.bench_function("ik_flange unreachable (0.95 m from the shoulder)", |b| {
        b.iter(|| black_box(robot.ik_flange(black_box(&beyond), None)))
    });

    // Grasp candidates like the planner's: TCP over the object area, approach tilted up to
    // 60 degrees from straight down, any rotation about the approach axis.
    let reach = Reachability::new(
        Arc::new(robot),
        default_world_from_base(),
        franka_hand_flange_from_tcp(),
    );
    let grasps: Vec<Isometry3> = (0..64)
        .map(|_| {
            let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
            let tilt =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), rng.random_range(-1.0..1.0));
            let spin =
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-3.1..3.1));
            Isometry3::from_parts(
                Translation3::new(
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.1..0.1),
                    rng.random_range(0.02..0.2),
                ),
                tilt * down * spin,
            )
        })
        .collect();
    let reachable = grasps
        .iter()
        .filter(|g| reach.reach_with_pregrasp(g, 0.10).is_some())
        .count();
    println!(
        "reach_with_pregrasp: {reachable}/{} sampled grasp candidates reachable",
        grasps.len()
    );
    c.bench_function("reach_with_pregrasp grasp candidate", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % grasps.len();
            black_box(reach.reach_with_pregrasp(black_box(&grasps[i]), 0.10))
        })
    });
}

criterion_group!(benches, bench_ik);
criterion_main!(benches);
