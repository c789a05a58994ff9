//! Unit tests of training and scoring on a small analytic mug (no sim needed).

use super::*;
use crate::geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use crate::keypoints::{ClassDef, Keypoints3d};
use nalgebra::Translation3;

pub(crate) fn mug_class() -> ClassDef {
    serde_json::from_value(serde_json::json!({
        "name": "mug",
        "keypoints": ["bottom", "top", "handle"],
        "links": [{"from": "bottom", "to": "top"}, {"from": "top", "to": "handle"}],
        "tasks": ["handover", "pour"],
        "borrow": {}
    }))
    .expect("fixture class definition parses")
}

fn mug_keypoints() -> Keypoints3d {
    [
        ("bottom", Point3::new(0.0, 0.0, 0.0)),
        ("top", Point3::new(0.0, 0.0, 0.1)),
        ("handle", Point3::new(0.06, 0.0, 0.05)),
    ]
    .into_iter()
    .map(|(n, p)| (n.to_string(), p))
    .collect()
}

/// Body: cylinder r = 35 mm, 100 mm tall; handle: half ring in the xz plane beyond the body.
fn mug_surface() -> (Vec<Point3>, Vec<bool>) {
    let mut points = Vec::new();
    let mut is_handle = Vec::new();
    for i in 0..40 {
        for k in 0..36 {
            let a = k as f64 / 36.0 * std::f64::consts::TAU;
            points.push(Point3::new(
                0.035 * a.cos(),
                0.035 * a.sin(),
                0.0025 * i as f64,
            ));
            is_handle.push(false);
        }
    }
    for i in 0..60 {
        let a = -std::f64::consts::FRAC_PI_2 + i as f64 / 59.0 * std::f64::consts::PI;
        for k in 0..8 {
            let b = k as f64 / 8.0 * std::f64::consts::TAU;
            let centre = Vector3::new(0.035 + 0.025 * a.cos(), 0.0, 0.05 + 0.025 * a.sin());
            let radial = Vector3::new(a.cos(), 0.0, a.sin());
            let offset = radial * (0.005 * b.cos()) + Vector3::y() * (0.005 * b.sin());
            points.push(Point3::from(centre + offset));
            is_handle.push(true);
        }
    }
    (points, is_handle)
}

/// Handover: the body, on the side away from the handle.
fn handover_exemplar() -> Exemplar {
    let (surface, is_handle) = mug_surface();
    let grasp = surface
        .iter()
        .zip(&is_handle)
        .filter(|(p, h)| !**h && p.x < -0.01 && p.z > 0.02 && p.z < 0.085)
        .map(|(p, _)| *p)
        .collect();
    Exemplar {
        id: String::new(),
        class: "mug".into(),
        task: "handover".into(),
        keypoints: mug_keypoints(),
        grasp_points: grasp,
        surface_points: Some(surface),
    }
    .with_id()
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    s / n as f64
}

#[test]
fn scores_the_demonstrated_region_high_and_the_handle_low() {
    let class = mug_class();
    let model = train(&class, "handover", &[handover_exemplar()], 0, 3).unwrap();
    assert_eq!(model.version, 1);
    assert!(
        model.links[1].densities.is_empty(),
        "no grasp point is nearest the handle link"
    );
    let (surface, is_handle) = mug_surface();
    let scores = model.score(&class, &surface, &mug_keypoints()).unwrap();
    assert!(scores.iter().all(|s| (0.0..=1.0).contains(s)));
    let demonstrated = mean(
        surface
            .iter()
            .zip(&scores)
            .filter(|(p, _)| p.x < -0.015 && p.z > 0.03 && p.z < 0.075)
            .map(|(_, s)| *s),
    );
    let handle = mean(
        is_handle
            .iter()
            .zip(&scores)
            .filter(|(h, _)| **h)
            .map(|(_, s)| *s),
    );
    let far_side = mean(
        surface
            .iter()
            .zip(&is_handle)
            .zip(&scores)
            .filter(|((p, h), _)| !**h && p.x > 0.03)
            .map(|(_, s)| *s),
    );
    assert!(
        demonstrated > 0.8,
        "demonstrated region scores {demonstrated:.3}"
    );
    assert!(handle < 0.02, "handle scores {handle:.3}");
    assert!(
        far_side < 0.1,
        "body next to the handle scores {far_side:.3}"
    );
}

