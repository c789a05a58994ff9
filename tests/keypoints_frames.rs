//! Keypoint frames (sec. III-C): right-handed orthonormal, equivariant under rigid motions,
//! invariant in orientation under uniform scaling, deterministic principal-axes fallback.

use keygrasp::geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use keygrasp::keypoints::{
    distance_to_segment_m, link_frame, nearest_link, ClassDef, FrameBasis, KeypointError,
    KeypointFrame, Keypoints3d, Link,
};
use keygrasp::store::ModelStore;
use nalgebra::Translation3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

fn classes() -> std::collections::BTreeMap<String, ClassDef> {
    ModelStore::open(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/models")))
        .unwrap()
        .classes()
        .unwrap()
}

fn kp(pairs: &[(&str, [f64; 3])]) -> Keypoints3d {
    pairs
        .iter()
        .map(|(n, p)| (n.to_string(), Point3::from(*p)))
        .collect()
}

fn cup() -> Keypoints3d {
    kp(&[
        ("top", [0.0, 0.0, 0.10]),
        ("bottom", [0.0, 0.0, 0.0]),
        ("handle", [0.07, 0.0, 0.055]),
    ])
}

fn random_pose(rng: &mut ChaCha8Rng) -> Isometry3 {
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let angle = rng.random_range(-3.1..3.1);
    Isometry3::from_parts(
        Translation3::new(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
        ),
        UnitQuaternion::from_scaled_axis(axis.normalize() * angle),
    )
}

fn moved(keypoints: &Keypoints3d, pose: &Isometry3) -> Keypoints3d {
    keypoints
        .iter()
        .map(|(n, p)| (n.clone(), pose * p))
        .collect()
}

fn assert_orthonormal_right_handed(frame: &KeypointFrame) {
    let [x, y, z] = frame.axes();
    for (a, b) in [(x, y), (y, z), (z, x)] {
        assert!(a.dot(&b).abs() < 1e-9);
    }
    for a in [x, y, z] {
        assert!((a.norm() - 1.0).abs() < 1e-9);
    }
    assert!((x.cross(&y) - z).norm() < 1e-9, "not right-handed");
}

fn assert_same_frame(a: &KeypointFrame, b: &KeypointFrame, what: &str) {
    let angle = a
        .world_from_keypoint
        .rotation
        .angle_to(&b.world_from_keypoint.rotation);
    let offset = (a.world_from_keypoint.translation.vector
        - b.world_from_keypoint.translation.vector)
        .norm();
    assert!(angle < 1e-7, "{what}: axes differ by {angle} rad");
    assert!(offset < 1e-9, "{what}: origins differ by {offset} m");
    assert!((a.link_length_m - b.link_length_m).abs() < 1e-9, "{what}");
}

#[test]
fn cup_axis_frame_points_up_with_y_toward_the_handle() {
    let classes = classes();
    let class = &classes["cup"];
    let link = Link::new("bottom", "top", Some("handle"));
    let frame = link_frame(class, &link, &cup(), None).unwrap();
    assert_orthonormal_right_handed(&frame);
    let [x, y, z] = frame.axes();
    assert!((x - Vector3::z()).norm() < 1e-12);
    assert!((y - Vector3::x()).norm() < 1e-12);
    assert!((z - Vector3::y()).norm() < 1e-12);
    assert!((frame.link_length_m - 0.10).abs() < 1e-12);
    assert_eq!(frame.basis, FrameBasis::ThirdKeypoint("handle".into()));
    // The handle sits at +y, 7 cm out, in the frame.
    let local = frame.to_local(&cup()["handle"]);
    assert!((local - Vector3::new(0.055, 0.07, 0.0)).norm() < 1e-12);
    // The frame at the link's other end has the same axes.
    let at_top = frame.translated_to(&cup()["top"]);
    assert!(at_top.to_local(&Point3::new(0.0, 0.0, 0.1)).norm() < 1e-12);
}

#[test]
fn frames_follow_rigid_motions_and_ignore_uniform_scale() {
    let classes = classes();
    let class = &classes["cup"];
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..50 {
        let pose = random_pose(&mut rng);
        let scale = rng.random_range(0.7..1.5);
        for link in &class.links {
            let base = link_frame(class, link, &cup(), None).unwrap();
            let rotated = link_frame(class, link, &moved(&cup(), &pose), None).unwrap();
            assert_orthonormal_right_handed(&rotated);
            let expected = KeypointFrame {
                world_from_keypoint: pose * base.world_from_keypoint,
                ..base.clone()
            };
            assert_same_frame(&rotated, &expected, "rigid motion");

            let centre = Point3::new(0.02, -0.01, 0.03);
            let scaled_kp: Keypoints3d = cup()
                .iter()
                .map(|(n, p)| (n.clone(), centre + (p - centre) * scale))
                .collect();
            let scaled = link_frame(class, link, &scaled_kp, None).unwrap();
            let angle = scaled
                .world_from_keypoint
                .rotation
                .angle_to(&base.world_from_keypoint.rotation);
            assert!(angle < 1e-9, "scaling turned the frame by {angle} rad");
            assert!((scaled.link_length_m - scale * base.link_length_m).abs() < 1e-12);
        }
    }
}

/// A screwdriver-like cloud along +x: a handle with an elliptical cross-section (wider in y)
/// and a flat blade offset to +y, so the principal axis and its sign are both determined.
fn tool_points(rng: &mut ChaCha8Rng) -> Vec<Point3> {
    let mut points = Vec::new();
    for _ in 0..600 {
        let t: f64 = rng.random_range(0.0..0.10);
        let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        points.push(Point3::new(t, 0.016 * a.cos(), 0.010 * a.sin()));
    }
    for _ in 0..200 {
        points.push(Point3::new(
            rng.random_range(0.10..0.18),
            rng.random_range(0.002..0.012),
            rng.random_range(-0.001..0.001),
        ));
    }
    points
}

#[test]
fn principal_axes_fallback_is_deterministic_under_rotation() {
    let classes = classes();
    let class = &classes["screwdriver"];
    let keypoints = kp(&[
        ("handle_start", [0.0, 0.0, 0.0]),
        ("handle_end", [0.10, 0.0, 0.0]),
        ("tip", [0.18, 0.0, 0.0]),
    ]);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let points = tool_points(&mut rng);
    for link in &class.links {
        let base = link_frame(class, link, &keypoints, Some(&points)).unwrap();
        assert_orthonormal_right_handed(&base);
        let [x, y, _] = base.axes();
        assert!((x - Vector3::x()).norm() < 1e-12);
        // The handle is wider in y and the blade sits at +y: y must be +y, not −y.
        assert!(y.dot(&Vector3::y()) > 0.99, "y = {y:?}");
        match base.basis {
            FrameBasis::PrincipalAxes { anisotropy } => assert!(anisotropy > 0.3),
            ref other => panic!("expected principal axes, got {other:?}"),
        }
        for _ in 0..30 {
            let pose = random_pose(&mut rng);
            let moved_points: Vec<Point3> = points.iter().map(|p| pose * p).collect();
            let frame =
                link_frame(class, link, &moved(&keypoints, &pose), Some(&moved_points)).unwrap();
            let expected = KeypointFrame {
                world_from_keypoint: pose * base.world_from_keypoint,
                ..base.clone()
            };
            assert_same_frame(&frame, &expected, "principal axes under rotation");
        }
    }
}

#[test]
fn symmetric_width_takes_its_sign_from_the_other_axis() {
    // A spoon-like cloud: symmetric across its width (y), but the bowl hangs below (−z).
    let classes = classes();
    let class = &classes["spoon"];
    let keypoints = kp(&[
        ("handle_start", [0.0, 0.0, 0.0]),
        ("handle_end", [0.12, 0.0, 0.0]),
        ("bowl", [0.18, 0.0, 0.0]),
    ]);
    let mut points = Vec::new();
    for i in 0..200 {
        let t = 0.18 * i as f64 / 199.0;
        for w in [-0.015, -0.0075, 0.0, 0.0075, 0.015] {
            let sag = if t > 0.12 {
                -0.01 * (1.0 - (w / 0.015f64).powi(2))
            } else {
                0.0
            };
            points.push(Point3::new(t, w, sag));
        }
    }
    let link = &class.links[1];
    let base = link_frame(class, link, &keypoints, Some(&points)).unwrap();
    let [_, y, z] = base.axes();
    assert!(y.dot(&Vector3::y()).abs() > 0.99);
    // Points lie below the link: the sign test on z makes z = −z_world... or +, but fixed:
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..30 {
        let pose = random_pose(&mut rng);
        let moved_points: Vec<Point3> = points.iter().map(|p| pose * p).collect();
        let frame =
            link_frame(class, link, &moved(&keypoints, &pose), Some(&moved_points)).unwrap();
        let [_, _, z_moved] = frame.axes();
        assert!((z_moved - pose.rotation * z).norm() < 1e-7);
    }
    // The centroid is below the link (−z world), so the frame's z points down.
    assert!(z.dot(&Vector3::z()) < -0.99, "z = {z:?}");
}

#[test]
fn degenerate_inputs_are_clear_errors() {
    let classes = classes();
    let cup_class = &classes["cup"];
    let link = Link::new("bottom", "top", Some("handle"));
    let mut same = cup();
    same.insert("top".into(), Point3::new(0.0, 0.0, 0.0004));
    assert!(matches!(
        link_frame(cup_class, &link, &same, None),
        Err(KeypointError::DegenerateLink { .. })
    ));
    let mut no_handle = cup();
    no_handle.remove("handle");
    assert!(matches!(
        link_frame(cup_class, &link, &no_handle, None),
        Err(KeypointError::MissingKeypoint { ref name, .. }) if name == "handle"
    ));
    let mut nan = cup();
    nan.insert("top".into(), Point3::new(f64::NAN, 0.0, 0.1));
    assert!(matches!(
        link_frame(cup_class, &link, &nan, None),
        Err(KeypointError::NotFinite { .. })
    ));
    // A third keypoint on the link's line cannot fix a plane: principal axes need points.
    let mut collinear = cup();
    collinear.insert("handle".into(), Point3::new(0.0001, 0.0, 0.2));
    assert!(matches!(
        link_frame(cup_class, &link, &collinear, None),
        Err(KeypointError::NoPrincipalAxes { .. })
    ));
    let points: Vec<Point3> = (0..50)
        .map(|i| Point3::new(0.03 * (i as f64 * 0.7).cos(), 0.0, 0.002 * i as f64))
        .chain((0..10).map(|i| Point3::new(0.04, 0.0, 0.01 * i as f64)))
        .collect();
    let frame = link_frame(cup_class, &link, &collinear, Some(&points)).unwrap();
    assert!(matches!(frame.basis, FrameBasis::PrincipalAxes { .. }));
    // All object points on the link's line: no spread, no frame.
    let on_line: Vec<Point3> = (0..10)
        .map(|i| Point3::new(0.0, 0.0, 0.01 * i as f64))
        .collect();
    assert!(matches!(
        link_frame(cup_class, &link, &collinear, Some(&on_line)),
        Err(KeypointError::NoPrincipalAxes { .. })
    ));
    // A link the class does not have.
    assert!(matches!(
        link_frame(cup_class, &Link::new("top", "bottom", None), &cup(), None),
        Err(KeypointError::BadLink { .. })
    ));
}

#[test]
fn segment_distance_and_nearest_link() {
    let a = Point3::new(0.0, 0.0, 0.0);
    let b = Point3::new(0.1, 0.0, 0.0);
    assert!((distance_to_segment_m(&Point3::new(0.05, 0.03, 0.0), &a, &b) - 0.03).abs() < 1e-12);
    assert!((distance_to_segment_m(&Point3::new(-0.03, 0.04, 0.0), &a, &b) - 0.05).abs() < 1e-12);
    assert!((distance_to_segment_m(&Point3::new(0.13, 0.0, 0.04), &a, &b) - 0.05).abs() < 1e-12);
    assert!((distance_to_segment_m(&Point3::new(0.0, 0.0, 0.02), &a, &a) - 0.02).abs() < 1e-12);

    let classes = classes();
    let class = &classes["cup"];
    let touches_handle =
        |i: usize| class.links[i].from == "handle" || class.links[i].to == "handle";
    // Handle loop points (outer arc, both attachments) belong to handle links.
    for p in [
        [0.07, 0.0, 0.055],
        [0.045, 0.0, 0.08],
        [0.045, 0.0, 0.03],
        [0.062, 0.0, 0.075],
    ] {
        let (i, _) = nearest_link(class, &cup(), &Point3::from(p)).unwrap();
        assert!(touches_handle(i), "{p:?} went to link {i}");
    }
    // The body opposite the handle and the base belong to the axis link.
    for p in [[-0.04, 0.0, 0.05], [0.0, -0.04, 0.05], [-0.02, 0.0, 0.0]] {
        let (i, d) = nearest_link(class, &cup(), &Point3::from(p)).unwrap();
        assert!(!touches_handle(i), "{p:?} went to link {i}");
        assert!(d <= 0.04 + 1e-12);
    }
}
