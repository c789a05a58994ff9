//! The real RGB-D captures of `../shared/data/rgbd` as mask-less frames: `camera.json` (its
//! size and `K`), a 16-bit `depth.png` in millimetres and, where asked, `color.png`. The
//! camera sits at the world origin. Tests that use them skip where the data is absent.

use keygrasp::camera::{ColorImage, DepthImage, Frame, Intrinsics, Keypoint2d};
use keygrasp::geometry::Isometry3;
use std::path::{Path, PathBuf};

/// The shared capture `name` (e.g. `pcl_table_scene_mug`).
pub fn capture_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/rgbd")
        .join(name)
}

#[derive(serde::Deserialize)]
struct Camera {
    width: u32,
    height: u32,
    #[serde(rename = "K")]
    k: [[f64; 3]; 3],
}

/// The capture in `dir` as one frame without a mask, with `keypoints` as (name, u, v) at
/// full confidence; `None` (and a line saying so) where the capture is absent.
pub fn frame(dir: &Path, keypoints: &[(&str, f64, f64)], with_color: bool) -> Option<Frame> {
    if !dir.join("depth.png").exists() {
        eprintln!("skipping: {} not found", dir.display());
        return None;
    }
    let camera: Camera =
        serde_json::from_str(&std::fs::read_to_string(dir.join("camera.json")).unwrap()).unwrap();
    let raw = image::open(dir.join("depth.png")).unwrap().to_luma16();
    let color = with_color.then(|| {
        let rgb = image::open(dir.join("color.png")).unwrap().to_rgb8();
        ColorImage::new(camera.width, camera.height, rgb.into_raw()).unwrap()
    });
    Some(Frame {
        intrinsics: Intrinsics {
            width: camera.width,
            height: camera.height,
            fx: camera.k[0][0],
            fy: camera.k[1][1],
            cx: camera.k[0][2],
            cy: camera.k[1][2],
        },
        depth: DepthImage::from_u16(camera.width, camera.height, raw.as_raw(), 0.001).unwrap(),
        mask: None,
        color,
        world_from_camera: Isometry3::identity(),
        keypoints_2d: keypoints
            .iter()
            .map(|&(name, u, v)| Keypoint2d {
                name: name.into(),
                u,
                v,
                confidence: 1.0,
            })
            .collect(),
    })
}
