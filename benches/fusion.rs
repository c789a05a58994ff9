//! Fusion benchmarks: integrating one 1280×720 D415 frame of a cup on the table at 2 mm
//! voxels (allocation included; with and without seen-free marking), extracting mesh + surface from four fused frames, and the
//! surface variation of the extracted points. `cargo bench --bench fusion`.

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::fusion::{ExtractConfig, FusionConfig, PsdfGrid};
use keygrasp::geometry::neighbours::PointIndex;
use keygrasp::geometry::variation::surface_variation;
use keygrasp::sim::{render_scene, RenderConfig, SceneSpec};
use std::hint::black_box;

fn cup_frames() -> Vec<keygrasp::camera::Frame> {
    let spec = SceneSpec {
        class: "cup".into(),
        instance: 1,
        seed: 7,
        yaw_rad: 0.4,
        scale: 1.0,
    };
    match render_scene(&spec, &RenderConfig::default()) {
        Ok(scene) => scene.capture.frames,
        Err(e) => panic!("rendering the benchmark scene failed: {e}"),
    }
}

fn benches(c: &mut Criterion) {
    let frames = cup_frames();
    let config = FusionConfig::default();
    c.bench_function("integrate 1280x720 cup frame, 2 mm voxels", |b| {
        b.iter(|| {
            let mut grid = PsdfGrid::new(config).expect("default config is valid");
            black_box(grid.integrate(&frames[0]).expect("rendered frame is valid"))
        })
    });
    // The same without seen-free marking: what marking free space in front of the band costs.
    let band_only = FusionConfig {
        free_space_m: 0.0,
        ..config
    };
    c.bench_function(
        "integrate 1280x720 cup frame, 2 mm voxels, band only",
        |b| {
            b.iter(|| {
                let mut grid = PsdfGrid::new(band_only).expect("band-only config is valid");
                black_box(grid.integrate(&frames[0]).expect("rendered frame is valid"))
            })
        },
    );
    let mut grid = PsdfGrid::new(config).expect("default config is valid");
    for frame in &frames {
        grid.integrate(frame).expect("rendered frame is valid");
    }
    let extract = ExtractConfig::default();
    c.bench_function("extract mesh + surface, cup, 4 frames", |b| {
        b.iter(|| black_box(grid.extract(&extract).expect("surface exists")))
    });
    let surface = grid.extract(&extract).expect("surface exists").surface;
    c.bench_function("surface variation k=20", |b| {
        b.iter(|| {
            let index = PointIndex::new(&surface.points);
            black_box(surface_variation(&surface.points, &index, 20))
        })
    });
}

criterion_group! {
    name = fusion;
    config = Criterion::default().sample_size(20);
    targets = benches
}
criterion_main!(fusion);
