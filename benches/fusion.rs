//! Fusion benchmarks on the real YCB mug (`../shared/data/ycb/025_mug.stl`, rendered as
//! `keygrasp render-scene --ycb 025_mug --yaw-deg 40 --seed 3` does: four noisy masked
//! 1280×720 D415 views) at 2 mm voxels and 6 mm truncation: integrating one frame into a
//! fresh grid (allocation included; with and without seen-free marking), all four frames,
//! extracting mesh + surface (normals, c_i, u_i) from the four fused frames, and the kd-tree
//! surface variation of `geometry::variation` on the extracted points for comparison with
//! the extraction's own. `cargo bench --bench fusion`.

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::fusion::{ExtractConfig, FusionConfig, PsdfGrid};
use keygrasp::geometry::neighbours::PointIndex;
use keygrasp::geometry::variation::surface_variation;
use keygrasp::sim::ycb::{YcbCatalog, YCB_CATALOG_FILE};
use keygrasp::sim::{render_object_scene, RenderConfig, SceneSpec};
use std::hint::black_box;
use std::path::Path;

fn mug_frames() -> Vec<keygrasp::camera::Frame> {
    let catalog = YcbCatalog::load(&Path::new("models").join(YCB_CATALOG_FILE))
        .unwrap_or_else(|e| panic!("the benchmark needs models/{YCB_CATALOG_FILE}: {e}"));
    let mug = catalog
        .build("025_mug", Path::new("../shared/data/ycb"))
        .unwrap_or_else(|e| panic!("the benchmark needs ../shared/data/ycb/025_mug.stl: {e}"));
    let spec = SceneSpec {
        class: mug.object.class.clone(),
        instance: 1,
        seed: 3,
        yaw_rad: 40f64.to_radians(),
        scale: 1.0,
    };
    match render_object_scene(&mug.object, &spec, &RenderConfig::default()) {
        Ok(scene) => scene.capture.frames,
        Err(e) => panic!("rendering the benchmark scene failed: {e}"),
    }
}

fn benches(c: &mut Criterion) {
    let frames = mug_frames();
    let config = FusionConfig::default();
    c.bench_function("integrate 1280x720 mug frame, 2 mm voxels", |b| {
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
        "integrate 1280x720 mug frame, 2 mm voxels, band only",
        |b| {
            b.iter(|| {
                let mut grid = PsdfGrid::new(band_only).expect("band-only config is valid");
                black_box(grid.integrate(&frames[0]).expect("rendered frame is valid"))
            })
        },
    );
    c.bench_function("integrate 4 mug frames into one grid", |b| {
        b.iter(|| {
            let mut grid = PsdfGrid::new(config).expect("default config is valid");
            for frame in &frames {
                grid.integrate(frame).expect("rendered frame is valid");
            }
            black_box(grid.block_count())
        })
    });
    let mut grid = PsdfGrid::new(config).expect("default config is valid");
    for frame in &frames {
        grid.integrate(frame).expect("rendered frame is valid");
    }
    let extract = ExtractConfig::default();
    c.bench_function("extract mesh + surface, mug, 4 frames", |b| {
        b.iter(|| black_box(grid.extract(&extract).expect("surface exists")))
    });
    let surface = grid.extract(&extract).expect("surface exists").surface;
    c.bench_function(
        "kd-tree surface variation k=20 (geometry::variation)",
        |b| {
            b.iter(|| {
                let index = PointIndex::new(&surface.points);
                black_box(surface_variation(&surface.points, &index, 20))
            })
        },
    );
}

criterion_group! {
    name = fusion;
    config = Criterion::default().sample_size(20);
    targets = benches
}
criterion_main!(fusion);
