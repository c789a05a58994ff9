//! pSDF fusion and extraction on analytically rendered depth: a sphere seen from the
//! paper's kind of four wrist-camera views, noise-free and with the D415 noise model.

use keygrasp::camera::{CameraError, DepthImage, Frame, Intrinsics, Mask, NoiseModel};
use keygrasp::fusion::metrics::{extraction_metrics, surface_metrics};
use keygrasp::fusion::{reconstruct, ExtractConfig, FusionConfig, FusionError, PsdfGrid};
use keygrasp::geometry::{Isometry3, Point3, TriMesh, UnitQuaternion, Vector3};
use nalgebra::{Matrix3, Quaternion, Rotation3, Translation3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::Normal;

const RADIUS_M: f64 = 0.04;

fn centre() -> Point3 {
    Point3::new(0.003, -0.002, 0.05)
}

/// Small intrinsics keep the test fast; the focal length keeps the D415's pixel footprint
/// at 0.4 m (≈ 0.4 mm), so fusion sees realistic sampling.
fn intrinsics() -> Intrinsics {
    Intrinsics {
        width: 320,
        height: 320,
        fx: 1004.6,
        fy: 1004.6,
        cx: 159.5,
        cy: 159.5,
    }
}

/// Camera at `eye` looking at `target`, optical frame (x right, y down, z forward).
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

/// Four views from above at 45°, from four sides, 0.4 m away.
fn views() -> Vec<Isometry3> {
    (0..4)
        .map(|i| {
            let a = i as f64 * std::f64::consts::FRAC_PI_2 + 0.3;
            let eye = centre() + Vector3::new(a.cos() * 0.283, a.sin() * 0.283, 0.283);
            look_at(eye, centre())
        })
        .collect()
}

/// Ray casts the sphere; with `rng`, adds D415 noise (eq. 7–9) and drops grazing pixels
/// as the sensor does.
fn render(world_from_camera: &Isometry3, rng: Option<&mut ChaCha8Rng>) -> Frame {
    let k = intrinsics();
    let noise = NoiseModel::d415();
    let c = world_from_camera.inverse_transform_point(&centre()).coords;
    let mut depth = vec![0.0f32; k.pixel_count()];
    let mut mask = vec![false; k.pixel_count()];
    let mut rng = rng;
    for y in 0..k.height {
        for x in 0..k.width {
            let dir = Vector3::new((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy, 1.0);
            let d = dir.normalize();
            let b = d.dot(&c);
            let disc = b * b - (c.norm_squared() - RADIUS_M * RADIUS_M);
            if disc < 0.0 {
                continue;
            }
            let t = b - disc.sqrt();
            let hit = d * t;
            let normal = (hit - c).normalize();
            let incidence = (-normal.dot(&d)).clamp(-1.0, 1.0).acos();
            let z = hit.z;
            let i = (y * k.width + x) as usize;
            mask[i] = true;
            // The sensor returns nothing at grazing incidence, noisy or not.
            let Some(variance) = noise.variance_m2(z, incidence) else {
                continue;
            };
            match rng.as_deref_mut() {
                None => depth[i] = z as f32,
                Some(rng) => {
                    let n = Normal::new(0.0, variance.sqrt()).unwrap();
                    // Noise along the ray, expressed in depth.
                    depth[i] = (z + rng.sample(n) * d.z) as f32;
                }
            }
        }
    }
    Frame {
        intrinsics: k,
        depth: DepthImage::from_f32_m(k.width, k.height, depth).unwrap(),
        mask: Some(Mask::new(k.width, k.height, mask).unwrap()),
        color: None,
        world_from_camera: *world_from_camera,
        keypoints_2d: Vec::new(),
    }
}

fn sphere_mesh() -> TriMesh {
    // A fine UV sphere as the ground truth for parry's projection.
    let (rings, segments) = (90, 180);
    let mut vertices = vec![centre() + Vector3::z() * RADIUS_M];
    for r in 1..rings {
        let theta = std::f64::consts::PI * r as f64 / rings as f64;
        for s in 0..segments {
            let phi = 2.0 * std::f64::consts::PI * s as f64 / segments as f64;
            vertices.push(
                centre()
                    + Vector3::new(
                        theta.sin() * phi.cos(),
                        theta.sin() * phi.sin(),
                        theta.cos(),
                    ) * RADIUS_M,
            );
        }
    }
    vertices.push(centre() - Vector3::z() * RADIUS_M);
    let bottom = vertices.len() as u32 - 1;
    let at = |r: u32, s: u32| 1 + (r - 1) * segments + s % segments;
    let mut triangles = Vec::new();
    for s in 0..segments {
        triangles.push([0, at(1, s), at(1, s + 1)]);
        triangles.push([bottom, at(rings - 1, s + 1), at(rings - 1, s)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segments {
            triangles.push([at(r, s), at(r + 1, s), at(r + 1, s + 1)]);
            triangles.push([at(r, s), at(r + 1, s + 1), at(r, s + 1)]);
        }
    }
    TriMesh::new(vertices, triangles).unwrap()
}

#[test]
fn noise_free_sphere_from_four_views_is_sub_millimetre() {
    let frames: Vec<Frame> = views().iter().map(|v| render(v, None)).collect();
    let extraction =
        reconstruct(&frames, &FusionConfig::default(), &ExtractConfig::default()).unwrap();
    let metrics = extraction_metrics(&extraction, &sphere_mesh(), &frames, 0.0005);
    println!("noise-free sphere: {metrics:?}");
    assert!(metrics.seen_samples > 10_000);
    assert!(metrics.accuracy_mm < 0.5, "{metrics:?}");
    assert!(metrics.chamfer_mm < 1.0, "{metrics:?}");
    // The sampled planner cloud sits on the sphere too, with outward normals.
    let surface = &extraction.surface;
    surface.validate().unwrap();
    let spacing = ExtractConfig::default().point_spacing_m;
    let expected = extraction.mesh.area_m2() / (spacing * spacing);
    assert!((surface.len() as f64 - expected).abs() <= 1.0);
    for (p, n) in surface.points.iter().zip(&surface.normals) {
        let radial = (p - centre()).normalize();
        assert!(n.dot(&radial) > 0.9, "normal {n:?} at {p:?}");
    }
    let mean_u = surface.variation.iter().sum::<f64>() / surface.len() as f64;
    // A 4 cm sphere is nearly flat over a 7 mm neighbourhood: u ≈ r²/(8R²)-ish, ≪ 1/3.
    assert!(mean_u < 0.01, "mean variation {mean_u}");
    let accuracy_of_samples = surface_metrics(&surface.points, &sphere_mesh(), &frames);
    assert!(accuracy_of_samples.accuracy_mm < 0.5);
}

#[test]
fn uncertainty_falls_as_noisy_views_are_added() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let frames: Vec<Frame> = views().iter().map(|v| render(v, Some(&mut rng))).collect();
    let mut grid = PsdfGrid::new(FusionConfig::default()).unwrap();
    let mut cap_sigma_mm = Vec::new();
    for frame in &frames {
        let stats = grid.integrate(frame).unwrap();
        assert!(stats.pixels_used > 10_000);
        // The sphere's rim is seen at grazing incidence: those pixels are fused with eq. 9's
        // large variance, not dropped, and counted.
        assert!(stats.pixels_grazing > 0, "{stats:?}");
        assert!(stats.pixels_dropped * 100 < stats.pixels_used, "{stats:?}");
        let extraction = grid.extract(&ExtractConfig::default()).unwrap();
        // The top cap is seen by every view: compare like with like.
        let s = &extraction.surface;
        let cap: Vec<f64> = (0..s.len())
            .filter(|&i| s.points[i].z > centre().z + 0.85 * RADIUS_M)
            .map(|i| s.uncertainty_m[i] * 1000.0)
            .collect();
        assert!(cap.len() > 50, "only {} cap points", cap.len());
        cap_sigma_mm.push(cap.iter().sum::<f64>() / cap.len() as f64);
    }
    println!("mean c on the top cap after 1..4 views (mm): {cap_sigma_mm:?}");
    assert!(cap_sigma_mm.windows(2).all(|w| w[1] < w[0]));
    // Eq. 1 with similar measurements: σ ∝ 1/√n, so four views roughly halve it.
    assert!(cap_sigma_mm[3] < 0.7 * cap_sigma_mm[0]);
    let metrics = extraction_metrics(
        &grid.extract(&ExtractConfig::default()).unwrap(),
        &sphere_mesh(),
        &frames,
        0.0005,
    );
    println!("noisy sphere: {metrics:?}");
    assert!(metrics.chamfer_mm < 1.5, "{metrics:?}");
}

#[test]
fn integration_is_deterministic() {
    let frames: Vec<Frame> = views().iter().map(|v| render(v, None)).collect();
    let a = reconstruct(
        &frames[..2],
        &FusionConfig::default(),
        &ExtractConfig::default(),
    );
    let b = reconstruct(
        &frames[..2],
        &FusionConfig::default(),
        &ExtractConfig::default(),
    );
    assert_eq!(a.unwrap(), b.unwrap());
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let good = render(&views()[0], None);
    let mut grid = PsdfGrid::new(FusionConfig::default()).unwrap();

    let mut frame = good.clone();
    frame.depth.depth_m.truncate(100);
    assert!(matches!(
        grid.integrate(&frame),
        Err(FusionError::Camera(CameraError::BufferSize { .. }))
    ));

    let mut frame = good.clone();
    frame.intrinsics.fx = 0.0;
    assert!(matches!(
        grid.integrate(&frame),
        Err(FusionError::Camera(CameraError::BadIntrinsics(_)))
    ));
    let mut frame = good.clone();
    frame.intrinsics.fy = -500.0;
    assert!(grid.integrate(&frame).is_err());
    let mut frame = good.clone();
    frame.intrinsics.width = 100;
    assert!(matches!(
        grid.integrate(&frame),
        Err(FusionError::Camera(CameraError::SizeMismatch { .. }))
    ));

    let mut frame = good.clone();
    if let Some(mask) = frame.mask.as_mut() {
        mask.object.iter_mut().for_each(|b| *b = false);
    }
    assert_eq!(
        grid.integrate(&frame),
        Err(FusionError::Camera(CameraError::EmptyMask))
    );
    let mut frame = good.clone();
    if let Some(mask) = frame.mask.as_mut() {
        mask.object.pop();
    }
    assert!(matches!(
        grid.integrate(&frame),
        Err(FusionError::Camera(CameraError::BufferSize {
            what: "mask",
            ..
        }))
    ));

    let mut frame = good.clone();
    frame.world_from_camera.translation.vector.x = f64::NAN;
    assert_eq!(grid.integrate(&frame), Err(FusionError::BadPose));
    let mut frame = good.clone();
    frame.world_from_camera.rotation =
        UnitQuaternion::new_unchecked(Quaternion::new(1.0, 0.5, 0.0, 0.0));
    assert!(matches!(
        grid.integrate(&frame),
        Err(FusionError::NotOrthonormal { .. })
    ));
    // Nothing was fused by the rejected frames.
    assert_eq!(grid.frames_integrated(), 0);
    assert_eq!(grid.block_count(), 0);
    assert!(matches!(
        grid.extract(&ExtractConfig::default()),
        Err(FusionError::EmptySurface(_))
    ));

    for bad in [
        FusionConfig {
            voxel_size_m: 0.0,
            ..FusionConfig::default()
        },
        FusionConfig {
            voxel_size_m: f64::NAN,
            ..FusionConfig::default()
        },
        FusionConfig {
            truncation_m: 0.0001,
            ..FusionConfig::default()
        },
        FusionConfig {
            min_depth_m: 1.0,
            max_depth_m: 0.5,
            ..FusionConfig::default()
        },
    ] {
        assert!(matches!(PsdfGrid::new(bad), Err(FusionError::Config(_))));
    }
    assert_eq!(
        reconstruct(&[], &FusionConfig::default(), &ExtractConfig::default()),
        Err(FusionError::NoFrames)
    );
    grid.integrate(&good).unwrap();
    let bad_extract = ExtractConfig {
        point_spacing_m: -1.0,
        ..ExtractConfig::default()
    };
    assert!(matches!(
        grid.extract(&bad_extract),
        Err(FusionError::Config(_))
    ));
}
