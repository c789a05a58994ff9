//! The lift-and-hold judge on its own, on sim's ground-truth objects and a hand-built prism:
//! a mug held across its body holds; air, the table and a contact outside the friction cone
//! fail; a hammer held at the butt slips where one held near the head holds (Fig. 5).

use keygrasp::eval::{suitability, Judge, JudgeConfig, Outcome};
use keygrasp::geometry::{Isometry3, Plane, Point3, TriMesh, UnitQuaternion, Vector3};
use keygrasp::grasp::Gripper;
use keygrasp::sim::{make_instance, Part, SimObject};
use nalgebra::{Matrix3, Rotation3, Translation3};
use std::collections::BTreeMap;
use std::path::Path;

fn gripper() -> Gripper {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/grippers/panda_hand.json"
    );
    Gripper::load(Path::new(path)).expect("shipped gripper loads")
}

/// TCP pose from its closing axis y and approach z (world), origin at `at`.
fn tcp(at: Point3, y: Vector3, z: Vector3) -> Isometry3 {
    let (y, z) = (y.normalize(), z.normalize());
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[y.cross(&z), y, z]));
    Isometry3::from_parts(
        Translation3::from(at.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// A prism over a counter-clockwise polygon, z from 0 to `height_m`, one part "body".
fn prism(polygon: &[(f64, f64)], height_m: f64, density_kg_m3: f64) -> SimObject {
    let n = polygon.len() as u32;
    let mut vertices = Vec::new();
    for &(x, y) in polygon {
        vertices.push(Point3::new(x, y, 0.0));
    }
    for &(x, y) in polygon {
        vertices.push(Point3::new(x, y, height_m));
    }
    let mut triangles = Vec::new();
    for i in 0..n {
        let j = (i + 1) % n;
        triangles.push([i, j, j + n]);
        triangles.push([i, j + n, i + n]);
    }
    for k in 1..n - 1 {
        triangles.push([0, k + 1, k]);
        triangles.push([n, n + k, n + k + 1]);
    }
    let mesh = TriMesh::new(vertices, triangles).unwrap();
    assert!(mesh.is_closed() && mesh.signed_volume_m3() > 0.0);
    SimObject {
        class: "test".into(),
        instance: 0,
        triangle_part: vec![0; mesh.triangles.len()],
        mesh,
        parts: vec![Part {
            name: "body".into(),
            density_kg_m3,
        }],
        keypoints: BTreeMap::new(),
    }
}

/// A block 30 mm long (x) whose cross-section (y, z) is a trapezoid narrowing upwards: its
/// two side faces' normals are tilted `tilt_deg` up from ±y, so two fingers closing along y
/// at the same height push at `tilt_deg` from the normals, with no couple between them.
fn tapered_block(tilt_deg: f64) -> SimObject {
    let (b, h) = (0.025, 0.02);
    let s = h * tilt_deg.to_radians().tan();
    let mut block = prism(&[(-b, 0.0), (b, 0.0), (b - s, h), (-b + s, h)], 0.03, 500.0);
    // (x, y, z) → (z − 15 mm, x, y): a rotation, so the winding stays outward.
    for v in &mut block.mesh.vertices {
        *v = Point3::new(v.z - 0.015, v.x, v.y);
    }
    block
}

#[test]
fn mug_held_across_its_body_holds() {
    let cup = make_instance("cup", 1).unwrap();
    let (top, bottom, handle) = (
        cup.keypoints["top"],
        cup.keypoints["bottom"],
        cup.keypoints["handle"],
    );
    let axis = Point3::new(bottom.x, bottom.y, 0.62 * top.z);
    let toward_handle = Vector3::new(handle.x - axis.x, handle.y - axis.y, 0.0).normalize();
    // From the side opposite the handle, closing across the body.
    let pose = tcp(axis, Vector3::z().cross(&toward_handle), toward_handle);
    let g = gripper();
    let judge = Judge::new(&cup, &Plane::table_z0(), &g, JudgeConfig::default()).unwrap();
    let v = judge.judge(&pose, 0.08);
    assert_eq!(v.outcome, Outcome::Holds, "{}", v.reason);
    assert!(
        v.mass_kg > 0.1 && v.mass_kg < 0.6,
        "cup of {} kg",
        v.mass_kg
    );
    let width_m = (Point3::from(v.contacts[0].point) - Point3::from(v.contacts[1].point)).norm();
    assert!(
        width_m > 0.06 && width_m < 0.078,
        "contacts {width_m} m apart"
    );
    for c in &v.contacts {
        assert_eq!(c.part, "body");
    }
    let hold = v.hold.as_ref().unwrap();
    assert!(hold.utilisation < 0.5, "{hold:?}");
    // Held by the body: suits handover (handle free), not pour (the rim is free, but the
    // fingers are not on the handle).
    let handover = suitability(&cup, "handover", &v, &pose, &g).unwrap();
    assert!(handover.suitable, "{:?}", handover.reasons);
    let pour = suitability(&cup, "pour", &v, &pose, &g).unwrap();
    assert!(!pour.suitable);
}

#[test]
fn closing_on_air_fails() {
    let cup = make_instance("cup", 1).unwrap();
    let g = gripper();
    let judge = Judge::new(&cup, &Plane::table_z0(), &g, JudgeConfig::default()).unwrap();
    let pose = tcp(Point3::new(0.3, 0.3, 0.05), Vector3::y(), -Vector3::z());
    let v = judge.judge(&pose, 0.08);
    assert_eq!(v.outcome, Outcome::ClosesOnAir, "{}", v.reason);
    assert!(v.contacts.is_empty());
}

#[test]
fn grasp_through_the_table_fails() {
    let cup = make_instance("cup", 1).unwrap();
    let g = gripper();
    let judge = Judge::new(&cup, &Plane::table_z0(), &g, JudgeConfig::default()).unwrap();
    let bottom = cup.keypoints["bottom"];
    // Top-down across the body with the TCP 5 mm above the table: the fingertips (9.25 mm
    // past the TCP) are 4.25 mm inside the table.
    let pose = tcp(
        Point3::new(bottom.x, bottom.y, 0.005),
        Vector3::y(),
        -Vector3::z(),
    );
    let v = judge.judge(&pose, 0.08);
    assert_eq!(v.outcome, Outcome::TableCollision, "{}", v.reason);
    assert!(v.reason.contains("4.2 mm below"), "{}", v.reason);
}

#[test]
fn contacts_outside_the_friction_cone_fail() {
    let g = gripper();
    let pose = tcp(Point3::new(0.0, 0.0, 0.012), Vector3::y(), -Vector3::z());
    // μ = 0.5: the cone's half-angle is 26.6°.
    let steep = tapered_block(40.0);
    let judge = Judge::new(&steep, &Plane::table_z0(), &g, JudgeConfig::default()).unwrap();
    let v = judge.judge(&pose, 0.08);
    assert_eq!(v.outcome, Outcome::OutsideFrictionCone, "{}", v.reason);
    let hold = v.hold.unwrap();
    // Squeezing alone needs tan 40° / μ = 1.68 of the friction.
    assert!(
        (hold.unloaded_utilisation - 40f64.to_radians().tan() / 0.5).abs() < 0.02,
        "{hold:?}"
    );
    let gentle = tapered_block(10.0);
    let judge = Judge::new(&gentle, &Plane::table_z0(), &g, JudgeConfig::default()).unwrap();
    let v = judge.judge(&pose, 0.08);
    assert_eq!(v.outcome, Outcome::Holds, "{}", v.reason);
}

#[test]
fn hammer_held_near_the_head_holds_but_not_at_the_butt() {
    let g = gripper();
    for instance in 1..=3 {
        let hammer = make_instance("hammer", instance).unwrap();
        let (butt, neck) = (
            hammer.keypoints["handle_start"],
            hammer.keypoints["handle_end"],
        );
        let along = (neck - butt).normalize();
        let across = Vector3::z().cross(&along).normalize();
        let at = |p: Point3| tcp(p, across, -Vector3::z());
        let judge = Judge::new(&hammer, &Plane::table_z0(), &g, JudgeConfig::default()).unwrap();
        let near_head = judge.judge(&at(neck - along * 0.03), 0.08);
        assert_eq!(
            near_head.outcome,
            Outcome::Holds,
            "hammer {instance} near the head: {}",
            near_head.reason
        );
        let at_butt = judge.judge(&at(butt + along * 0.03), 0.08);
        assert_eq!(
            at_butt.outcome,
            Outcome::Slips,
            "hammer {instance} at the butt: {}",
            at_butt.reason
        );
        let hold = at_butt.hold.unwrap();
        assert!(hold.contacts[0].torsion_nm > hold.contacts[0].torsion_available_nm);
        for c in &at_butt.contacts {
            assert_eq!(c.part, "handle");
        }
    }
}
