//! The keygrasp-capture/1 directory format: round trip, and every bad input gives an error
//! that names the file and the field (never a panic).

use keygrasp::camera::{ColorImage, DepthImage, Frame, Intrinsics, Keypoint2d, Mask};
use keygrasp::capture::{Capture, CaptureError, GroundTruth};
use keygrasp::geometry::{pose_from_parts, Plane, Point3, TriMesh, Vector3};
use keygrasp::sim::Part;
use std::collections::BTreeMap;
use std::path::Path;

const W: u32 = 16;
const H: u32 = 12;

fn intrinsics() -> Intrinsics {
    Intrinsics {
        width: W,
        height: H,
        fx: 20.0,
        fy: 21.0,
        cx: 7.5,
        cy: 5.5,
    }
}

fn frame(seed: u32) -> Frame {
    let n = (W * H) as usize;
    let depth_m: Vec<f32> = (0..n)
        .map(|i| {
            if i % 7 == 3 {
                0.0
            } else {
                0.4 + 0.0013 * ((i as u32 * 31 + seed) % 97) as f32
            }
        })
        .collect();
    let object: Vec<bool> = (0..n).map(|i| i % 5 == 0).collect();
    let rgb: Vec<u8> = (0..n * 3).map(|i| (i * 7 + seed as usize) as u8).collect();
    Frame {
        intrinsics: intrinsics(),
        depth: DepthImage::from_f32_m(W, H, depth_m).unwrap(),
        mask: Some(Mask::new(W, H, object).unwrap()),
        color: Some(ColorImage::new(W, H, rgb).unwrap()),
        world_from_camera: pose_from_parts([0.1, -0.2, 0.45], [0.0, 0.6, 0.0, 0.8]).unwrap(),
        keypoints_2d: vec![Keypoint2d {
            name: "top".into(),
            u: 3.25,
            v: 4.5,
            confidence: 0.75,
        }],
    }
}

fn cube_mesh() -> TriMesh {
    let mut v = Vec::new();
    for i in 0..8 {
        v.push(Point3::new(
            (i & 1) as f64 * 0.05,
            ((i >> 1) & 1) as f64 * 0.05,
            ((i >> 2) & 1) as f64 * 0.05,
        ));
    }
    let t = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    TriMesh::new(v, t).unwrap()
}

fn capture() -> Capture {
    let mut keypoints = BTreeMap::new();
    keypoints.insert("top".to_string(), Point3::new(0.0, 0.0, 0.1));
    let labels: Vec<String> = (0..12)
        .map(|t| if t < 2 { "base" } else { "body" }.to_string())
        .collect();
    Capture {
        object_class: "cup".into(),
        frames: vec![frame(0), frame(5)],
        table: Plane::new(Vector3::new(0.0, 0.0, 2.0), 0.02),
        keypoints_3d: keypoints.clone(),
        ground_truth: Some(GroundTruth {
            mesh: cube_mesh(),
            triangle_part: Some(labels),
            keypoints,
            parts: vec![
                Part {
                    name: "base".into(),
                    density_kg_m3: 2400.0,
                },
                Part {
                    name: "body".into(),
                    density_kg_m3: 1100.0,
                },
            ],
        }),
    }
}

#[test]
fn round_trip_keeps_frames_within_quantisation() {
    let dir = tempfile::tempdir().unwrap();
    let original = capture();
    original.save(dir.path()).unwrap();
    let back = Capture::load(dir.path()).unwrap();
    assert_eq!(back.object_class, "cup");
    assert_eq!(back.frames.len(), 2);
    for (a, b) in original.frames.iter().zip(&back.frames) {
        assert_eq!(a.intrinsics, b.intrinsics);
        assert_eq!(a.mask, b.mask);
        assert_eq!(a.color, b.color);
        assert_eq!(a.keypoints_2d, b.keypoints_2d);
        // 0.1 mm units: rounding error at most 0.05 mm; invalid pixels stay invalid.
        for (da, db) in a.depth.depth_m.iter().zip(&b.depth.depth_m) {
            if *da == 0.0 {
                assert_eq!(*db, 0.0);
            } else {
                assert!((da - db).abs() <= 0.5e-4 + 1e-7, "{da} vs {db}");
            }
        }
        let delta = a.world_from_camera.inverse() * b.world_from_camera;
        assert!(delta.translation.vector.norm() < 1e-12);
        assert!(delta.rotation.angle() < 1e-9);
    }
    let table = back.table.unwrap();
    assert!((table.normal.z - 1.0).abs() < 1e-12 && (table.offset_m - 0.01).abs() < 1e-12);
    assert_eq!(back.keypoints_3d, original.keypoints_3d);
    let gt = back.ground_truth.unwrap();
    let gt0 = original.ground_truth.unwrap();
    assert_eq!(gt.triangle_part, gt0.triangle_part);
    assert_eq!(gt.parts, gt0.parts);
    assert!(gt.mesh.is_closed());
    assert!((gt.mesh.signed_volume_m3() - 0.05f64.powi(3)).abs() < 1e-9);
}

