//! Ray-cast rendering: analytic depths, noise level, grazing dropout, masks, keypoints,
//! determinism (also across thread counts) and whole scenes.

use keygrasp::camera::{Intrinsics, NoiseModel};
use keygrasp::geometry::{Isometry3, Plane, Point3, TriMesh, UnitQuaternion, Vector3};
use keygrasp::sim::{
    camera_poses, make_instance, render_frame, render_scene, Part, RenderConfig, SceneSpec,
    SimObject,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

/// A quarter-resolution D415: same field of view, 16× fewer rays.
fn small() -> Intrinsics {
    Intrinsics::d415_at_width(320)
}

fn config(add_noise: bool) -> RenderConfig {
    RenderConfig {
        intrinsics: small(),
        noise: NoiseModel::d415(),
        add_noise,
        keypoint_noise_px: 0.0,
    }
}

/// A 60 × 40 × 50 mm box standing on the table at the origin, with a keypoint on its top.
fn box_object() -> SimObject {
    let (sx, sy, sz) = (0.06, 0.04, 0.05);
    let v = (0..8)
        .map(|i| {
            Point3::new(
                ((i & 1) as f64 - 0.5) * sx,
                (((i >> 1) & 1) as f64 - 0.5) * sy,
                ((i >> 2) & 1) as f64 * sz,
            )
        })
        .collect();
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
    let mut keypoints = BTreeMap::new();
    keypoints.insert("top".to_string(), Point3::new(0.01, 0.0, sz));
    keypoints.insert("under".to_string(), Point3::new(0.0, 0.0, 0.0));
    SimObject {
        class: "box".into(),
        instance: 0,
        mesh: TriMesh::new(v, t).unwrap(),
        triangle_part: vec![0; 12],
        parts: vec![Part {
            name: "body".into(),
            density_kg_m3: 1000.0,
        }],
        keypoints,
    }
}

/// Camera `height_m` above the origin looking straight down (image x = world x).
fn looking_down(height_m: f64) -> Isometry3 {
    Isometry3::from_parts(
        Vector3::new(0.0, 0.0, height_m).into(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

fn depth_at(frame: &keygrasp::camera::Frame, u: u32, v: u32) -> f32 {
    frame.depth.depth_m[(v * frame.depth.width + u) as usize]
}

#[test]
fn noise_free_depth_matches_table_and_box_top() {
    let object = box_object();
    let pose = looking_down(0.40);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let frame = render_frame(&object, &Plane::table_z0(), &pose, &config(false), &mut rng);
    frame.validate().unwrap();
    // The optical axis hits the box top 50 mm above the table: depth 350 mm.
    let centre = depth_at(&frame, 160, 90);
    assert!(
        (centre as f64 - 0.35).abs() < 1e-6,
        "box top depth {centre}"
    );
    let mask = frame.mask.as_ref().unwrap();
    assert!(mask.is_object(160, 90) && !mask.is_object(2, 2));
    // A corner pixel sees the table: depth is the camera height, whatever the pixel.
    for (u, v) in [(2, 2), (317, 177), (10, 150)] {
        assert!((depth_at(&frame, u, v) as f64 - 0.40).abs() < 1e-6);
    }
    // The box top spans 60 mm × 40 mm at 350 mm: 60/350 · f pixels wide.
    let row: usize = (0..320).filter(|&u| mask.is_object(u, 90)).count();
    let expected = 0.06 / 0.35 * small().fx;
    assert!(
        (row as f64 - expected).abs() <= 2.0,
        "{row} px vs {expected:.1}"
    );

    // Keypoints: exact projection without pixel noise; the one under the box is occluded.
    let top = frame.keypoints_2d.iter().find(|k| k.name == "top").unwrap();
    let (u, v) = small()
        .project(&(pose.inverse() * Point3::new(0.01, 0.0, 0.05)))
        .unwrap();
    assert!((top.u - u).abs() < 1e-9 && (top.v - v).abs() < 1e-9);
    assert!(top.confidence > 0.8);
    let under = frame
        .keypoints_2d
        .iter()
        .find(|k| k.name == "under")
        .unwrap();
    assert!(under.confidence < 0.5);
}

#[test]
fn oblique_view_depth_is_optical_axis_z_of_the_table_hit() {
    let object = box_object();
    let target = Point3::new(0.0, 0.0, 0.02);
    let pose = camera_poses(&target)[1];
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let k = small();
    let frame = render_frame(&object, &Plane::table_z0(), &pose, &config(false), &mut rng);
    let mask = frame.mask.as_ref().unwrap();
    let mut checked = 0;
    for (u, v) in [(5u32, 170u32), (300, 170), (160, 175), (20, 60), (300, 30)] {
        if mask.is_object(u, v) {
            continue;
        }
        let dir =
            pose.rotation * Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
        let eye = pose.translation.vector;
        let t = -eye.z / dir.z; // ray parameter with unit camera z = depth
        let got = depth_at(&frame, u, v) as f64;
        // a pixel may be dropped at grazing incidence; otherwise it must be exact
        if got > 0.0 {
            assert!((got - t).abs() < 1e-5, "pixel ({u}, {v}): {got} vs {t}");
            checked += 1;
        }
    }
    assert!(checked >= 3);
    // The camera looks at the target from VIEW_DISTANCE_M: the centre ray's depth to the target.
    let to_target = pose.inverse() * target;
    assert!(
        (to_target.z - keygrasp::sim::VIEW_DISTANCE_M).abs() < 1e-12
            && to_target.x.abs() < 1e-12
            && to_target.y.abs() < 1e-12
    );
}

#[test]
fn noise_follows_the_model_and_grazing_pixels_drop() {
    let object = box_object();
    // Head-on table at 0.4 m: σ = E_drms(0.4 m) = 0.08·400²/(55·1004.6) mm = 0.2317 mm.
    let pose = looking_down(0.40);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let frame = render_frame(&object, &Plane::table_z0(), &pose, &config(true), &mut rng);
    let mask = frame.mask.as_ref().unwrap();
    let k = small();
    let mut errors = Vec::new();
    for v in 0..k.height {
        for u in 0..k.width {
            if mask.is_object(u, v) {
                continue;
            }
            // tilted rays see the plane at an angle: keep near-axis pixels (< 15°)
            let off =
                (((u as f64 - k.cx) / k.fx).powi(2) + ((v as f64 - k.cy) / k.fy).powi(2)).sqrt();
            if off < 0.268 {
                errors.push(depth_at(&frame, u, v) as f64 - 0.40);
            }
        }
    }
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    let sd = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
    assert!(mean.abs() < 0.02e-3, "mean error {mean}");
    // E_θ adds a little off-axis: between the head-on value and 15 % above it.
    assert!(
        sd > 0.2317e-3 * 0.95 && sd < 0.2317e-3 * 1.15,
        "σ = {:.4} mm",
        sd * 1e3
    );

    // A camera 0.3 m up looking at the table 20° below the horizon: centre incidence 70°.
    let eye = Point3::new(-0.3 / 20f64.to_radians().tan(), 0.0, 0.3);
    let pose = Isometry3::face_towards(&eye, &Point3::origin(), &-Vector3::z());
    let frame = render_frame(&object, &Plane::table_z0(), &pose, &config(true), &mut rng);
    let (mut dropped_ok, mut kept_ok) = (0, 0);
    for v in (0..k.height).step_by(3) {
        for u in (0..k.width).step_by(3) {
            if frame.mask.as_ref().unwrap().is_object(u, v) {
                continue;
            }
            let dir = pose.rotation
                * Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
            if dir.z >= 0.0 {
                assert_eq!(depth_at(&frame, u, v), 0.0, "sky pixel has depth");
                continue;
            }
            let incidence = (-dir.z / dir.norm()).acos();
            let d = depth_at(&frame, u, v);
            if incidence > 70.5f64.to_radians() {
                assert_eq!(d, 0.0, "grazing pixel ({u}, {v}) kept");
                dropped_ok += 1;
            } else if incidence < 69.5f64.to_radians() {
                assert!(
                    d > 0.0,
                    "pixel ({u}, {v}) at {:.1}° dropped",
                    incidence.to_degrees()
                );
                kept_ok += 1;
            }
        }
    }
    assert!(
        dropped_ok > 100 && kept_ok > 100,
        "{dropped_ok} dropped, {kept_ok} kept"
    );
}

#[test]
fn scenes_are_deterministic_for_a_seed_and_thread_count() {
    let spec = SceneSpec {
        class: "cup".into(),
        instance: 1,
        seed: 7,
        yaw_rad: 0.4,
        scale: 1.0,
    };
    let cfg = RenderConfig {
        keypoint_noise_px: 1.0,
        ..config(true)
    };
    let a = render_scene(&spec, &cfg).unwrap();
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = one_thread.install(|| render_scene(&spec, &cfg).unwrap());
    assert_eq!(a.capture.frames, b.capture.frames);
    let c = render_scene(
        &SceneSpec {
            seed: 8,
            ..spec.clone()
        },
        &cfg,
    )
    .unwrap();
    assert_ne!(a.capture.frames[0].depth, c.capture.frames[0].depth);
    // same geometry, only the noise differs: masks agree
    assert_eq!(a.capture.frames[0].mask, c.capture.frames[0].mask);
}

#[test]
fn scene_places_the_object_and_every_view_sees_it() {
    let spec = SceneSpec {
        class: "hammer".into(),
        instance: 2,
        seed: 3,
        yaw_rad: 1.0,
        scale: 0.8,
    };
    let scene = render_scene(&spec, &config(true)).unwrap();
    let built = make_instance("hammer", 2).unwrap();
    let ratio = scene.object.mass_properties().mass_kg / built.mass_properties().mass_kg;
    assert!((ratio - 0.512).abs() < 1e-9);
    let (lo, _) = scene.object.mesh.bounds().unwrap();
    assert!(lo.z.abs() < 1e-12);
    let head = scene.object.keypoints["head"];
    let expected =
        Isometry3::rotation(Vector3::z()) * Point3::from(built.keypoints["head"].coords * 0.8);
    assert!((head - expected).norm() < 1e-12);
    let capture = &scene.capture;
    assert_eq!(capture.frames.len(), 4);
    assert_eq!(capture.table, Some(Plane::table_z0()));
    for frame in &capture.frames {
        frame.validate().unwrap();
        let mask = frame.mask.as_ref().unwrap();
        let object_px = mask.object.iter().filter(|&&m| m).count();
        assert!(object_px > 500, "only {object_px} object pixels");
        assert!(frame.keypoints_2d.len() == 3, "{:?}", frame.keypoints_2d);
        // object pixels lie between 0.2 m and the 0.8 m farthest camera distance plus the object
        let ok = frame
            .depth
            .depth_m
            .iter()
            .zip(&mask.object)
            .filter(|(_, &m)| m)
            .all(|(&d, _)| d == 0.0 || (0.2..1.0).contains(&d));
        assert!(ok);
    }
    let gt = capture.ground_truth.as_ref().unwrap();
    assert_eq!(gt.mesh, scene.object.mesh);
    assert_eq!(
        gt.triangle_part.as_ref().unwrap().len(),
        gt.mesh.triangles.len()
    );

    // A rendered scene survives the capture format.
    let dir = tempfile::tempdir().unwrap();
    capture.save(dir.path()).unwrap();
    let back = keygrasp::capture::Capture::load(dir.path()).unwrap();
    assert_eq!(back.frames[2].mask, capture.frames[2].mask);
    assert_eq!(back.ground_truth.unwrap().triangle_part, gt.triangle_part);

    assert!(render_scene(
        &SceneSpec {
            scale: 0.0,
            ..spec.clone()
        },
        &config(true)
    )
    .is_err());
    assert!(render_scene(
        &SceneSpec {
            class: "kettle".into(),
            ..spec
        },
        &config(true)
    )
    .is_err());
}

#[test]
fn keypoint_noise_has_the_configured_spread_and_off_image_keypoints_are_omitted() {
    let mut object = box_object();
    object
        .keypoints
        .insert("far".into(), Point3::new(5.0, 0.0, 0.0));
    let tiny = Intrinsics {
        width: 64,
        height: 36,
        fx: small().fx / 5.0,
        fy: small().fy / 5.0,
        cx: 31.5,
        cy: 17.5,
    };
    let cfg = RenderConfig {
        intrinsics: tiny,
        noise: NoiseModel::d415(),
        add_noise: true,
        keypoint_noise_px: 2.0,
    };
    let pose = looking_down(0.40);
    let (u0, v0) = tiny
        .project(&(pose.inverse() * Point3::new(0.01, 0.0, 0.05)))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut squares = 0.0;
    let runs = 300;
    for _ in 0..runs {
        let frame = render_frame(&object, &Plane::table_z0(), &pose, &cfg, &mut rng);
        assert!(frame.keypoints_2d.iter().all(|k| k.name != "far"));
        let top = frame.keypoints_2d.iter().find(|k| k.name == "top").unwrap();
        squares += (top.u - u0).powi(2) + (top.v - v0).powi(2);
    }
    // per-axis σ from 600 samples: within ±12 % of 2 px
    let sigma = (squares / (2.0 * runs as f64)).sqrt();
    assert!((sigma - 2.0).abs() < 0.24, "σ = {sigma:.3} px");
}

#[test]
fn bad_scene_parameters_are_errors() {
    let spec = SceneSpec {
        class: "cup".into(),
        instance: 1,
        seed: 0,
        yaw_rad: 0.0,
        scale: 1.0,
    };
    let bad_noise = RenderConfig {
        keypoint_noise_px: f64::NAN,
        ..config(true)
    };
    assert!(matches!(
        render_scene(&spec, &bad_noise),
        Err(keygrasp::sim::SimError::BadParameter(_))
    ));
    let huge = Intrinsics {
        width: 100_000,
        height: 100_000,
        ..small()
    };
    let err = render_scene(
        &spec,
        &RenderConfig {
            intrinsics: huge,
            ..config(true)
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("100000×100000"), "{err}");
    let zero = Intrinsics { fx: 0.0, ..small() };
    assert!(matches!(
        render_scene(
            &spec,
            &RenderConfig {
                intrinsics: zero,
                ..config(true)
            }
        ),
        Err(keygrasp::sim::SimError::Camera(_))
    ));
    assert!(render_scene(
        &SceneSpec {
            yaw_rad: f64::INFINITY,
            ..spec.clone()
        },
        &config(true)
    )
    .is_err());
    assert!(render_scene(
        &SceneSpec {
            instance: keygrasp::sim::MAX_INSTANCES,
            ..spec
        },
        &config(true)
    )
    .is_err());
}
