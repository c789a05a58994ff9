//! Segmentation without a mask on real captures (`../shared/data/rgbd`): PCL's scene of a
//! milk carton, a bleach bottle and a detergent bottle on a carpet, which has no class of
//! ours. 2-D points placed by hand on one object (looking at `color.png` with a 40-pixel
//! grid) select it and leave the others out. Skips where the shared data is absent.

mod rgbd_common;

use keygrasp::camera::Frame;
use keygrasp::segment::{segment_frame, SegmentConfig, SegmentError};

/// The scene as one mask-less frame in the camera's own frame, or `None` without the data.
fn scene(keypoints: &[(&str, f64, f64)]) -> Option<Frame> {
    rgbd_common::frame(
        &rgbd_common::capture_dir("pcl_milk_cartoon_clorox"),
        keypoints,
        false,
    )
}

/// The boxes (columns, rows) that hold each object in `color.png`, placed by hand.
const CARTON: [u32; 4] = [228, 335, 55, 235];
const BLEACH: [u32; 4] = [395, 505, 60, 265];
const DETERGENT: [u32; 4] = [80, 205, 125, 305];

/// Mask pixels inside `area`.
fn inside(frame_mask: &keygrasp::camera::Mask, area: [u32; 4]) -> usize {
    let mut n = 0;
    for y in area[2]..area[3] {
        for x in area[0]..area[1] {
            n += frame_mask.is_object(x, y) as usize;
        }
    }
    n
}

fn total(mask: &keygrasp::camera::Mask) -> usize {
    mask.object.iter().filter(|&&b| b).count()
}

#[test]
fn points_on_the_carton_select_it_and_leave_the_bottles_out() {
    let Some(frame) = scene(&[
        ("a", 280.0, 150.0),
        ("b", 265.0, 205.0),
        ("c", 300.0, 110.0),
    ]) else {
        return;
    };
    let s = segment_frame(&frame, &SegmentConfig::default()).unwrap();
    let (n, on_carton) = (total(&s.mask), inside(&s.mask, CARTON));
    println!(
        "carton: {} clusters, chosen {} with {} px ({}), {} of them in the carton's box; table rms {:.1} mm over {} points",
        s.clusters.len(),
        s.chosen,
        s.pixel_count(),
        s.reason,
        on_carton,
        s.table_in_camera.rms_m * 1e3,
        s.table_in_camera.inliers
    );
    assert_eq!(n, s.pixel_count());
    assert!(n > 3000, "the carton has only {n} pixels");
    assert!(
        on_carton as f64 >= 0.98 * n as f64,
        "{on_carton} of {n} in the carton's box"
    );
    assert_eq!(inside(&s.mask, BLEACH), 0);
    assert_eq!(inside(&s.mask, DETERGENT), 0);
    assert!(s.reason.contains("a, b, c"), "{}", s.reason);
}

#[test]
fn points_on_the_bleach_select_it_and_leave_the_carton_out() {
    let Some(frame) = scene(&[("cap", 445.0, 95.0), ("label", 450.0, 210.0)]) else {
        return;
    };
    let s = segment_frame(&frame, &SegmentConfig::default()).unwrap();
    let (n, on_bleach) = (total(&s.mask), inside(&s.mask, BLEACH));
    println!("bleach: {} px, {} in its box", n, on_bleach);
    assert!(n > 3000, "the bleach has only {n} pixels");
    assert!(
        on_bleach as f64 >= 0.98 * n as f64,
        "{on_bleach} of {n} in the bleach's box"
    );
    assert_eq!(inside(&s.mask, CARTON), 0);
    assert_eq!(inside(&s.mask, DETERGENT), 0);
}

#[test]
fn points_on_two_objects_are_refused_not_guessed() {
    let Some(frame) = scene(&[("a", 280.0, 150.0), ("b", 450.0, 210.0)]) else {
        return;
    };
    let err = segment_frame(&frame, &SegmentConfig::default()).unwrap_err();
    println!("{err}");
    assert!(
        matches!(
            err,
            SegmentError::KeypointsOnSeveralClusters { count: 2, .. }
        ),
        "{err}"
    );
    let text = err.to_string();
    assert!(
        text.contains("a on cluster") && text.contains("b on cluster"),
        "{text}"
    );
}

#[test]
fn without_points_the_object_nearest_the_centre_is_taken() {
    let Some(frame) = scene(&[]) else {
        return;
    };
    let s = segment_frame(&frame, &SegmentConfig::default()).unwrap();
    let n = total(&s.mask);
    println!("no keypoints: {} px, {}", n, s.reason);
    assert!(inside(&s.mask, CARTON) as f64 >= 0.98 * n as f64);
    assert!(
        s.reason.contains("nearest the image centre"),
        "{}",
        s.reason
    );
}

#[test]
fn points_off_every_object_are_an_error() {
    let Some(frame) = scene(&[("floor", 320.0, 330.0)]) else {
        return;
    };
    let err = segment_frame(&frame, &SegmentConfig::default()).unwrap_err();
    assert!(
        matches!(err, SegmentError::KeypointsOnNoCluster(_)),
        "{err}"
    );
}

#[test]
fn a_frame_of_one_flat_plane_has_nothing_above_it() {
    let Some(mut frame) = scene(&[]) else {
        return;
    };
    // Keep only the carpet's lower rows, where no object stands.
    let width = frame.intrinsics.width as usize;
    for (i, d) in frame.depth.depth_m.iter_mut().enumerate() {
        if i / width < 320 {
            *d = f32::NAN;
        }
    }
    let err = segment_frame(&frame, &SegmentConfig::default()).unwrap_err();
    assert!(matches!(err, SegmentError::NothingAbove(_)), "{err}");
}