/// Saves a good capture, lets `edit` break it, and returns the load error's text.
fn broken(edit: impl FnOnce(&Path, &mut serde_json::Value)) -> (CaptureError, String) {
    let dir = tempfile::tempdir().unwrap();
    capture().save(dir.path()).unwrap();
    let json_path = dir.path().join("capture.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    edit(dir.path(), &mut json);
    std::fs::write(&json_path, serde_json::to_string(&json).unwrap()).unwrap();
    let err = Capture::load(dir.path()).unwrap_err();
    let text = err.to_string();
    (err, text)
}

/// One way to break capture.json.
type Edit = Box<dyn Fn(&mut serde_json::Value)>;

#[test]
fn bad_json_fields_are_named() {
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "format",
            Box::new(|j| j["format"] = "keygrasp-capture/2".into()),
            "format",
        ),
        (
            "depth_scale",
            Box::new(|j| j["depth_scale"] = 0.0.into()),
            "depth_scale",
        ),
        (
            "no frames",
            Box::new(|j| j["frames"] = serde_json::json!([])),
            "`frames`",
        ),
        (
            "fx",
            Box::new(|j| j["frames"][1]["intrinsics"]["fx"] = (-3.0).into()),
            "frames[1].intrinsics",
        ),
        (
            "width",
            Box::new(|j| j["frames"][0]["intrinsics"]["width"] = 0.into()),
            "frames[0].intrinsics",
        ),
        (
            "size",
            Box::new(|j| j["frames"][0]["intrinsics"]["width"] = 17.into()),
            "frames[0].depth",
        ),
        (
            "quaternion",
            Box::new(|j| {
                j["frames"][1]["world_from_camera"]["rotation_xyzw"] =
                    serde_json::json!([0.0, 0.0, 0.0, 2.0])
            }),
            "frames[1].world_from_camera",
        ),
        (
            "keypoint",
            Box::new(|j| j["frames"][0]["keypoints_2d"][0]["confidence"] = 1.5.into()),
            "frames[0].keypoints_2d",
        ),
        (
            "table",
            Box::new(|j| j["table"]["normal"] = serde_json::json!([0, 0, 0])),
            "table",
        ),
        (
            "escape",
            Box::new(|j| j["frames"][0]["depth"] = "../elsewhere.png".into()),
            "frames[0].depth",
        ),
        (
            "density",
            Box::new(|j| j["ground_truth"]["parts"][0]["density_kg_m3"] = (-1.0).into()),
            "ground_truth.parts[0].density_kg_m3",
        ),
        (
            "missing density",
            Box::new(|j| {
                j["ground_truth"]["parts"] =
                    serde_json::json!([{"name": "body", "density_kg_m3": 1000.0}])
            }),
            "ground_truth.parts",
        ),
        (
            "keypoints_3d",
            Box::new(|j| j["keypoints_3d"]["top"] = serde_json::json!([0.0, 1.0])),
            "capture.json",
        ),
        (
            "no class",
            Box::new(|j| j["object_class"] = "".into()),
            "object_class",
        ),
    ];
    for (name, edit, expected) in cases {
        let (_, text) = broken(|_, j| edit(j));
        assert!(
            text.contains(expected),
            "{name}: {text:?} lacks {expected:?}"
        );
    }
}

