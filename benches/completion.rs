//! What shape completion costs: `completion::complete` on the extraction of one view of a
//! cup (revolution + support base) and of four views of a screwdriver and a spoon (revolution,
//! mirror), against the extraction it follows. `cargo bench --bench completion`.

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::completion::{complete, CompletionConfig};
use keygrasp::fusion::{ExtractConfig, FusionConfig, PsdfGrid};
use keygrasp::geometry::Plane;
use keygrasp::sim::{render_scene, RenderConfig, SceneSpec};
use keygrasp::store::ModelStore;
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let store = ModelStore::open(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models"
    )))
    .expect("shipped models open");
    let classes = store.classes().expect("shipped classes load");
    for (class, instance, views) in [("cup", 1, 1usize), ("screwdriver", 0, 4), ("spoon", 2, 4)] {
        let spec = SceneSpec {
            class: class.into(),
            instance,
            seed: 7,
            yaw_rad: 0.4,
            scale: 1.0,
        };
        let scene = render_scene(&spec, &RenderConfig::default()).expect("scene renders");
        let truth = scene.capture.ground_truth.as_ref().expect("sim has truth");
        let mut grid = PsdfGrid::new(FusionConfig::default()).expect("default config");
        for frame in &scene.capture.frames[..views] {
            grid.integrate(frame).expect("rendered frame is valid");
        }
        let extract = ExtractConfig::default();
        let extraction = grid.extract(&extract).expect("extracts");
        let table = Plane::table_z0();
        let config = CompletionConfig::default();
        c.bench_function(&format!("extract, {class}, {views} view(s)"), |b| {
            b.iter(|| black_box(grid.extract(&extract).expect("extracts")))
        });
        c.bench_function(&format!("complete, {class}, {views} view(s)"), |b| {
            b.iter(|| {
                black_box(
                    complete(
                        &extraction,
                        &truth.keypoints,
                        &classes[class],
                        Some(&table),
                        None,
                        &config,
                    )
                    .expect("completes"),
                )
            })
        });
    }
}

criterion_group! {
    name = completion;
    config = Criterion::default().sample_size(10);
    targets = benches
}
criterion_main!(completion);
