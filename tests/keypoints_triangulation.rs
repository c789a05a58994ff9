//! Triangulation from four views like sim's `camera_poses` (0.45 m away, looking down at the
//! object from four sides), with observations made by projecting known points ourselves.

use keygrasp::camera::{DepthImage, Frame, Intrinsics, Keypoint2d};
use keygrasp::geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use keygrasp::keypoints::{triangulate, Keypoints3d, TriangulationConfig};
use nalgebra::{Matrix3, Rotation3, Translation3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Camera optical frame at `eye` looking at `target`: z forward, x right, y down (world z up).
fn look_at(eye: Point3, target: Point3) -> Isometry3 {
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// Four wrist-camera poses 0.45 m from the target, 50° above the table, from four sides.
fn four_views(target: Point3) -> Vec<Isometry3> {
    let elevation = 50f64.to_radians();
    (0..4)
        .map(|i| {
            let azimuth = (20.0 + 90.0 * i as f64).to_radians();
            let dir = Vector3::new(
                elevation.cos() * azimuth.cos(),
                elevation.cos() * azimuth.sin(),
                elevation.sin(),
            );
            look_at(target + dir * 0.45, target)
        })
        .collect()
}

fn cup_keypoints() -> Keypoints3d {
    [
        ("top", Point3::new(0.0, 0.0, 0.10)),
        ("bottom", Point3::new(0.0, 0.0, 0.0)),
        ("handle", Point3::new(0.07, 0.0, 0.055)),
    ]
    .into_iter()
    .map(|(n, p)| (n.to_string(), p))
    .collect()
}

fn names() -> Vec<String> {
    ["top", "bottom", "handle"].map(String::from).to_vec()
}

/// Frames whose detections are the projections of `truth` plus Gaussian pixel noise.
fn frames(truth: &Keypoints3d, poses: &[Isometry3], noise_px: f64, seed: u64) -> Vec<Frame> {
    let intrinsics = Intrinsics::d415_1280x720();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise_px.max(1e-12)).unwrap();
    poses
        .iter()
        .map(|pose| {
            let keypoints_2d = truth
                .iter()
                .filter_map(|(name, p)| {
                    let (u, v) = intrinsics.project(&(pose.inverse() * p))?;
                    Some(Keypoint2d {
                        name: name.clone(),
                        u: u + normal.sample(&mut rng) * (noise_px > 0.0) as u8 as f64,
                        v: v + normal.sample(&mut rng) * (noise_px > 0.0) as u8 as f64,
                        confidence: 0.9,
                    })
                })
                .collect();
            Frame {
                intrinsics,
                depth: DepthImage::from_f32_m(
                    intrinsics.width,
                    intrinsics.height,
                    vec![0.0; intrinsics.pixel_count()],
                )
                .unwrap(),
                mask: None,
                color: None,
                world_from_camera: *pose,
                keypoints_2d,
            }
        })
        .collect()
}

fn error_mm(result: &Keypoints3d, truth: &Keypoints3d, name: &str) -> f64 {
    (result[name] - truth[name]).norm() * 1000.0
}

#[test]
fn one_pixel_noise_over_four_views_stays_within_two_millimetres() {
    let truth = cup_keypoints();
    let poses = four_views(Point3::new(0.0, 0.0, 0.05));
    let config = TriangulationConfig::default();
    let mut worst_mm: f64 = 0.0;
    let mut sum_mm = 0.0;
    let mut count = 0.0;
    for seed in 0..30 {
        let result = triangulate(
            &frames(&truth, &poses, 1.0, seed),
            &names(),
            &Keypoints3d::new(),
            &config,
        );
        assert!(result.missing.is_empty(), "seed {seed}: {result:?}");
        assert!(
            result.rejected.is_empty(),
            "seed {seed}: {:?}",
            result.rejected
        );
        for name in names() {
            let e = error_mm(&result.keypoints, &truth, &name);
            worst_mm = worst_mm.max(e);
            sum_mm += e;
            count += 1.0;
            let rms = result.rms_reprojection_px[&name];
            assert!(rms > 0.05 && rms < 3.0, "rms {rms} px");
            assert_eq!(result.inlier_frames[&name], vec![0, 1, 2, 3]);
        }
    }
    eprintln!(
        "1 px noise, 4 views, 30 seeds: mean error {:.3} mm, worst {worst_mm:.3} mm",
        sum_mm / count
    );
    // The predicted standard deviations for this geometry are 0.27/0.27/0.41 mm (x/y/z); the
    // worst of 90 draws (seed 9, `bottom`, whose v noise is +1.5…+2.9 px in all four views)
    // is close to 2 mm because a common bias in v maps straight into z.
    assert!(worst_mm < 2.0, "worst error {worst_mm:.3} mm");
    assert!(sum_mm / count < 0.7, "mean error {:.3} mm", sum_mm / count);
}

#[test]
fn noise_free_observations_are_recovered_exactly() {
    let truth = cup_keypoints();
    let poses = four_views(Point3::new(0.0, 0.0, 0.05));
    let result = triangulate(
        &frames(&truth, &poses, 0.0, 0),
        &names(),
        &Keypoints3d::new(),
        &TriangulationConfig::default(),
    );
    for name in names() {
        assert!(error_mm(&result.keypoints, &truth, &name) < 1e-4);
        assert!(result.rms_reprojection_px[&name] < 1e-4);
    }
}

#[test]
fn a_forty_pixel_outlier_is_rejected_and_the_point_stays_accurate() {
    let truth = cup_keypoints();
    let poses = four_views(Point3::new(0.0, 0.0, 0.05));
    for seed in 0..10 {
        let mut views = frames(&truth, &poses, 1.0, 100 + seed);
        let bad_frame = (seed % 4) as usize;
        let detection = views[bad_frame]
            .keypoints_2d
            .iter_mut()
            .find(|k| k.name == "handle")
            .unwrap();
        detection.u += 40.0 * 0.8;
        detection.v -= 40.0 * 0.6;
        let result = triangulate(
            &views,
            &names(),
            &Keypoints3d::new(),
            &TriangulationConfig::default(),
        );
        assert_eq!(
            result.rejected,
            vec![("handle".to_string(), bad_frame)],
            "seed {seed}"
        );
        let e = error_mm(&result.keypoints, &truth, "handle");
        assert!(e < 2.0, "seed {seed}: handle off by {e:.3} mm");
        assert_eq!(result.inlier_frames["handle"].len(), 3);
        assert!(result.rms_reprojection_px["handle"] < 3.0);
    }
}

#[test]
fn a_keypoint_seen_once_is_missing_not_guessed() {
    let truth = cup_keypoints();
    let poses = four_views(Point3::new(0.0, 0.0, 0.05));
    let mut views = frames(&truth, &poses, 1.0, 7);
    for frame in &mut views[1..] {
        frame.keypoints_2d.retain(|k| k.name != "handle");
    }
    // "bottom" is only seen with a confidence below the threshold everywhere.
    for frame in &mut views {
        for k in &mut frame.keypoints_2d {
            if k.name == "bottom" {
                k.confidence = 0.01;
            }
        }
    }
    let result = triangulate(
        &views,
        &names(),
        &Keypoints3d::new(),
        &TriangulationConfig::default(),
    );
    assert_eq!(
        result.missing,
        vec!["bottom".to_string(), "handle".to_string()]
    );
    assert!(!result.keypoints.contains_key("handle"));
    assert!(result.missing_reason["handle"].contains("1 usable view"));
    assert!(result.missing_reason["bottom"].contains("0 usable view"));
    assert!(error_mm(&result.keypoints, &truth, "top") < 2.0);
}

#[test]
fn given_3d_keypoints_are_used_as_they_are() {
    let truth = cup_keypoints();
    let poses = four_views(Point3::new(0.0, 0.0, 0.05));
    let mut views = frames(&truth, &poses, 1.0, 3);
    for frame in &mut views {
        frame.keypoints_2d.retain(|k| k.name != "handle");
    }
    let given: Keypoints3d = [("handle".to_string(), Point3::new(0.071, 0.001, 0.054))].into();
    let result = triangulate(&views, &names(), &given, &TriangulationConfig::default());
    assert!(result.missing.is_empty());
    assert_eq!(result.keypoints["handle"], given["handle"]);
    assert!(!result.rms_reprojection_px.contains_key("handle"));
    // A non-finite given keypoint is not used; with no 2-D detections it is missing.
    let nan: Keypoints3d = [("handle".to_string(), Point3::new(f64::NAN, 0.0, 0.0))].into();
    let result = triangulate(&views, &names(), &nan, &TriangulationConfig::default());
    assert_eq!(result.missing, vec!["handle".to_string()]);
    assert!(result.missing_reason["handle"].contains("not finite"));
}

#[test]
fn views_without_parallax_do_not_fix_depth() {
    let truth = cup_keypoints();
    let eye = Point3::new(0.3, 0.0, 0.35);
    let target = Point3::new(0.0, 0.0, 0.05);
    // Two cameras 2 mm apart: rays to the keypoints differ by well under 1°.
    let poses = vec![
        look_at(eye, target),
        look_at(eye + Vector3::new(0.0, 0.002, 0.0), target),
    ];
    let result = triangulate(
        &frames(&truth, &poses, 0.0, 0),
        &names(),
        &Keypoints3d::new(),
        &TriangulationConfig::default(),
    );
    assert_eq!(result.missing.len(), 3);
    assert!(
        result.missing_reason["top"].contains("parallax"),
        "{:?}",
        result.missing_reason
    );
}

#[test]
fn a_point_behind_the_cameras_is_not_accepted() {
    // Detections consistent only with a point behind both cameras (cheirality).
    let intrinsics = Intrinsics::d415_1280x720();
    let target = Point3::new(0.0, 0.0, 0.05);
    let poses = four_views(target)[..2].to_vec();
    let behind = Point3::new(0.0, 0.0, 1.2);
    let mut views = frames(&Keypoints3d::new(), &poses, 0.0, 0);
    for (frame, pose) in views.iter_mut().zip(&poses) {
        let p = pose.inverse() * behind;
        assert!(p.z < 0.0);
        frame.keypoints_2d.push(Keypoint2d {
            name: "top".into(),
            u: intrinsics.fx * p.x / p.z + intrinsics.cx,
            v: intrinsics.fy * p.y / p.z + intrinsics.cy,
            confidence: 1.0,
        });
    }
    let result = triangulate(
        &views,
        &["top".to_string()],
        &Keypoints3d::new(),
        &TriangulationConfig::default(),
    );
    assert_eq!(result.missing, vec!["top".to_string()]);
    if let Some(p) = result.keypoints.get("top") {
        panic!("accepted a point at {p:?}");
    }
}

#[test]
fn two_outliers_among_six_views_are_both_rejected() {
    let truth = cup_keypoints();
    let target = Point3::new(0.0, 0.0, 0.05);
    let mut poses = four_views(target);
    poses.push(look_at(Point3::new(0.1, 0.2, 0.42), target));
    poses.push(look_at(Point3::new(-0.25, 0.05, 0.38), target));
    let mut views = frames(&truth, &poses, 1.0, 42);
    for (frame, (du, dv)) in [(1usize, (35.0, 20.0)), (4, (-30.0, 45.0))] {
        let k = views[frame]
            .keypoints_2d
            .iter_mut()
            .find(|k| k.name == "top")
            .unwrap();
        k.u += du;
        k.v += dv;
    }
    let result = triangulate(
        &views,
        &names(),
        &Keypoints3d::new(),
        &TriangulationConfig::default(),
    );
    assert_eq!(
        result.rejected,
        vec![("top".to_string(), 1), ("top".to_string(), 4)]
    );
    assert_eq!(result.inlier_frames["top"], vec![0, 2, 3, 5]);
    assert!(error_mm(&result.keypoints, &truth, "top") < 2.0);
}

#[test]
fn confidence_weights_the_reprojection_error() {
    // One view is 2.5 px off (not an outlier). At confidence 0.1 it pulls the point less
    // than at 0.9.
    let truth = cup_keypoints();
    let poses = four_views(Point3::new(0.0, 0.0, 0.05));
    let error_with = |confidence: f64| {
        let mut views = frames(&truth, &poses, 0.0, 0);
        let k = views[2]
            .keypoints_2d
            .iter_mut()
            .find(|k| k.name == "handle")
            .unwrap();
        k.u += 2.5;
        k.confidence = confidence;
        let result = triangulate(
            &views,
            &names(),
            &Keypoints3d::new(),
            &TriangulationConfig::default(),
        );
        assert!(result.rejected.is_empty());
        error_mm(&result.keypoints, &truth, "handle")
    };
    let (low, high) = (error_with(0.1), error_with(0.9));
    eprintln!("2.5 px bias in one view: {low:.4} mm at confidence 0.1, {high:.4} mm at 0.9");
    assert!(
        high > 0.05,
        "the biased view should move the point ({high} mm)"
    );
    assert!(low < 0.35 * high, "{low} vs {high}");
}
