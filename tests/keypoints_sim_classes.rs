//! The shipped class definitions on sim's procedural instances: every link gives a frame,
//! each part's surface falls on a sensible nearest link, principal-axes frames do not flip
//! between instances, and triangulation from sim's rendered 2-D keypoints is accurate.

use keygrasp::geometry::{Point3, Vector3};
use keygrasp::keypoints::{
    link_frame, nearest_link, triangulate, ClassDef, FrameBasis, Keypoints3d, TriangulationConfig,
};
use keygrasp::sim::{make_instance, render_scene, RenderConfig, SceneSpec, SimObject, CLASSES};
use keygrasp::store::ModelStore;
use std::collections::BTreeMap;
use std::path::Path;

fn classes() -> BTreeMap<String, ClassDef> {
    ModelStore::open(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/models")))
        .unwrap()
        .classes()
        .unwrap()
}

/// Area of each part's surface per nearest link, as fractions of the part's area.
fn part_link_fractions(object: &SimObject, class: &ClassDef) -> BTreeMap<String, Vec<f64>> {
    let mut area: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for t in 0..object.mesh.triangles.len() {
        let [a, b, c] = object.mesh.corners(t);
        let centroid = Point3::from((a.coords + b.coords + c.coords) / 3.0);
        let (link, _) = nearest_link(class, &object.keypoints, &centroid).unwrap();
        let row = area
            .entry(object.part_name(t).to_string())
            .or_insert_with(|| vec![0.0; class.links.len()]);
        row[link] += object.mesh.triangle_area_m2(t);
    }
    for row in area.values_mut() {
        let total: f64 = row.iter().sum();
        row.iter_mut().for_each(|v| *v /= total);
    }
    area
}

fn touching(class: &ClassDef, keypoint: &str, fractions: &[f64]) -> f64 {
    class
        .links
        .iter()
        .zip(fractions)
        .filter(|(l, _)| l.from == keypoint || l.to == keypoint)
        .map(|(_, f)| f)
        .sum()
}

#[test]
fn every_part_has_a_sensible_nearest_link() {
    let classes = classes();
    for name in CLASSES {
        let class = &classes[name];
        for instance in 0..4 {
            let object = make_instance(name, instance).unwrap();
            let fractions = part_link_fractions(&object, class);
            eprintln!("{name} {instance}: {fractions:.2?}");
            // The part a tool is held by lies along links touching its keypoint, the working
            // end along links touching the working keypoint (so tool_use and handover land on
            // different links).
            let (held, held_keypoint, working, working_keypoint) = match name {
                "cup" => ("handle", "handle", "base", "bottom"),
                "screwdriver" => ("handle", "handle_start", "tip", "tip"),
                "hammer" | "brush" => ("handle", "handle_start", "head", "head"),
                "dustpan" => ("handle", "handle_start", "pan", "pan"),
                "spoon" => ("handle", "handle_start", "bowl", "bowl"),
                _ => unreachable!(),
            };
            let held_share = touching(class, held_keypoint, &fractions[held]);
            if name == "cup" {
                // The body, rim and inside opposite the handle, and the base, go to the axis.
                for part in ["body", "rim", "inside", "base"] {
                    assert!(
                        fractions[part][0] > 0.45,
                        "{name} {instance}: {part} {:?}",
                        fractions[part]
                    );
                }
            }
            assert!(
                held_share > 0.9,
                "{name} {instance}: {held} {held_share:.2}"
            );
            let working_share = touching(class, working_keypoint, &fractions[working]);
            let needed = 0.9;
            assert!(
                working_share > needed,
                "{name} {instance}: {working} {working_share:.2}"
            );
        }
    }
}

#[test]
fn every_link_has_a_frame_and_principal_frames_do_not_flip_between_instances() {
    let classes = classes();
    for name in CLASSES {
        let class = &classes[name];
        let mut reference: Vec<Option<Vector3>> = vec![None; class.links.len()];
        for instance in 0..4 {
            let object = make_instance(name, instance).unwrap();
            for (i, link) in class.links.iter().enumerate() {
                let frame = link_frame(class, link, &object.keypoints, Some(&object.mesh.vertices))
                    .unwrap_or_else(|e| panic!("{name} {instance} link {i}: {e}"));
                let [_, y, _] = frame.axes();
                if let FrameBasis::PrincipalAxes { anisotropy } = frame.basis {
                    eprintln!("{name} {instance} link {i}: anisotropy {anisotropy:.2}, y {y:.2?}");
                    // Only a clearly anisotropic cross-section defines y.
                    if anisotropy < 0.2 {
                        continue;
                    }
                }
                // Instances are built in the same object frame, so y should agree.
                match reference[i] {
                    None => reference[i] = Some(y),
                    Some(y0) => assert!(
                        y.dot(&y0) > 0.8,
                        "{name} {instance} link {i}: y {y:?} vs instance 0 {y0:?}"
                    ),
                }
            }
        }
    }
}

#[test]
fn sim_rendered_keypoints_triangulate_within_two_millimetres() {
    let classes = classes();
    let config = RenderConfig::default();
    for name in ["cup", "hammer"] {
        let spec = SceneSpec {
            class: name.into(),
            instance: 1,
            seed: 3,
            yaw_rad: 0.4,
            scale: 1.0,
        };
        let scene = render_scene(&spec, &config).unwrap();
        let result = triangulate(
            &scene.capture.frames,
            &classes[name].keypoints,
            &Keypoints3d::new(),
            &TriangulationConfig::default(),
        );
        for (kp, truth) in &scene.object.keypoints {
            let Some(p) = result.keypoints.get(kp) else {
                // A keypoint the sim saw in < 2 views must be reported missing.
                assert!(result.missing.contains(kp), "{name} {kp}");
                continue;
            };
            let e_mm = (p - truth).norm() * 1000.0;
            eprintln!(
                "{name} {kp}: {e_mm:.2} mm, rms {:.2} px, views {:?}",
                result.rms_reprojection_px[kp], result.inlier_frames[kp]
            );
            assert!(e_mm < 2.0, "{name} {kp}: {e_mm:.2} mm");
        }
        // Frames from triangulated keypoints match those from the truth to a few degrees.
        let object_points: Vec<Point3> = scene.object.mesh.vertices.clone();
        for link in &classes[name].links {
            let truth = link_frame(
                &classes[name],
                link,
                &scene.object.keypoints,
                Some(&object_points),
            );
            let seen = link_frame(
                &classes[name],
                link,
                &result.keypoints,
                Some(&object_points),
            );
            if let (Ok(t), Ok(s)) = (truth, seen) {
                let angle = t
                    .world_from_keypoint
                    .rotation
                    .angle_to(&s.world_from_keypoint.rotation);
                assert!(angle < 5f64.to_radians(), "{name} {link:?}: {angle} rad");
            }
        }
    }
}
