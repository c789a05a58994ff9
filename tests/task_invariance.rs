//! Hypothesis H3 as a property: T_i is unchanged (to 1e-3) when the object and its keypoints
//! are rotated, translated and uniformly scaled by 0.7–1.5, for shipped models of a class
//! whose keypoints span a plane (cup) and one whose keypoints are collinear so its frames
//! come from the eigenvectors of the object's points (screwdriver).

use keygrasp::geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use keygrasp::sim::make_instance;
use keygrasp::store::ModelStore;
use keygrasp::task_model::{ModelRegistry, ResolvedModel};
use nalgebra::Translation3;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::sync::OnceLock;

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

struct Case {
    model: ResolvedModel,
    points: Vec<Point3>,
    keypoints: BTreeMap<String, Point3>,
    scores: Vec<f64>,
}

fn cases() -> &'static [Case] {
    static CASES: OnceLock<Vec<Case>> = OnceLock::new();
    CASES.get_or_init(|| {
        let registry =
            ModelRegistry::load(&ModelStore::open(std::path::Path::new(SHIPPED)).unwrap()).unwrap();
        [
            ("cup", "pour"),
            ("cup", "handover"),
            ("screwdriver", "tool_use"),
            ("brush", "tool_use"),
        ]
        .into_iter()
        .map(|(class, task)| {
            let object = make_instance(class, 2).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let points: Vec<Point3> = object
                .mesh
                .sample_uniform(1500, &mut rng)
                .into_iter()
                .map(|(p, _)| p)
                .collect();
            let model = registry.resolve(class, task).unwrap();
            let scores = model.score(&points, &object.keypoints).unwrap();
            Case {
                model,
                points,
                keypoints: object.keypoints.clone(),
                scores,
            }
        })
        .collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn scores_survive_rotation_translation_and_uniform_scale(
        roll in -3.1f64..3.1, pitch in -1.5f64..1.5, yaw in -3.1f64..3.1,
        tx in -0.5f64..0.5, ty in -0.5f64..0.5, tz in -0.2f64..0.5,
        scale in 0.7f64..1.5,
    ) {
        let motion = Isometry3::from_parts(
            Translation3::from(Vector3::new(tx, ty, tz)),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        );
        let map = |p: &Point3| motion * Point3::from(p.coords * scale);
        for case in cases() {
            let points: Vec<Point3> = case.points.iter().map(map).collect();
            let keypoints: BTreeMap<String, Point3> =
                case.keypoints.iter().map(|(n, p)| (n.clone(), map(p))).collect();
            let scores = case.model.score(&points, &keypoints).unwrap();
            let worst = case.scores.iter().zip(&scores).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            prop_assert!(worst < 1e-3, "{}: score changed by {}", case.model.model_id(), worst);
        }
    }
}

#[test]
fn the_fixture_is_not_trivial() {
    // Invariance of an all-zero or all-one score would prove nothing.
    for case in cases() {
        let high = case.scores.iter().filter(|&&s| s > 0.5).count();
        let low = case.scores.iter().filter(|&&s| s < 0.05).count();
        assert!(
            high > 50 && low > 50,
            "{}: {high} high, {low} low",
            case.model.model_id()
        );
    }
}
