//! Hypothesis H3 with completion on: a single view of a cup is perceived once; the whole
//! scene (observed mesh and surface, keypoints, table) is then rotated, translated and
//! uniformly scaled, and completed again. The completed surface moves with the scene (its
//! points, mapped back, lie on the original completed surface), and T_i on it is the T_i of
//! the same places in the original scene.

use keygrasp::completion::{complete, Completion, CompletionConfig};
use keygrasp::fusion::{ExtractConfig, Extraction, FusionConfig, SpaceMap};
use keygrasp::geometry::neighbours::PointIndex;
use keygrasp::geometry::{Isometry3, Plane, Point3, Surface, TriMesh, UnitQuaternion, Vector3};
use keygrasp::keypoints::{ClassDef, Keypoints3d};
use keygrasp::pipeline::perceive::{perceive_frames_with, PerceiveOptions};
use keygrasp::sim::{render_scene, RenderConfig, SceneSpec};
use keygrasp::store::ModelStore;
use keygrasp::task_model::{ModelRegistry, ResolvedModel};
use nalgebra::Translation3;
use proptest::prelude::*;
use std::sync::OnceLock;

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

struct Case {
    class: ClassDef,
    observed: Extraction,
    keypoints: Keypoints3d,
    completion: Completion,
    models: Vec<ResolvedModel>,
}

fn case() -> &'static Case {
    static CASE: OnceLock<Case> = OnceLock::new();
    CASE.get_or_init(|| {
        let store = ModelStore::open(std::path::Path::new(SHIPPED)).unwrap();
        let class = store.classes().unwrap()["cup"].clone();
        let spec = SceneSpec {
            class: "cup".into(),
            instance: 2,
            seed: 3,
            yaw_rad: 0.9,
            scale: 1.0,
        };
        let scene = render_scene(&spec, &RenderConfig::default()).unwrap();
        let truth = scene.capture.ground_truth.as_ref().unwrap();
        let perception = perceive_frames_with(
            &scene.capture.frames[..1],
            &FusionConfig::default(),
            &class,
            &truth.keypoints,
            &ExtractConfig::default(),
            &PerceiveOptions {
                completion: None,
                ..PerceiveOptions::default()
            },
        )
        .unwrap();
        let keypoints = perception.keypoints.keypoints.clone();
        let completion = complete(
            &perception.extraction,
            &keypoints,
            &class,
            Some(&Plane::table_z0()),
            None,
            &CompletionConfig::default(),
        )
        .unwrap();
        let registry = ModelRegistry::load(&store).unwrap();
        let models = ["pour", "handover"]
            .iter()
            .map(|t| registry.resolve("cup", t).unwrap())
            .collect();
        Case {
            class,
            observed: perception.extraction,
            keypoints,
            completion,
            models,
        }
    })
}

fn moved(
    extraction: &Extraction,
    map: &dyn Fn(&Point3) -> Point3,
    rotate: &dyn Fn(&Vector3) -> Vector3,
    scale: f64,
) -> Extraction {
    let s = &extraction.surface;
    Extraction {
        // A voxel map does not move with the scene: the moved copy knows no free space, and
        // completion is run without it on both sides (see `complete` below).
        space: SpaceMap::unobserved(extraction.space.voxel_size_m() * scale),
        mesh: TriMesh {
            vertices: extraction.mesh.vertices.iter().map(map).collect(),
            triangles: extraction.mesh.triangles.clone(),
        },
        vertex_sigma_m: extraction
            .vertex_sigma_m
            .iter()
            .map(|v| v * scale)
            .collect(),
        surface: Surface {
            points: s.points.iter().map(map).collect(),
            normals: s.normals.iter().map(rotate).collect(),
            uncertainty_m: s.uncertainty_m.iter().map(|v| v * scale).collect(),
            variation: s.variation.clone(),
            origin: s.origin.clone(),
        },
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 8, ..ProptestConfig::default() })]

    #[test]
    fn completed_surface_and_its_scores_move_with_the_scene(
        roll in -3.1f64..3.1, pitch in -1.5f64..1.5, yaw in -3.1f64..3.1,
        tx in -0.5f64..0.5, ty in -0.5f64..0.5, tz in -0.2f64..0.5,
        scale in 0.7f64..1.5,
    ) {
        let case = case();
        let motion = Isometry3::from_parts(
            Translation3::from(Vector3::new(tx, ty, tz)),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        );
        let map = |p: &Point3| motion * Point3::from(p.coords * scale);
        let back = |p: &Point3| Point3::from(motion.inverse_transform_point(p).coords / scale);
        let rotate = |v: &Vector3| motion.rotation * v;
        let extraction = moved(&case.observed, &map, &rotate, scale);
        let keypoints: Keypoints3d = case.keypoints.iter().map(|(n, p)| (n.clone(), map(p))).collect();
        let up = rotate(&Vector3::z());
        let table = Plane::new(up, up.dot(&map(&Point3::origin()).coords)).unwrap();
        let completion = complete(&extraction, &keypoints, &case.class, Some(&table), None, &CompletionConfig::default()).unwrap();

        // The completed surface moved with the scene.
        let original = PointIndex::new(&case.completion.surface.points);
        let returned: Vec<Point3> = completion.surface.points.iter().map(back).collect();
        let near = returned.iter().filter(|p| original.nearest(p).is_some_and(|h| h.1 < 0.004)).count();
        prop_assert!(returned.len() > 300, "{} completed points", returned.len());
        // Which predicted triangle wins a place depends on the hash grid's cells, which do not
        // move with the scene: some points land elsewhere on the shape, more since the handle
        // is mirrored too (its copies and the body's compete for the same cells near the
        // handle's roots).
        prop_assert!(near as f64 >= 0.85 * returned.len() as f64, "{near} of {} completed points are on the original completed surface", returned.len());
        let area = |c: &Completion| c.mesh.area_m2();
        let area_ratio = area(&completion) / (area(&case.completion) * scale * scale);
        prop_assert!((area_ratio - 1.0).abs() < 0.15, "completed area ratio {area_ratio}");

        // T_i on it is T_i at the same places in the original scene.
        for model in &case.models {
            let moved_scores = model.score(&completion.surface.points, &keypoints).unwrap();
            let original_scores = model.score(&returned, &case.keypoints).unwrap();
            let worst = moved_scores.iter().zip(&original_scores).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            prop_assert!(worst < 1e-3, "{}: T_i on the completed surface changed by {worst}", model.model_id());
        }
    }
}

#[test]
fn the_completed_fixture_is_not_trivial() {
    let case = case();
    assert!(case.completion.surface.len() > 300);
    // The completed back of the body: handover likes parts of it, pour (the handle) none.
    let handover = &case.models[1];
    let scores = handover
        .score(&case.completion.surface.points, &case.keypoints)
        .unwrap();
    let high = scores.iter().filter(|&&s| s > 0.5).count();
    let low = scores.iter().filter(|&&s| s < 0.05).count();
    assert!(
        high > 20 && low > 20,
        "{}: {high} high, {low} low on completed points",
        handover.model_id()
    );
}