#[test]
fn nan_pose_is_rejected_naming_the_file() {
    // JSON has no NaN literal: a writer that emits one (as Python's json does) produces a
    // file serde refuses, and the error must still name capture.json and the position.
    let dir = tempfile::tempdir().unwrap();
    capture().save(dir.path()).unwrap();
    let json_path = dir.path().join("capture.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    json["frames"][0]["world_from_camera"]["translation"][0] = "NAN_HERE".into();
    let text = serde_json::to_string(&json)
        .unwrap()
        .replace("\"NAN_HERE\"", "NaN");
    std::fs::write(&json_path, text).unwrap();
    let err = Capture::load(dir.path()).unwrap_err();
    assert!(matches!(err, CaptureError::Json { .. }), "{err}");
    assert!(err.to_string().contains("capture.json"), "{err}");
}

#[test]
fn bad_files_are_named() {
    let (err, text) =
        broken(|dir, _| std::fs::remove_file(dir.join("frames/001-mask.png")).unwrap());
    assert!(
        matches!(err, CaptureError::Io { .. }) && text.contains("001-mask.png"),
        "{text}"
    );

    let (_, text) =
        broken(|dir, _| std::fs::write(dir.join("frames/000-depth.png"), b"not a png").unwrap());
    assert!(
        text.contains("000-depth.png") && text.contains("frames[0].depth"),
        "{text}"
    );

    // An 8-bit depth image would be silently wrong by a factor of 256: refused.
    let (_, text) = broken(|dir, _| {
        let img = image::GrayImage::new(W, H);
        img.save(dir.join("frames/000-depth.png")).unwrap();
    });
    assert!(text.contains("16-bit"), "{text}");

    let (_, text) = broken(|dir, _| {
        let img = image::GrayImage::new(W, H);
        img.save(dir.join("frames/001-mask.png")).unwrap();
    });
    assert!(
        text.contains("frames[1].mask") && text.contains("empty"),
        "{text}"
    );

    let (_, text) = broken(|dir, _| {
        let img = image::GrayImage::from_pixel(W + 1, H, image::Luma([255]));
        img.save(dir.join("frames/000-mask.png")).unwrap();
    });
    assert!(
        text.contains("17×12") && text.contains("frames[0].mask"),
        "{text}"
    );

    let (err, text) = broken(|dir, _| std::fs::write(dir.join("gt.ply"), b"ply\nbroken").unwrap());
    assert!(
        matches!(err, CaptureError::Mesh(_)) && text.contains("gt.ply"),
        "{text}"
    );

    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("capture.json"), b"{\"format\": ").unwrap();
    let err = Capture::load(dir.path()).unwrap_err();
    assert!(matches!(err, CaptureError::Json { .. }));
    assert!(err.to_string().contains("capture.json"));

    let err = Capture::load(&dir.path().join("nowhere")).unwrap_err();
    assert!(matches!(err, CaptureError::Io { .. }));
}

#[test]
fn minimal_capture_from_another_tool_loads() {
    // Only the required fields, as issue 2's example minus the optional ones.
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("frames")).unwrap();
    let depth =
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(W, H, image::Luma([450]));
    depth.save(dir.path().join("frames/a.png")).unwrap();
    let json = serde_json::json!({
        "format": "keygrasp-capture/1",
        "object_class": "hammer",
        "depth_scale": 0.001,
        "frames": [{"depth": "frames/a.png",
                    "intrinsics": {"width": W, "height": H, "fx": 20.0, "fy": 20.0, "cx": 7.5, "cy": 5.5},
                    "world_from_camera": {"translation": [0.0, 0.0, 0.5], "rotation_xyzw": [1.0, 0.0, 0.0, 0.0]}}]
    });
    std::fs::write(dir.path().join("capture.json"), json.to_string()).unwrap();
    let capture = Capture::load(dir.path()).unwrap();
    let f = &capture.frames[0];
    assert!(f.mask.is_none() && f.color.is_none() && f.keypoints_2d.is_empty());
    assert!((f.depth.get_m(3, 3).unwrap() - 0.45).abs() < 1e-6);
    assert!(capture.table.is_none() && capture.ground_truth.is_none());
    // camera flipped about x looks down from 0.5 m: its optical axis is world −z
    let axis = f.world_from_camera.rotation * Vector3::z();
    assert!((axis.z + 1.0).abs() < 1e-12);
}
