//! Recovered normals against the truth: on every procedural class, rendered from the four
//! noisy D415 views and fused at the default 2 mm voxels, the median angle between a
//! surface point's normal and the true outward normal, over observed surface, stays within
//! a third of eq. 3's friction cone (±15.5°). The table of median and p90 per class prints
//! with `cargo test --test fusion_normals -- --nocapture`.

use keygrasp::fusion::metrics::normal_errors;
use keygrasp::fusion::{reconstruct, ExtractConfig, FusionConfig};
use keygrasp::sim::{render_scene, RenderConfig, SceneSpec, CLASSES};

const MEDIAN_LIMIT_DEG: f64 = 8.0;

#[test]
fn median_normal_error_on_observed_surface_is_within_eight_degrees_on_every_class() {
    println!("| class | instance | scored points | median ° | p90 ° |");
    println!("|---|---|---|---|---|");
    let mut failures = Vec::new();
    for (i, class) in CLASSES.iter().enumerate() {
        let instance = 1 + (i as u32 % 3);
        let spec = SceneSpec {
            class: class.to_string(),
            instance,
            seed: 21 + i as u64,
            yaw_rad: 0.7 + i as f64,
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
        let errors = normal_errors(&extraction.surface, &truth.mesh, &capture.frames);
        let (median, p90) = (errors.median_deg(), errors.quantile_deg(0.9));
        println!(
            "| {class} | {instance} | {} | {median:.1} | {p90:.1} |",
            errors.observed_deg.len()
        );
        // Most of the cloud is observed surface: a metric that skipped nearly everything
        // would pass vacuously.
        assert!(
            errors.observed_deg.len() * 2 > extraction.surface.len(),
            "{class}: only {} of {} points scored",
            errors.observed_deg.len(),
            extraction.surface.len()
        );
        if median.is_nan() || median > MEDIAN_LIMIT_DEG {
            failures.push(format!("{class} {instance}: median {median:.1}°"));
        }
    }
    assert!(
        failures.is_empty(),
        "median normal error above {MEDIAN_LIMIT_DEG}°: {failures:#?}"
    );
}
