//! Completion on procedural scenes: the unseen surface comes back (completeness over the
//! true samples no camera saw improves), completed points are flagged and carry
//! `c_i ∈ [0.5, 0.9] c_max`, and nothing is completed below the table.

use keygrasp::completion::metrics::{split_metrics, SplitMetrics};
use keygrasp::completion::CompletionConfig;
use keygrasp::fusion::{ExtractConfig, FusionConfig};
use keygrasp::geometry::{PointOrigin, Surface};
use keygrasp::pipeline::perceive::{perceive_frames_with, PerceiveOptions, Perception};
use keygrasp::sim::{render_scene, RenderConfig, Scene, SceneSpec};
use keygrasp::store::ModelStore;

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

fn scene(class: &str, instance: u32, yaw_rad: f64) -> Scene {
    let spec = SceneSpec {
        class: class.to_string(),
        instance,
        seed: 11,
        yaw_rad,
        scale: 1.0,
    };
    render_scene(&spec, &RenderConfig::default()).unwrap()
}

fn perceive(scene: &Scene, views: usize, completion: bool) -> Perception {
    let classes = ModelStore::open(std::path::Path::new(SHIPPED))
        .unwrap()
        .classes()
        .unwrap();
    let class = &classes[&scene.capture.object_class];
    let truth = scene.capture.ground_truth.as_ref().unwrap();
    let options = PerceiveOptions {
        completion: completion.then(CompletionConfig::default),
        ..PerceiveOptions::default()
    };
    perceive_frames_with(
        &scene.capture.frames[..views],
        &FusionConfig::default(),
        class,
        &truth.keypoints,
        &ExtractConfig::default(),
        &options,
    )
    .unwrap()
}

fn split(
    surface: &Surface,
) -> (
    Vec<keygrasp::geometry::Point3>,
    Vec<keygrasp::geometry::Point3>,
) {
    let pick = |want| {
        surface
            .points
            .iter()
            .zip(&surface.origin)
            .filter(|(_, o)| **o == want)
            .map(|(p, _)| *p)
            .collect()
    };
    (pick(PointOrigin::Observed), pick(PointOrigin::Completed))
}

fn measure(scene: &Scene, views: usize) -> (SplitMetrics, SplitMetrics, Perception) {
    let truth = &scene.capture.ground_truth.as_ref().unwrap().mesh;
    let frames = &scene.capture.frames[..views];
    let off = perceive(scene, views, false);
    let on = perceive(scene, views, true);
    let (obs, _) = split(&off.extraction.surface);
    let without = split_metrics(&obs, &[], truth, frames);
    let (obs, comp) = split(&on.extraction.surface);
    let with = split_metrics(&obs, &comp, truth, frames);
    println!(
        "{} views={views}: observed {} completed {} | completeness unseen {:.2} -> {:.2} mm, seen {:.2} -> {:.2} mm, all {:.2} -> {:.2} mm | accuracy observed {:.2}, completed {:.2} mm",
        scene.capture.object_class,
        obs.len(),
        comp.len(),
        without.completeness_completed_mm,
        with.completeness_completed_mm,
        without.completeness_observed_mm,
        with.completeness_observed_mm,
        without.completeness_mm,
        with.completeness_mm,
        with.accuracy_observed_mm,
        with.accuracy_completed_mm,
    );
    if let Some(c) = &on.completion {
        for a in &c.applied {
            println!(
                "  {} {}: +{} triangles; {}",
                a.kind, a.link, a.triangles_added, a.note
            );
        }
    }
    (without, with, on)
}

fn check_flags_and_uncertainty(p: &Perception) {
    let s = &p.extraction.surface;
    s.validate().unwrap();
    let c_max = CompletionConfig::default().c_max_m;
    let completion = p.completion.as_ref().unwrap();
    assert_eq!(s.completed_count(), completion.surface.len());
    for (c, o) in s.uncertainty_m.iter().zip(&s.origin) {
        if *o == PointOrigin::Completed {
            assert!(
                *c >= 0.5 * c_max - 1e-12 && *c <= 0.9 * c_max + 1e-12,
                "c_i {c}"
            );
        }
    }
    for p in &completion.mesh.vertices {
        assert!(p.z >= -0.001, "completed vertex below the table: {p:?}");
    }
}

#[test]
fn one_view_of_a_cup_is_completed_behind_and_below() {
    let scene = scene("cup", 1, 0.4);
    let (without, with, on) = measure(&scene, 1);
    check_flags_and_uncertainty(&on);
    assert!(on.extraction.surface.completed_count() > 500);
    assert!(
        with.completeness_completed_mm < 0.5 * without.completeness_completed_mm,
        "unseen completeness {without:?} -> {with:?}"
    );
    assert!(with.completeness_mm < without.completeness_mm);
    assert!(with.accuracy_completed_mm < 4.0, "{with:?}");
}

#[test]
fn four_views_of_a_screwdriver_get_their_underside() {
    let scene = scene("screwdriver", 0, 1.1);
    let (without, with, on) = measure(&scene, 4);
    check_flags_and_uncertainty(&on);
    assert!(
        with.completeness_completed_mm < without.completeness_completed_mm,
        "unseen completeness {without:?} -> {with:?}"
    );
}

#[test]
fn a_spoon_is_mirrored_about_its_plane() {
    let scene = scene("spoon", 2, 0.7);
    let (without, with, on) = measure(&scene, 4);
    check_flags_and_uncertainty(&on);
    assert!(
        with.completeness_completed_mm <= without.completeness_completed_mm,
        "unseen completeness {without:?} -> {with:?}"
    );
}
