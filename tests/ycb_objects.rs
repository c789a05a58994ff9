//! The YCB data file against the scans: every object builds, its keypoints are the class's
//! and lie on (or inside) the scan, every part has surface, the masses are the real ones,
//! the object rests on the table, and a scene of it renders and judges like a procedural one.
//! Reads the scans from ../shared/data/ycb; skipped where they are absent.

use keygrasp::eval::{Judge, JudgeConfig};
use keygrasp::geometry::{Isometry3, Plane, Point3, Vector3};
use keygrasp::grasp::Gripper;
use keygrasp::keypoints::ClassDef;
use keygrasp::sim::ycb::{YcbCatalog, YcbObject, YCB_CATALOG_FILE};
use keygrasp::sim::{render_object_scene, RenderConfig, SceneSpec};
use parry3d_f64::query::{PointQuery, Ray, RayCast};
use std::path::{Path, PathBuf};

const SCANS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/ycb");
const MODELS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

fn catalog() -> YcbCatalog {
    YcbCatalog::load(&Path::new(MODELS).join(YCB_CATALOG_FILE)).expect("catalog loads")
}

fn scans() -> Option<PathBuf> {
    let dir = PathBuf::from(SCANS);
    if dir.join("025_mug.stl").exists() {
        Some(dir)
    } else {
        eprintln!("skipping: {SCANS} not found");
        None
    }
}

fn class_def(class: &str) -> ClassDef {
    let text = std::fs::read_to_string(Path::new(MODELS).join(format!("classes/{class}.json")))
        .expect("class file");
    serde_json::from_str(&text).expect("class file parses")
}

fn build_all() -> Vec<YcbObject> {
    let Some(dir) = scans() else {
        return Vec::new();
    };
    let catalog = catalog();
    catalog
        .objects
        .iter()
        .map(|e| {
            catalog
                .build(&e.id, &dir)
                .unwrap_or_else(|err| panic!("{}: {err}", e.id))
        })
        .collect()
}

/// How often the vertical ray up from `p` crosses the surface (odd: `p` is inside).
fn crossings_up(mesh: &parry3d_f64::shape::TriMesh, p: &Point3) -> usize {
    let mut origin = *p;
    let mut count = 0;
    while let Some(toi) = mesh.cast_local_ray(&Ray::new(origin, Vector3::z()), 1.0, false) {
        count += 1;
        origin += Vector3::z() * (toi + 1e-7);
        if count > 1000 {
            break;
        }
    }
    count
}

#[test]
fn the_catalogue_speaks_each_class_files_vocabulary() {
    let catalog = catalog();
    assert_eq!(catalog.objects.len(), 7);
    for e in &catalog.objects {
        let def = class_def(&e.class);
        let mut wanted: Vec<&String> = def.keypoints.iter().collect();
        let mut given: Vec<&String> = e.keypoints.keys().collect();
        wanted.sort();
        given.sort();
        assert_eq!(given, wanted, "{}: keypoints", e.id);
        for rule in &e.parts {
            assert!(
                def.parts.contains(&rule.name),
                "{}: part {} is not a {} part",
                e.id,
                rule.name,
                e.class
            );
        }
        assert!(e.mass_g > 0.0);
    }
}

