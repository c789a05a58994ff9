//! Captures that are well-formed but absurd are refused with an error naming the field, and
//! no file a capture names may resolve (through a symlink) outside its directory.

use keygrasp::camera::{DepthImage, Frame, Intrinsics, Keypoint2d, Mask};
use keygrasp::capture::{Capture, CaptureError};
use keygrasp::geometry::{pose_from_parts, Plane, Point3, Vector3};
use std::collections::BTreeMap;
use std::path::Path;

const W: u32 = 16;
const H: u32 = 12;

fn capture() -> Capture {
    let n = (W * H) as usize;
    let frame = Frame {
        intrinsics: Intrinsics {
            width: W,
            height: H,
            fx: 20.0,
            fy: 21.0,
            cx: 7.5,
            cy: 5.5,
        },
        depth: DepthImage::from_f32_m(W, H, vec![0.45; n]).unwrap(),
        mask: Some(Mask::new(W, H, (0..n).map(|i| i % 3 == 0).collect()).unwrap()),
        color: None,
        world_from_camera: pose_from_parts([0.1, -0.2, 0.45], [0.0, 0.6, 0.0, 0.8]).unwrap(),
        keypoints_2d: vec![Keypoint2d {
            name: "top".into(),
            u: 3.25,
            v: 4.5,
            confidence: 0.75,
        }],
    };
    let mut keypoints_3d = BTreeMap::new();
    keypoints_3d.insert("top".to_string(), Point3::new(0.01, 0.02, 0.1));
    Capture {
        object_class: "cup".into(),
        frames: vec![frame.clone(), frame],
        table: Plane::new(Vector3::z(), 0.0),
        keypoints_3d,
        ground_truth: None,
    }
}

fn saved() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    capture().save(dir.path()).unwrap();
    dir
}

