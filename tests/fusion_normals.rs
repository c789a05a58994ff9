//! Recovered normals against the truth: on every procedural class, rendered from the four
//! noisy D415 views and fused at the default 2 mm voxels, the median angle between a
//! surface point's normal and the true outward normal, over observed surface, stays within
//! a third of eq. 3's friction cone (±15.5°); so does it on the real YCB scans, rendered the
//! same way. The tables of median and p90 print with
//! `cargo test --test fusion_normals -- --nocapture`.

use keygrasp::capture::Capture;
use keygrasp::fusion::metrics::{normal_errors, NormalErrors};
use keygrasp::fusion::{reconstruct, ExtractConfig, FusionConfig};
use keygrasp::sim::{render_scene, RenderConfig, SceneSpec, CLASSES};

const MEDIAN_LIMIT_DEG: f64 = 8.0;

/// The capture fused at the defaults, its normal errors against its ground truth, and how
/// many surface points were extracted.
fn fused_normal_errors(capture: &Capture) -> (NormalErrors, usize) {
    let extraction = reconstruct(
        &capture.frames,
        &FusionConfig::default(),
        &ExtractConfig::default(),
    )
    .unwrap();
    let truth = capture.ground_truth.as_ref().unwrap();
    let errors = normal_errors(&extraction.surface, &truth.mesh, &capture.frames);
    (errors, extraction.surface.len())
}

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
        let (errors, points) = fused_normal_errors(&scene.capture);
        let (median, p90) = (errors.median_deg(), errors.quantile_deg(0.9));
        println!(
            "| {class} | {instance} | {} | {median:.1} | {p90:.1} |",
            errors.observed_deg.len()
        );
        // Most of the cloud is observed surface: a metric that skipped nearly everything
        // would pass vacuously.
        assert!(
            errors.observed_deg.len() * 2 > points,
            "{class}: only {} of {} points scored",
            errors.observed_deg.len(),
            points
        );
        if median.is_nan() || median > MEDIAN_LIMIT_DEG {
            failures.push(format!("{class} {instance}: median {median:.1}°"));
        }
    }
    assert!(
        failures.is_empty(),
        "median normal error above its limit: {failures:#?}"
    );
}

const SCANS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/ycb");
const MODELS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

/// The real scanned objects, rendered on the table from the same four noisy views: the
/// median against the scan's normal averaged over one voxel (a scan's single facets scatter
/// by several degrees; `NormalErrors::observed_smoothed_deg`) stays within the same limit.
/// Reads the scans from ../shared/data/ycb; skipped where they are absent.
#[test]
fn median_normal_error_on_observed_surface_is_within_eight_degrees_on_the_ycb_scans() {
    use keygrasp::sim::render_object_scene;
    use keygrasp::sim::ycb::{YcbCatalog, YCB_CATALOG_FILE};
    use std::path::Path;

    let scans = Path::new(SCANS);
    if !scans.join("025_mug.stl").exists() {
        eprintln!("skipping: {SCANS} not found");
        return;
    }
    let catalog = YcbCatalog::load(&Path::new(MODELS).join(YCB_CATALOG_FILE)).unwrap();
    println!("| object | scored points | median ° (facet) | median ° (2 mm) | p90 ° (facet) |");
    println!("|---|---|---|---|---|");
    let mut failures = Vec::new();
    for (i, entry) in catalog.objects.iter().enumerate() {
        let object = catalog.build(&entry.id, scans).unwrap();
        let spec = SceneSpec {
            class: entry.class.clone(),
            instance: 1,
            seed: 40 + i as u64,
            yaw_rad: 0.4 + 1.3 * i as f64,
            scale: 1.0,
        };
        let scene = render_object_scene(&object.object, &spec, &RenderConfig::default()).unwrap();
        let (errors, points) = fused_normal_errors(&scene.capture);
        let smoothed = errors.smoothed_median_deg();
        println!(
            "| {} | {} | {:.1} | {smoothed:.1} | {:.1} |",
            entry.id,
            errors.observed_deg.len(),
            errors.median_deg(),
            errors.quantile_deg(0.9)
        );
        assert!(
            errors.observed_deg.len() * 2 > points,
            "{}: only {} of {} points scored",
            entry.id,
            errors.observed_deg.len(),
            points
        );
        if smoothed.is_nan() || smoothed > MEDIAN_LIMIT_DEG {
            failures.push(format!(
                "{}: median {smoothed:.1}° > {MEDIAN_LIMIT_DEG}°",
                entry.id
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "median normal error above its limit: {failures:#?}"
    );
}
