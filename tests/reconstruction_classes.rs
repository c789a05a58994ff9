//! Every procedural class renders (D415 noise, four views) and reconstructs at 2 mm voxels
//! with chamfer ≤ 2 mm (issue 2). CI runs a subset; the full table is
//! `cargo test --release --test reconstruction_classes -- --ignored --nocapture`.

use keygrasp::fusion::metrics::{extraction_metrics, SurfaceMetrics};
use keygrasp::fusion::{reconstruct, ExtractConfig, FusionConfig};
use keygrasp::sim::{render_scene, RenderConfig, SceneSpec, CLASSES, INSTANCES};

const CHAMFER_LIMIT_MM: f64 = 2.0;

fn measure(class: &str, instance: u32, seed: u64) -> SurfaceMetrics {
    let spec = SceneSpec {
        class: class.to_string(),
        instance,
        seed,
        yaw_rad: 0.4 + instance as f64,
        scale: 1.0,
    };
    let scene = render_scene(&spec, &RenderConfig::default()).unwrap();
    let capture = &scene.capture;
    let extraction = reconstruct(
        &capture.frames,
        &FusionConfig::default(),
        &ExtractConfig::default(),
    )
    .unwrap();
    let truth = capture.ground_truth.as_ref().unwrap();
    extraction_metrics(&extraction, &truth.mesh, &capture.frames, 0.0005)
}

fn check(rows: &[(&str, u32)]) {
    println!("| class | instance | accuracy mm | completeness mm | chamfer mm |");
    println!("|---|---|---|---|---|");
    let mut failures = Vec::new();
    for &(class, instance) in rows {
        let m = measure(class, instance, 7 + instance as u64);
        println!(
            "| {class} | {instance} | {:.3} | {:.3} | {:.3} |",
            m.accuracy_mm, m.completeness_mm, m.chamfer_mm
        );
        assert!(m.seen_samples > 1000, "{class} {instance}: {m:?}");
        if m.chamfer_mm.is_nan() || m.chamfer_mm > CHAMFER_LIMIT_MM {
            failures.push(format!("{class} {instance}: {m:?}"));
        }
    }
    assert!(failures.is_empty(), "chamfer above 2 mm: {failures:#?}");
}

#[test]
fn a_cup_and_a_spoon_reconstruct_within_two_millimetres() {
    check(&[("cup", 1), ("spoon", 2)]);
}

#[test]
#[ignore = "all classes and instances: run with --release --ignored"]
fn every_class_and_instance_reconstructs_within_two_millimetres() {
    let rows: Vec<(&str, u32)> = CLASSES
        .iter()
        .flat_map(|&c| (0..INSTANCES).map(move |i| (c, i)))
        .collect();
    check(&rows);
}
