//! One synthetic scene as the evaluation and the tests use it: an instance, uniformly
//! scaled, turned about z, standing on the table at the world origin, seen from the four
//! predefined views (sec. III-D; backed off for long objects so the whole object is in
//! view, as a robot would), kept in memory as a [`Capture`] with ground truth.

use super::render::{camera_poses_at, RenderConfig, Renderer, VIEW_DISTANCE_M};
use super::{make_instance, SimError, SimObject};
use crate::camera::Intrinsics;
use crate::capture::{Capture, GroundTruth};
use crate::geometry::{Isometry3, Plane, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// What to render.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSpec {
    /// Object class.
    pub class: String,
    /// Instance of the class.
    pub instance: u32,
    /// Seed of every random draw (depth and keypoint noise).
    pub seed: u64,
    /// Rotation of the object about the world z axis, radians.
    pub yaw_rad: f64,
    /// Uniform scale applied about the object origin (1 = as built).
    pub scale: f64,
}

/// A rendered scene: the object in the world frame and its capture (with ground truth).
#[derive(Debug, Clone)]
pub struct Scene {
    /// The object, world frame.
    pub object: SimObject,
    /// The four views, table plane and ground truth.
    pub capture: Capture,
}

/// Smallest and largest scale a scene accepts: beyond these the objects leave the views or
/// stop being graspable, which is a caller's mistake rather than a scene.
const SCALE_RANGE: (f64, f64) = (0.25, 4.0);

/// The four views, backed off from [`VIEW_DISTANCE_M`] in 25 mm steps (up to 0.8 m) until
/// the object's vertices (a subsample of at most ~4000) project inside every image with a
/// 3 % margin.
fn framing_poses(target: &Point3, object: &SimObject, k: &Intrinsics) -> [Isometry3; 4] {
    let step = (object.mesh.vertices.len() / 4000).max(1);
    let fits = |poses: &[Isometry3; 4]| {
        poses.iter().all(|pose| {
            let camera_from_world = pose.inverse();
            object.mesh.vertices.iter().step_by(step).all(|v| {
                k.project(&(camera_from_world * v)).is_some_and(|(u, v)| {
                    let (mu, mv) = (0.03 * k.width as f64, 0.03 * k.height as f64);
                    u >= mu && v >= mv && u <= k.width as f64 - mu && v <= k.height as f64 - mv
                })
            })
        })
    };
    let mut distance_m = VIEW_DISTANCE_M;
    let mut poses = camera_poses_at(target, distance_m);
    while !fits(&poses) && distance_m < 0.8 {
        distance_m += 0.025;
        poses = camera_poses_at(target, distance_m);
    }
    poses
}

/// Largest image a scene renders (4096 × 4096): four such frames already take ~1 GB.
const MAX_PIXELS: usize = 4096 * 4096;

/// Builds and renders the scene of `spec`; deterministic for `spec.seed`.
pub fn render_scene(spec: &SceneSpec, config: &RenderConfig) -> Result<Scene, SimError> {
    let object = make_instance(&spec.class, spec.instance)?;
    render_object_scene(&object, spec, config)
}

/// Renders `object` (given in its own frame: resting on z = 0) as the scene of `spec`
/// would render its instance: scaled, turned by the yaw, seen from the four views with the
/// spec's seed. `spec.class` and `spec.instance` are not used; a scanned object
/// (`sim::ycb`) goes through here.
pub fn render_object_scene(
    object: &SimObject,
    spec: &SceneSpec,
    config: &RenderConfig,
) -> Result<Scene, SimError> {
    if !(spec.scale.is_finite() && spec.scale >= SCALE_RANGE.0 && spec.scale <= SCALE_RANGE.1) {
        return Err(SimError::BadParameter(format!(
            "scale {} is outside [{}, {}]",
            spec.scale, SCALE_RANGE.0, SCALE_RANGE.1
        )));
    }
    if !spec.yaw_rad.is_finite() {
        return Err(SimError::BadParameter(format!(
            "yaw {} is not finite",
            spec.yaw_rad
        )));
    }
    config.intrinsics.validate()?;
    if config.intrinsics.pixel_count() > MAX_PIXELS {
        return Err(SimError::BadParameter(format!(
            "{}×{} images are larger than the {MAX_PIXELS} pixels a scene renders",
            config.intrinsics.width, config.intrinsics.height
        )));
    }
    if !(config.keypoint_noise_px.is_finite() && config.keypoint_noise_px >= 0.0) {
        return Err(SimError::BadParameter(format!(
            "keypoint noise {} px must be finite and non-negative",
            config.keypoint_noise_px
        )));
    }
    let table = Plane::table_z0();
    let world_from_object = Isometry3::rotation(Vector3::z() * spec.yaw_rad);
    let object = object.placed(&world_from_object, spec.scale);
    let (lo, hi) = object
        .mesh
        .bounds()
        .ok_or(crate::geometry::MeshError::Empty)?;
    let target = Point3::from((lo.coords + hi.coords) * 0.5);
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let seeds: [u64; 4] = std::array::from_fn(|_| rng.random());
    let poses = framing_poses(&target, &object, &config.intrinsics);
    let renderer = Renderer::new(&object, &table);
    let frames = (0..4)
        .into_par_iter()
        .map(|view| renderer.render(&poses[view], config, seeds[view]))
        .collect();
    let capture = Capture {
        object_class: object.class.clone(),
        frames,
        table: Some(table),
        keypoints_3d: BTreeMap::new(),
        ground_truth: Some(GroundTruth {
            mesh: object.mesh.clone(),
            triangle_part: Some(object.triangle_part_names()),
            keypoints: object.keypoints.clone(),
            parts: object.parts.clone(),
        }),
    };
    Ok(Scene { object, capture })
}