#[test]
fn scores_are_invariant_to_rigid_motion_and_scale() {
    let class = mug_class();
    let model = train(&class, "handover", &[handover_exemplar()], 0, 3).unwrap();
    let (surface, _) = mug_surface();
    let base = model.score(&class, &surface, &mug_keypoints()).unwrap();
    let motion = Isometry3::from_parts(
        Translation3::new(0.3, -0.2, 0.05),
        UnitQuaternion::from_euler_angles(0.4, -1.1, 2.3),
    );
    let scale = 1.3;
    let map = |p: &Point3| motion * Point3::from(p.coords * scale);
    let moved_points: Vec<Point3> = surface.iter().map(map).collect();
    let moved_keypoints: Keypoints3d = mug_keypoints()
        .iter()
        .map(|(n, p)| (n.clone(), map(p)))
        .collect();
    let moved = model
        .score(&class, &moved_points, &moved_keypoints)
        .unwrap();
    let worst = base
        .iter()
        .zip(&moved)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "score changed by {worst}");
}

#[test]
fn training_is_reproducible_and_survives_json() {
    let class = mug_class();
    let exemplar = handover_exemplar();
    let a = train(&class, "handover", std::slice::from_ref(&exemplar), 4, 9).unwrap();
    let b = train(&class, "handover", &[exemplar], 4, 9).unwrap();
    assert_eq!(a.version, 5);
    let json_a = serde_json::to_string(&a).unwrap();
    assert_eq!(json_a, serde_json::to_string(&b).unwrap());
    let back: TaskModel = serde_json::from_str(&json_a).unwrap();
    let (surface, _) = mug_surface();
    let s1 = a.score(&class, &surface, &mug_keypoints()).unwrap();
    let s2 = back.score(&class, &surface, &mug_keypoints()).unwrap();
    let worst = s1
        .iter()
        .zip(&s2)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 1e-9,
        "scores differ after a JSON round trip by {worst}"
    );
}

#[test]
fn em_fits_too() {
    let class = mug_class();
    let config = TrainConfig {
        method: FitMethod::Em,
        max_components: 3,
        ..TrainConfig::default()
    };
    let model = train_with(&class, "handover", &[handover_exemplar()], 0, &config).unwrap();
    assert_eq!(model.fit.method, "em");
    assert_eq!(model.links[0].densities[0].gmm.n_components(), 3);
}

#[test]
fn missing_keypoints_are_named() {
    let class = mug_class();
    let model = train(&class, "handover", &[handover_exemplar()], 0, 3).unwrap();
    let mut keypoints = mug_keypoints();
    keypoints.remove("handle");
    let (surface, _) = mug_surface();
    match model.score(&class, &surface, &keypoints) {
        Err(TaskModelError::MissingKeypoints { missing, .. }) => {
            assert_eq!(missing, vec!["handle"])
        }
        other => panic!("expected a missing-keypoint error, got {other:?}"),
    }
    assert!(matches!(
        model.score(&class, &[], &mug_keypoints()),
        Err(TaskModelError::EmptySurface)
    ));
}

#[test]
fn bad_exemplars_are_rejected() {
    let class = mug_class();
    let good = handover_exemplar();
    assert!(good.validate(&class).is_ok());
    let mut e = good.clone();
    e.keypoints
        .insert("spout".into(), Point3::new(0.0, 0.1, 0.1));
    assert!(matches!(
        e.validate(&class),
        Err(TaskModelError::UnknownKeypoint { .. })
    ));
    let mut e = good.clone();
    e.grasp_points[3].y = f64::NAN;
    assert!(matches!(
        e.validate(&class),
        Err(TaskModelError::NotFinite(_))
    ));
    let mut e = good.clone();
    e.grasp_points.clear();
    assert!(matches!(
        e.validate(&class),
        Err(TaskModelError::NoGraspPoints)
    ));
    let mut e = good.clone();
    e.keypoints
        .insert("top".into(), Point3::new(0.0, 0.0, 0.0002));
    assert!(matches!(
        e.validate(&class),
        Err(TaskModelError::CoincidingKeypoints { .. })
    ));
    let mut e = good.clone();
    e.task = "juggle".into();
    assert!(matches!(
        e.validate(&class),
        Err(TaskModelError::UnknownTask { .. })
    ));
    let mut e = good;
    e.class = "cup".into();
    assert!(matches!(
        e.validate(&class),
        Err(TaskModelError::Mismatch { .. })
    ));
}
