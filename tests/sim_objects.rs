//! Procedural objects: closed meshes with positive volume, labels, keypoints, plausible
//! masses; mass properties of known solids; task regions name real parts.

use keygrasp::geometry::{Isometry3, Point3, TriMesh, Vector3};
use keygrasp::sim::{
    self, make_instance, mass_properties, task_region, CLASSES, INSTANCES, MAX_INSTANCES,
};

fn expected_keypoints(class: &str) -> &'static [&'static str] {
    match class {
        "cup" => &["bottom", "handle", "top"],
        "screwdriver" => &["handle_end", "handle_start", "tip"],
        "hammer" | "brush" => &["handle_end", "handle_start", "head"],
        "dustpan" => &["handle_end", "handle_start", "pan"],
        "spoon" => &["bowl", "handle_end", "handle_start"],
        _ => &[],
    }
}

/// Plausible total mass in kg of real objects of the class.
fn mass_range_kg(class: &str) -> (f64, f64) {
    match class {
        "cup" => (0.15, 0.6),
        "hammer" => (0.3, 1.5),
        "screwdriver" => (0.02, 0.3),
        "brush" => (0.05, 0.4),
        "dustpan" => (0.1, 0.8),
        "spoon" => (0.015, 0.2),
        _ => (0.0, 0.0),
    }
}

#[test]
fn every_instance_is_a_valid_labelled_solid() {
    // the four tabled instances and four blended ones (plus the last one there is)
    let instances: Vec<u32> = (0..INSTANCES + 4).chain([MAX_INSTANCES - 1]).collect();
    for class in CLASSES {
        for &instance in &instances {
            let o = make_instance(class, instance).unwrap();
            let m = &o.mesh;
            let tag = format!("{class} {instance}");
            assert!(m.is_closed(), "{tag}: mesh not closed");
            let volume = m.signed_volume_m3();
            assert!(volume > 0.0, "{tag}: volume {volume}");
            assert_eq!(o.triangle_part.len(), m.triangles.len(), "{tag}");
            assert!(
                o.triangle_part
                    .iter()
                    .all(|&p| (p as usize) < o.parts.len()),
                "{tag}"
            );
            // every part is present on the surface
            for (k, part) in o.parts.iter().enumerate() {
                assert!(
                    o.triangle_part.contains(&(k as u16)),
                    "{tag}: no {}",
                    part.name
                );
            }
            let names: Vec<&str> = o.keypoints.keys().map(String::as_str).collect();
            assert_eq!(names, expected_keypoints(class), "{tag}");
            let (lo, hi) = m.bounds().unwrap();
            assert!(lo.z.abs() < 1e-12, "{tag}: rests at z = {}", lo.z);
            assert!(
                (lo.x + hi.x).abs() < 1e-9 && (lo.y + hi.y).abs() < 1e-9,
                "{tag}"
            );
            for (name, p) in &o.keypoints {
                let inside =
                    p.x >= lo.x - 1e-9 && p.x <= hi.x + 1e-9 && p.z >= -1e-9 && p.z <= hi.z + 1e-9;
                assert!(inside, "{tag}: keypoint {name} at {p} outside the bounds");
            }
            let n = m.triangles.len();
            assert!((4_000..=30_000).contains(&n), "{tag}: {n} triangles");
            let mp = o.mass_properties();
            let (lo_kg, hi_kg) = mass_range_kg(class);
            assert!(
                mp.mass_kg >= lo_kg && mp.mass_kg <= hi_kg,
                "{tag}: mass {:.3} kg outside [{lo_kg}, {hi_kg}]",
                mp.mass_kg
            );
            eprintln!(
                "{class:12} {instance}  {n:6} triangles  {:7.1} cm³  {:6.3} kg  size {:.0}×{:.0}×{:.0} mm  com ({:.1}, {:.1}, {:.1}) mm",
                volume * 1e6,
                mp.mass_kg,
                (hi.x - lo.x) * 1e3,
                (hi.y - lo.y) * 1e3,
                hi.z * 1e3,
                mp.centre_of_mass.x * 1e3,
                mp.centre_of_mass.y * 1e3,
                mp.centre_of_mass.z * 1e3
            );
        }
    }
}