#[test]
fn every_object_builds_with_its_real_mass_parts_and_keypoints_on_the_scan() {
    let real_mass_g = [
        ("025_mug", 118.0),
        ("048_hammer", 665.0),
        ("043_phillips_screwdriver", 97.0),
        ("044_flat_screwdriver", 98.4),
        ("032_knife", 31.0),
        ("031_spoon", 30.0),
        ("033_spatula", 51.5),
    ];
    for y in build_all() {
        let o = &y.object;
        let mass = o.mass_properties();
        let expected = real_mass_g
            .iter()
            .find(|(id, _)| *id == y.id)
            .expect("known id")
            .1;
        assert!(
            (mass.mass_kg * 1e3 - expected).abs() < 0.05,
            "{}: {} g",
            y.id,
            mass.mass_kg * 1e3
        );
        let material_sum: f64 = y.material_mass_kg.values().sum();
        assert!((material_sum * 1e3 - expected).abs() < 0.05);
        assert!(
            y.material_mass_kg.values().all(|&m| m > 0.0),
            "{}: {:?}",
            y.id,
            y.material_mass_kg
        );
        for p in &o.parts {
            assert!(p.density_kg_m3 > 0.0 && p.density_kg_m3.is_finite());
            let area: f64 = (0..o.mesh.triangles.len())
                .filter(|&t| o.part_name(t) == p.name && !y.cap_triangle[t])
                .map(|t| o.mesh.triangle_area_m2(t))
                .sum();
            assert!(
                area > 1e-5,
                "{}: part {} has {area} m² of surface",
                y.id,
                p.name
            );
        }
        let def = class_def(&o.class);
        for part in &def.parts {
            let present = o.parts.iter().any(|p| &p.name == part);
            assert!(present, "{}: no {part} part", y.id);
        }
        // resting on the table, centred like the procedural objects
        let (lo, hi) = o.mesh.bounds().expect("bounds");
        assert!(lo.z.abs() < 1e-9, "{}: lowest point {} m", y.id, lo.z);
        assert!((lo.x + hi.x).abs() < 1e-9 && (lo.y + hi.y).abs() < 1e-9);
        assert!(mass.centre_of_mass.z > 0.0 && mass.centre_of_mass.z < hi.z);

        // the scan as loaded (welded, uncut), in the object frame
        let scan = keygrasp::geometry::stl::read_stl(
            &Path::new(SCANS).join(format!("{}.stl", y.id)),
            1e-7,
        )
        .expect("scan")
        .transformed(&y.object_from_scan);
        let surface = scan.to_parry().expect("parry mesh");
        for (name, p) in &o.keypoints {
            let projection = surface.project_local_point(p, true);
            let distance_m = (projection.point - p).norm();
            if o.class == "cup" && name == "top" {
                // the centre of the opening: on the axis, level with the rim
                let rim: Vec<&Point3> = o
                    .mesh
                    .vertices
                    .iter()
                    .filter(|v| v.z > hi.z - 0.003)
                    .collect();
                let centre =
                    rim.iter().fold(Vector3::zeros(), |s, v| s + v.coords) / rim.len() as f64;
                assert!(
                    (centre.xy() - p.coords.xy()).norm() < 0.004,
                    "{}: top off the rim's centre",
                    y.id
                );
                assert!(
                    (p.z - hi.z).abs() < 0.003,
                    "{}: top {} m, rim {} m",
                    y.id,
                    p.z,
                    hi.z
                );
                continue;
            }
            // on the surface, or inside within the part's thickness (a centre line); the
            // mug's scan has holes, so parry's inside test is not trusted there
            let inside = distance_m < 0.005 || crossings_up(&surface, p) % 2 == 1;
            assert!(
                inside,
                "{}: keypoint {name} is {:.1} mm outside the scan",
                y.id,
                distance_m * 1e3
            );
            assert!(
                distance_m < 0.015,
                "{}: keypoint {name} is {:.1} mm from the surface",
                y.id,
                distance_m * 1e3
            );
        }
    }
}

#[test]
fn the_hammer_is_heavy_at_its_head_and_the_screwdrivers_at_their_handles() {
    for y in build_all() {
        let o = &y.object;
        let com = o.mass_properties().centre_of_mass;
        let along = |a: &str, b: &str| {
            let (pa, pb) = (o.keypoints[a], o.keypoints[b]);
            (com - pa).dot(&(pb - pa)) / (pb - pa).norm_squared()
        };
        match y.id.as_str() {
            // steel head: the centre of mass is well past the handle's middle
            "048_hammer" => {
                assert!(
                    along("handle_start", "handle_end") > 0.7,
                    "{}",
                    along("handle_start", "handle_end")
                );
                assert!(y.material_mass_kg["steel"] > y.material_mass_kg["wood"]);
            }
            "043_phillips_screwdriver" | "044_flat_screwdriver" => {
                let t = along("handle_start", "tip");
                assert!(t > 0.3 && t < 0.6, "{}: {t}", y.id);
            }
            _ => {}
        }
    }
}

