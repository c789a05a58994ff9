//! Rendering speed: one 1280×720 view of a cup on the table (ray cast + noise + mask +
//! colour + keypoints), and a whole four-view scene.

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::geometry::Plane;
use keygrasp::sim::{
    camera_poses, make_instance, render_frame, render_scene, RenderConfig, SceneSpec,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let config = RenderConfig::default();
    let cup = make_instance("cup", 1).expect("cup 1 exists");
    let pose = camera_poses(&nalgebra::Point3::new(0.0, 0.0, 0.04))[0];
    let mut group = c.benchmark_group("sim");
    group.sample_size(10);
    group.bench_function("render_frame_cup_1280x720", |b| {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        b.iter(|| {
            black_box(render_frame(
                &cup,
                &Plane::table_z0(),
                &pose,
                &config,
                &mut rng,
            ))
        })
    });
    let spec = SceneSpec {
        class: "cup".into(),
        instance: 1,
        seed: 7,
        yaw_rad: 0.3,
        scale: 1.0,
    };
    group.bench_function("render_scene_cup_4_views", |b| {
        b.iter(|| black_box(render_scene(&spec, &config).expect("scene renders")))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
