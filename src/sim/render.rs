//! Ray-cast RGB-D rendering of a sim object on the table (sec. IV-A: D415 at 1280×720,
//! noise of eq. 7–9), and the paper's four predefined wrist-camera views (sec. III-D).
//!
//! Depth is the optical-axis z of the first hit (object through parry's BVH, the table
//! analytically). The noise σ comes from [`NoiseModel::variance_m2`] with the incidence
//! angle between the ray and the true surface normal; where that returns `None` (grazing,
//! beyond `max_incidence_rad`) the pixel is dropped (depth 0), with or without random noise:
//! `add_noise = false` removes the random error, not the sensor's dropout. The mask marks
//! pixels whose first hit is the object, dropped or not (segmentation works on colour).
//!
//! 2-D keypoints: the projection of each true keypoint with Gaussian pixel noise. A
//! keypoint is judged occluded when a ray to it hits something more than
//! `OCCLUSION_SLACK_M` in front of it (keypoints on a centre line lie inside the solid, so
//! the test must allow the part's own thickness); occluded ones get confidence 0.3 instead
//! of 0.9, as a detector still guesses them. Keypoints outside the image are omitted.
//!
//! Determinism: one seed is drawn from the caller's RNG per frame; each row then has its
//! own ChaCha8 stream, so the rayon-parallel result equals the sequential one.

use crate::camera::{ColorImage, DepthImage, Frame, Intrinsics, Keypoint2d, Mask, NoiseModel};
use crate::geometry::{Isometry3, Plane, Point3, UnitQuaternion, Vector3};
use nalgebra::{Matrix3, Rotation3, Translation3};
use parry3d_f64::query::{Ray, RayCast};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use super::SimObject;

/// Distance from the look-at target to each of the four cameras, metres.
pub const VIEW_DISTANCE_M: f64 = 0.45;
/// Elevation of the four cameras above the target's horizontal plane, radians. The paper's
/// "four predefined poses" are not given; at 55° the sides of a lying handle and of a cup
/// were seen at 55–70° incidence, where eq. 9 makes the depth several millimetres noisy and
/// the fused surface stopped above the handle's widest line, so no finger had an observed
/// surface to close on. At 35° the sides are seen at about 35–55°.
pub const VIEW_ELEVATION_RAD: f64 = 35.0 * std::f64::consts::PI / 180.0;
/// Rays longer than this see nothing (the D415's useful range), metres.
const MAX_RANGE_M: f64 = 3.0;
const OCCLUSION_SLACK_M: f64 = 0.015;
const VISIBLE_CONFIDENCE: f64 = 0.9;
const OCCLUDED_CONFIDENCE: f64 = 0.3;

/// How frames are rendered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderConfig {
    /// Camera intrinsics (the D415 at 1280×720 by default).
    pub intrinsics: Intrinsics,
    /// Depth noise model (eq. 7–9).
    pub noise: NoiseModel,
    /// Draw random depth error; grazing-angle dropout applies either way.
    pub add_noise: bool,
    /// Standard deviation of the 2-D keypoint pixel noise (0 = exact projections).
    pub keypoint_noise_px: f64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            intrinsics: Intrinsics::d415_1280x720(),
            noise: NoiseModel::d415(),
            add_noise: true,
            keypoint_noise_px: 1.0,
        }
    }
}

/// The four predefined views (`world_from_camera`, optical frame: z forward, y down): a
/// wrist camera [`VIEW_DISTANCE_M`] from `target`, [`VIEW_ELEVATION_RAD`] above it, at
/// azimuths 45°, 135°, 225° and 315° about the world z axis (the robot base at −x sees the
/// object between two of them), each looking at `target` with the image's x axis level.
pub fn camera_poses(target: &Point3) -> [Isometry3; 4] {
    camera_poses_at(target, VIEW_DISTANCE_M)
}

/// The four views of [`camera_poses`] at `distance_m` from `target` (the arm backs off for
/// long objects so they stay in view).
pub fn camera_poses_at(target: &Point3, distance_m: f64) -> [Isometry3; 4] {
    std::array::from_fn(|k| {
        let azimuth = std::f64::consts::FRAC_PI_4 + std::f64::consts::FRAC_PI_2 * k as f64;
        let (ce, se) = (VIEW_ELEVATION_RAD.cos(), VIEW_ELEVATION_RAD.sin());
        let eye = target + Vector3::new(ce * azimuth.cos(), ce * azimuth.sin(), se) * distance_m;
        look_at(&eye, target)
    })
}