#[test]
fn instances_differ_and_unknowns_are_errors() {
    for class in CLASSES {
        let a = make_instance(class, 0).unwrap();
        for instance in 1..INSTANCES {
            let b = make_instance(class, instance).unwrap();
            let (va, vb) = (a.mesh.signed_volume_m3(), b.mesh.signed_volume_m3());
            assert!(
                (va / vb - 1.0).abs() > 0.03,
                "{class} {instance} too like instance 0"
            );
        }
    }
    assert!(matches!(
        make_instance("kettle", 0),
        Err(sim::SimError::UnknownClass(_))
    ));
    assert!(matches!(
        make_instance("cup", MAX_INSTANCES),
        Err(sim::SimError::UnknownInstance { .. })
    ));
    // blended instances are deterministic and differ from each other
    for class in CLASSES {
        let a = make_instance(class, INSTANCES).unwrap();
        assert_eq!(a, make_instance(class, INSTANCES).unwrap());
        let b = make_instance(class, INSTANCES + 1).unwrap();
        assert_ne!(a.mesh.vertices, b.mesh.vertices, "{class}");
    }
}

#[test]
fn hammer_centre_of_mass_is_near_the_head() {
    // Steel head, wooden handle: the centre of mass sits far toward the head, which is what
    // makes a grip at the butt twist.
    let o = make_instance("hammer", 0).unwrap();
    let com = o.mass_properties().centre_of_mass;
    let butt = o.keypoints["handle_start"];
    let neck = o.keypoints["handle_end"];
    let along = (com - butt).dot(&(neck - butt)) / (neck - butt).norm_squared();
    assert!(along > 0.75, "centre of mass at {along:.2} of the handle");
}

fn box_mesh(size: Vector3) -> TriMesh {
    let v = (0..8)
        .map(|i| {
            Point3::new(
                (i & 1) as f64 * size.x,
                ((i >> 1) & 1) as f64 * size.y,
                ((i >> 2) & 1) as f64 * size.z,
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
    TriMesh::new(v, t).unwrap()
}

#[test]
fn mass_of_known_solids() {
    // 0.1 × 0.2 × 0.05 m steel box: 7.85 kg, centre at its middle wherever it is placed.
    let mesh =
        box_mesh(Vector3::new(0.1, 0.2, 0.05)).transformed(&Isometry3::translation(0.3, -0.1, 0.2));
    let mp = mass_properties(&mesh, |_| 7850.0);
    assert!((mp.mass_kg - 7.85).abs() < 1e-9);
    assert!((mp.centre_of_mass - Point3::new(0.35, 0.0, 0.225)).norm() < 1e-12);

    // Two boxes of different density side by side: the centre of mass shifts to the dense one.
    let mut two = box_mesh(Vector3::new(0.1, 0.1, 0.1));
    let first = two.triangles.len();
    two.append(
        &box_mesh(Vector3::new(0.1, 0.1, 0.1)).transformed(&Isometry3::translation(0.1, 0.0, 0.0)),
    );
    let mp = mass_properties(&two, |t| if t < first { 1000.0 } else { 3000.0 });
    assert!((mp.mass_kg - 4.0).abs() < 1e-9);
    // (1·0.05 + 3·0.15) / 4 = 0.125
    assert!((mp.centre_of_mass.x - 0.125).abs() < 1e-12);

    // A placed sim object: mass scales with s³, the centre of mass moves with the pose.
    let o = make_instance("screwdriver", 1).unwrap();
    let pose = Isometry3::new(Vector3::new(0.1, 0.2, 0.0), Vector3::z() * 0.7);
    let (m0, m1) = (o.mass_properties(), o.placed(&pose, 1.5).mass_properties());
    assert!((m1.mass_kg / m0.mass_kg - 3.375).abs() < 1e-9);
    let expected = pose * Point3::from(m0.centre_of_mass.coords * 1.5);
    assert!((m1.centre_of_mass - expected).norm() < 1e-9);
}

#[test]
fn task_regions_name_parts_of_the_class() {
    for class in CLASSES {
        let o = make_instance(class, 0).unwrap();
        let tasks: &[&str] = if class == "cup" {
            &["handover", "pour"]
        } else {
            &["handover", "tool_use"]
        };
        for task in tasks {
            let region = task_region(class, task).unwrap();
            assert!(!region.grasp_parts.is_empty() && !region.keep_clear_parts.is_empty());
            for part in region.grasp_parts.iter().chain(&region.keep_clear_parts) {
                assert!(
                    o.parts.iter().any(|p| &p.name == part),
                    "{class}/{task}: {part}"
                );
            }
            assert!(region
                .grasp_parts
                .iter()
                .all(|p| !region.keep_clear_parts.contains(p)));
        }
    }
    assert!(task_region("cup", "tool_use").is_none());
    assert!(task_region("hammer", "pour").is_none());
}