/// Loads a capture whose capture.json was changed by `edit`; returns the field named.
fn refused_field(edit: impl Fn(&mut serde_json::Value)) -> (String, String) {
    let dir = saved();
    let json_path = dir.path().join("capture.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    edit(&mut json);
    std::fs::write(&json_path, serde_json::to_string(&json).unwrap()).unwrap();
    match Capture::load(dir.path()) {
        Err(CaptureError::Field { field, why, .. }) => (field, why),
        other => panic!("expected a field error, got {other:?}"),
    }
}

#[test]
fn the_unedited_capture_loads() {
    let dir = saved();
    assert_eq!(Capture::load(dir.path()).unwrap().frames.len(), 2);
}

#[test]
fn focal_length_of_1e_minus_300_is_refused() {
    let (field, why) = refused_field(|j| j["frames"][0]["intrinsics"]["fx"] = 1e-300.into());
    assert_eq!(field, "frames[0].intrinsics.fx", "{why}");
    assert!(why.contains("focal length"), "{why}");
}

#[test]
fn focal_length_of_1e308_is_refused() {
    let (field, _) = refused_field(|j| j["frames"][1]["intrinsics"]["fy"] = 1e308.into());
    assert_eq!(field, "frames[1].intrinsics.fy");
}

#[test]
fn principal_point_far_outside_the_image_is_refused() {
    let (field, _) = refused_field(|j| j["frames"][0]["intrinsics"]["cx"] = 1e9.into());
    assert_eq!(field, "frames[0].intrinsics.cx");
}

#[test]
fn camera_translations_of_plus_and_minus_1e308_are_refused() {
    for value in [1e308, -1e308] {
        let (field, why) =
            refused_field(|j| j["frames"][1]["world_from_camera"]["translation"][2] = value.into());
        assert_eq!(field, "frames[1].world_from_camera.translation", "{why}");
        assert!(why.contains("100 m"), "{why}");
    }
}

#[test]
fn table_offsets_of_plus_and_minus_1e308_are_refused() {
    for value in [1e308, -1e308] {
        let (field, _) = refused_field(|j| j["table"]["offset"] = value.into());
        assert_eq!(field, "table.offset");
    }
}

#[test]
fn keypoints_3d_at_1e308_are_refused() {
    let (field, _) =
        refused_field(|j| j["keypoints_3d"]["top"] = serde_json::json!([0.0, 1e308, 0.0]));
    assert_eq!(field, "keypoints_3d.top");
}

#[test]
fn keypoint_u_of_plus_and_minus_1e308_is_refused() {
    for value in [1e308, -1e308] {
        let (field, why) = refused_field(|j| j["frames"][0]["keypoints_2d"][0]["u"] = value.into());
        assert_eq!(field, "frames[0].keypoints_2d[0].u", "{why}");
    }
    let (field, _) = refused_field(|j| j["frames"][1]["keypoints_2d"][0]["v"] = (-1e6).into());
    assert_eq!(field, "frames[1].keypoints_2d[0].v");
}

#[test]
fn a_keypoint_just_outside_the_image_is_still_accepted() {
    let dir = saved();
    let json_path = dir.path().join("capture.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    json["frames"][0]["keypoints_2d"][0]["u"] = (-3.0).into();
    std::fs::write(&json_path, json.to_string()).unwrap();
    assert!(Capture::load(dir.path()).is_ok());
}

#[test]
fn absurd_depth_scale_is_refused() {
    let (field, _) = refused_field(|j| j["depth_scale"] = 1e300.into());
    assert_eq!(field, "depth_scale");
}

#[cfg(unix)]
fn replace_with_symlink(link: &Path, target: &Path) {
    std::fs::remove_file(link).unwrap();
    std::os::unix::fs::symlink(target, link).unwrap();
}

#[cfg(unix)]
#[test]
fn an_image_symlinked_outside_the_capture_is_refused() {
    let outside = tempfile::tempdir().unwrap();
    let dir = saved();
    let depth = dir.path().join("frames/000-depth.png");
    let secret = outside.path().join("secret.png");
    std::fs::copy(&depth, &secret).unwrap();
    replace_with_symlink(&depth, &secret);
    match Capture::load(dir.path()) {
        Err(CaptureError::Field { field, why, .. }) => {
            assert_eq!(field, "frames[0].depth");
            assert!(why.contains("outside the capture directory"), "{why}");
        }
        other => panic!("a symlink out of the capture was followed: {other:?}"),
    }
    // A relative link climbing out is refused the same way.
    assert_eq!(outside.path().parent(), dir.path().parent());
    let mask = dir.path().join("frames/001-mask.png");
    let rel = Path::new("../..")
        .join(outside.path().file_name().unwrap())
        .join("secret.png");
    std::fs::remove_file(&depth).unwrap();
    std::fs::copy(&secret, &depth).unwrap();
    replace_with_symlink(&mask, &rel);
    let err = Capture::load(dir.path()).unwrap_err();
    assert!(err.to_string().contains("frames[1].mask"), "{err}");
}

#[cfg(unix)]
#[test]
fn a_capture_json_symlinked_outside_is_refused() {
    let outside = tempfile::tempdir().unwrap();
    let dir = saved();
    let json = dir.path().join("capture.json");
    let elsewhere = outside.path().join("capture.json");
    std::fs::copy(&json, &elsewhere).unwrap();
    replace_with_symlink(&json, &elsewhere);
    let err = Capture::load(dir.path()).unwrap_err();
    assert!(
        err.to_string().contains("outside the capture directory"),
        "{err}"
    );
}

#[cfg(unix)]
#[test]
fn symlinks_that_stay_inside_are_followed() {
    let dir = saved();
    // An image linked to another file of the same capture.
    let mask1 = dir.path().join("frames/001-mask.png");
    replace_with_symlink(&mask1, Path::new("000-mask.png"));
    // And the capture directory itself reached through a symlink.
    let links = tempfile::tempdir().unwrap();
    let alias = links.path().join("alias");
    std::os::unix::fs::symlink(dir.path(), &alias).unwrap();
    assert_eq!(Capture::load(&alias).unwrap().frames.len(), 2);
}