#[test]
fn a_scanned_object_renders_and_a_grasp_on_it_is_judged() {
    let Some(dir) = scans() else {
        return;
    };
    let y = catalog()
        .build("043_phillips_screwdriver", &dir)
        .expect("build");
    let spec = SceneSpec {
        class: y.object.class.clone(),
        instance: y.object.instance,
        seed: 3,
        yaw_rad: 40f64.to_radians(),
        scale: 1.0,
    };
    let config = RenderConfig {
        intrinsics: keygrasp::camera::Intrinsics::d415_at_width(320),
        ..RenderConfig::default()
    };
    let scene = render_object_scene(&y.object, &spec, &config).expect("render");
    assert_eq!(scene.capture.frames.len(), 4);
    for f in &scene.capture.frames {
        let mask = f.mask.as_ref().expect("mask");
        assert!(
            mask.object.iter().filter(|&&b| b).count() > 50,
            "the object is in every view"
        );
        assert_eq!(f.keypoints_2d.len(), 3);
    }
    // A top-down pinch across the handle at its middle holds; one closing on air does not.
    let gripper =
        Gripper::load(&Path::new(MODELS).join("grippers/panda_hand.json")).expect("gripper");
    let judge = Judge::new(
        &scene.object,
        &Plane::table_z0(),
        &gripper,
        JudgeConfig::default(),
    )
    .expect("judge");
    assert!((judge.mass_kg() - 0.097).abs() < 1e-4);
    let (a, b) = (
        scene.object.keypoints["handle_start"],
        scene.object.keypoints["handle_end"],
    );
    let middle = Point3::from((a.coords + b.coords) * 0.5);
    let along = (b - a).normalize();
    // tcp: z = approach (down), y = closing (across the handle, level)
    let y_axis = Vector3::z().cross(&along).normalize();
    let z_axis = -Vector3::z();
    let x_axis = y_axis.cross(&z_axis);
    let rotation = nalgebra::Rotation3::from_basis_unchecked(&[x_axis, y_axis, z_axis]);
    let pose = |centre: Point3| {
        Isometry3::from_parts(
            centre.coords.into(),
            nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
        )
    };
    let verdict = judge.judge(&pose(middle), 0.06);
    assert_eq!(verdict.contacts.len(), 2, "{verdict:?}");
    assert!(
        verdict.contacts.iter().all(|c| c.part == "handle"),
        "{:?}",
        verdict.contacts
    );
    let beside = middle + y_axis * 0.1;
    assert!(!judge.judge(&pose(beside), 0.06).holds());
}

#[test]
fn render_scene_writes_a_ycb_capture_with_ground_truth_and_refuses_unknown_ids() {
    let Some(dir) = scans() else {
        return;
    };
    let out = tempfile::tempdir().expect("tempdir");
    let capture_dir = out.path().join("mug");
    let run = |id: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_keygrasp"))
            .args([
                "render-scene",
                "--ycb",
                id,
                "--yaw-deg",
                "40",
                "--seed",
                "3",
            ])
            .arg("--scans")
            .arg(&dir)
            .arg("--models")
            .arg(MODELS)
            .arg("--out")
            .arg(&capture_dir)
            .output()
            .expect("keygrasp runs")
    };
    let ok = run("025_mug");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let capture = keygrasp::capture::Capture::load(&capture_dir).expect("capture loads");
    assert_eq!(capture.object_class, "cup");
    assert_eq!(capture.frames.len(), 4);
    assert!(capture
        .frames
        .iter()
        .all(|f| f.mask.is_some() && f.keypoints_2d.len() == 3));
    let truth = capture.ground_truth.expect("ground truth");
    assert_eq!(truth.keypoints.len(), 3);
    let labels = truth.triangle_part.expect("part labels");
    assert!(labels.iter().any(|l| l == "handle") && labels.iter().any(|l| l == "rim"));
    assert!(capture_dir.join("surface.ply").exists());

    let bad = run("999_nothing");
    assert!(!bad.status.success());
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(stderr.contains("no YCB object \"999_nothing\""), "{stderr}");
}