/// The camera pose at `eye` looking at `target` with a level image x axis. `target` must
/// not be straight below or above `eye`.
pub(super) fn look_at(eye: &Point3, target: &Point3) -> Isometry3 {
    let forward = (target - eye).normalize();
    let right = forward.cross(&Vector3::z()).normalize();
    let down = forward.cross(&right);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// What a ray hit first.
#[derive(Clone, Copy)]
struct Hit {
    /// Ray parameter with the ray direction scaled to unit optical-axis z: the depth.
    depth_m: f64,
    /// True surface normal (unit).
    normal: Vector3,
    /// Part index of the object triangle, or `None` for the table.
    part: Option<u16>,
}

/// A sim object prepared for ray casting (its BVH is built once and reused for all views).
pub(super) struct Renderer<'a> {
    object: &'a SimObject,
    /// `None` when the mesh has no triangles: then only the table is seen.
    shape: Option<parry3d_f64::shape::TriMesh>,
    table: Plane,
}

impl<'a> Renderer<'a> {
    pub fn new(object: &'a SimObject, table: &Plane) -> Self {
        Renderer {
            object,
            shape: object.mesh.to_parry().ok(),
            table: *table,
        }
    }

    fn cast(&self, origin: &Point3, dir: &Vector3, object: bool) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let n = self.table.normal.into_inner();
        let towards = n.dot(dir);
        if towards < 0.0 {
            let t = (self.table.offset_m - n.dot(&origin.coords)) / towards;
            if t > 0.0 && t < MAX_RANGE_M {
                best = Some(Hit {
                    depth_m: t,
                    normal: n,
                    part: None,
                });
            }
        }
        if let (true, Some(shape)) = (object, &self.shape) {
            let limit = best.map_or(MAX_RANGE_M, |b| b.depth_m);
            let ray = Ray::new(*origin, *dir);
            if let Some(hit) = shape.cast_local_ray_and_get_normal(&ray, limit, true) {
                let triangles = self.object.mesh.triangles.len();
                let t = match hit.feature {
                    parry3d_f64::shape::FeatureId::Face(i) => i as usize % triangles,
                    _ => 0,
                };
                let normal = self.object.mesh.triangle_normal(t);
                let normal = if normal.norm() > 0.5 {
                    normal
                } else {
                    hit.normal
                };
                best = Some(Hit {
                    depth_m: hit.time_of_impact,
                    normal,
                    part: Some(self.object.triangle_part.get(t).copied().unwrap_or(0)),
                });
            }
        }
        best
    }

    /// Renders one view; see the module header for what is modelled.
    pub fn render(&self, world_from_camera: &Isometry3, config: &RenderConfig, seed: u64) -> Frame {
        let k = config.intrinsics;
        let (width, height) = (k.width as usize, k.height as usize);
        let eye = Point3::from(world_from_camera.translation.vector);
        let rotation = world_from_camera.rotation;
        let (u_range, v_range) = self.object_box(world_from_camera, &k);
        let rows: Vec<(Vec<f32>, Vec<bool>, Vec<u8>)> = (0..height)
            .into_par_iter()
            .map(|v| {
                let mut rng = ChaCha8Rng::seed_from_u64(row_seed(seed, v as u64));
                let mut depth = vec![0.0f32; width];
                let mut mask = vec![false; width];
                let mut rgb = vec![0u8; 3 * width];
                for u in 0..width {
                    let dir_camera =
                        Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
                    let dir = rotation * dir_camera;
                    let near_object = u_range.contains(&u) && v_range.contains(&v);
                    let Some(hit) = self.cast(&eye, &dir, near_object) else {
                        continue;
                    };
                    let unit = dir / dir.norm();
                    let cos_incidence = (-unit.dot(&hit.normal)).clamp(-1.0, 1.0);
                    mask[u] = hit.part.is_some();
                    let shade = shade(hit.part, cos_incidence.abs());
                    rgb[3 * u..3 * u + 3].copy_from_slice(&shade);
                    let incidence = cos_incidence.abs().acos();
                    let Some(variance) = config.noise.variance_m2(hit.depth_m, incidence) else {
                        continue;
                    };
                    let noise = if config.add_noise {
                        {
                            let e: f64 = StandardNormal.sample(&mut rng);
                            variance.sqrt() * e
                        }
                    } else {
                        0.0
                    };
                    depth[u] = (hit.depth_m + noise).max(0.0) as f32;
                }
                (depth, mask, rgb)
            })
            .collect();
        let mut depth_m = Vec::with_capacity(width * height);
        let mut object = Vec::with_capacity(width * height);
        let mut rgb = Vec::with_capacity(3 * width * height);
        for (d, m, c) in rows {
            depth_m.extend(d);
            object.extend(m);
            rgb.extend(c);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(row_seed(seed, u64::MAX));
        let keypoints_2d = self.keypoints(world_from_camera, config, &mut rng);
        Frame {
            intrinsics: k,
            depth: DepthImage {
                width: k.width,
                height: k.height,
                depth_m,
            },
            // Built directly: an object out of view gives an empty mask, which is still the
            // truth of this view (Mask::new would refuse it).
            mask: Some(Mask {
                width: k.width,
                height: k.height,
                object,
            }),
            color: Some(ColorImage {
                width: k.width,
                height: k.height,
                rgb,
            }),
            world_from_camera: *world_from_camera,
            keypoints_2d,
        }
    }

    /// Pixel ranges covering the object's projected bounding box (all pixels when a corner
    /// is behind the camera).
    fn object_box(
        &self,
        world_from_camera: &Isometry3,
        k: &Intrinsics,
    ) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let full = (0..k.width as usize, 0..k.height as usize);
        let Some((lo, hi)) = self.object.mesh.bounds() else {
            return (0..0, 0..0);
        };
        let camera_from_world = world_from_camera.inverse();
        let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for i in 0..8 {
            let corner = Point3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            let Some((u, v)) = k.project(&(camera_from_world * corner)) else {
                return full;
            };
            (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
        }
        let clamp = |x: f64, n: u32| x.clamp(0.0, n as f64) as usize;
        (
            clamp(u0.floor() - 1.0, k.width)..clamp(u1.ceil() + 2.0, k.width),
            clamp(v0.floor() - 1.0, k.height)..clamp(v1.ceil() + 2.0, k.height),
        )
    }

    fn keypoints(
        &self,
        world_from_camera: &Isometry3,
        config: &RenderConfig,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Keypoint2d> {
        let k = config.intrinsics;
        let camera_from_world = world_from_camera.inverse();
        let eye = Point3::from(world_from_camera.translation.vector);
        let mut out = Vec::new();
        for (name, point) in &self.object.keypoints {
            let in_camera = camera_from_world * point;
            let Some((u, v)) = k.project(&in_camera) else {
                continue;
            };
            let (du, dv): (f64, f64) = (StandardNormal.sample(rng), StandardNormal.sample(rng));
            let (u, v) = (
                u + du * config.keypoint_noise_px,
                v + dv * config.keypoint_noise_px,
            );
            let inside =
                u >= -0.5 && v >= -0.5 && u < k.width as f64 - 0.5 && v < k.height as f64 - 0.5;
            if !inside {
                continue;
            }
            // Same depth-scaled ray as the pixels, so `depth_m` compares with z directly.
            let dir = world_from_camera.rotation * (in_camera.coords / in_camera.z);
            let occluded = self
                .cast(&eye, &dir, true)
                .is_some_and(|hit| hit.depth_m < in_camera.z - OCCLUSION_SLACK_M);
            out.push(Keypoint2d {
                name: name.clone(),
                u,
                v,
                confidence: if occluded {
                    OCCLUDED_CONFIDENCE
                } else {
                    VISIBLE_CONFIDENCE
                },
            });
        }
        out
    }
}

fn row_seed(seed: u64, row: u64) -> u64 {
    // SplitMix64 finaliser: neighbouring rows get unrelated streams.
    let mut z = seed ^ row.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Lambert shading with a headlight, one base colour per part, a grey table.
fn shade(part: Option<u16>, cos_incidence: f64) -> [u8; 3] {
    const PALETTE: [[f64; 3]; 6] = [
        [200.0, 80.0, 60.0],
        [70.0, 130.0, 200.0],
        [90.0, 180.0, 90.0],
        [210.0, 180.0, 70.0],
        [160.0, 90.0, 190.0],
        [80.0, 190.0, 190.0],
    ];
    let base = match part {
        Some(p) => PALETTE[p as usize % PALETTE.len()],
        None => [150.0, 150.0, 145.0],
    };
    let light = 0.3 + 0.7 * cos_incidence;
    base.map(|c| (c * light).round().clamp(0.0, 255.0) as u8)
}

/// Renders one frame of `object_in_world` on `table` from `world_from_camera`.
/// Deterministic for the state of `rng`. An object without triangles renders as bare table.
pub fn render_frame(
    object_in_world: &SimObject,
    table: &Plane,
    world_from_camera: &Isometry3,
    config: &RenderConfig,
    rng: &mut impl Rng,
) -> Frame {
    let seed: u64 = rng.random();
    Renderer::new(object_in_world, table).render(world_from_camera, config, seed)
}
