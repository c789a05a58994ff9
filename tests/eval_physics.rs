//! The physics judge (rapier3d-f64) on hand-built solids: a box pinched at its centre of mass
//! holds with μ = 1 and slips with μ = 0.05; a heavy bar pinched at one end turns out of the
//! hand where one pinched at its centre holds; the squeeze is the gripper's 70 N; air and an
//! overlapping start fail; the mass properties are the solid's; and the quasi-static judge
//! agrees with the engine on a fixed set of grasps, a thin plate tilting against the pads
//! among them.

use keygrasp::eval::physics::{
    solid_inertia, PhysicsConfig, PhysicsJudge, PhysicsOutcome, RigidObject,
};
use keygrasp::eval::{Judge, JudgeConfig};
use keygrasp::geometry::{Isometry3, Plane, Point3, TriMesh, UnitQuaternion, Vector3};
use keygrasp::grasp::Gripper;
use keygrasp::sim::{Part, SimObject};
use nalgebra::{Matrix3, Rotation3, Translation3};
use std::collections::BTreeMap;
use std::path::Path;

const STEEL_KG_M3: f64 = 7850.0;

fn gripper() -> Gripper {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/grippers/panda_hand.json"
    );
    Gripper::load(Path::new(path)).expect("shipped gripper loads")
}

/// A closed, outward-wound box from `min` to `max`, one part "body" of the given density.
fn block(min: Point3, max: Point3, density_kg_m3: f64) -> SimObject {
    let corner = |i: u32| {
        Point3::new(
            if i & 1 == 0 { min.x } else { max.x },
            if i & 2 == 0 { min.y } else { max.y },
            if i & 4 == 0 { min.z } else { max.z },
        )
    };
    let vertices = (0..8).map(corner).collect();
    let triangles = vec![
        [0, 2, 3],
        [0, 3, 1], // z = min
        [4, 5, 7],
        [4, 7, 6], // z = max
        [0, 1, 5],
        [0, 5, 4], // y = min
        [2, 6, 7],
        [2, 7, 3], // y = max
        [0, 4, 6],
        [0, 6, 2], // x = min
        [1, 3, 7],
        [1, 7, 5], // x = max
    ];
    let mesh = TriMesh::new(vertices, triangles).expect("box mesh");
    assert!(mesh.is_closed() && mesh.signed_volume_m3() > 0.0);
    SimObject {
        class: "test".into(),
        instance: 0,
        triangle_part: vec![0; 12],
        mesh,
        parts: vec![Part {
            name: "body".into(),
            density_kg_m3,
        }],
        keypoints: BTreeMap::new(),
    }
}

/// A top-down pinch: TCP at `at`, closing along world y, approaching straight down.
fn top_down(at: Point3) -> Isometry3 {
    let (y, z) = (Vector3::y(), -Vector3::z());
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[y.cross(&z), y, z]));
    Isometry3::from_parts(
        Translation3::from(at.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    )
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

fn judge(object: &SimObject, mu: Option<f64>) -> PhysicsJudge {
    let config = PhysicsConfig {
        friction_coefficient: mu,
        ..PhysicsConfig::default()
    };
    PhysicsJudge::new(
        RigidObject::from_sim(object).expect("box decomposes"),
        &Plane::table_z0(),
        &gripper(),
        config,
    )
    .expect("judge builds")
}

/// A 60 × 40 × 50 mm steel block (0.94 kg) on the table, pinched across its 40 mm at the
/// height of its centre of mass plus 5 mm (the fingertips clear the table).
fn steel_block() -> (SimObject, Isometry3) {
    let object = block(
        Point3::new(-0.03, -0.02, 0.0),
        Point3::new(0.03, 0.02, 0.05),
        STEEL_KG_M3,
    );
    (object, top_down(Point3::new(0.0, 0.0, 0.03)))
}

#[test]
fn a_box_pinched_at_its_centre_of_mass_with_mu_1_is_held() {
    let (object, pose) = steel_block();
    let v = judge(&object, Some(1.0)).judge(&pose, 0.06);
    assert_eq!(v.outcome, PhysicsOutcome::Held, "{v:?}");
    assert!(v.max_slip_m < 0.002, "slip {} m: {v:?}", v.max_slip_m);
    assert!(v.max_turn_rad < 2f64.to_radians(), "{v:?}");
    // Ten seconds of hold were simulated, not cut short.
    assert!(v.simulated_s > 11.0, "{v:?}");
    // The motor's force limit is the squeeze: 70 N on each side.
    for f in v.squeeze_n {
        assert!((f - 70.0).abs() < 7.0, "squeeze {f} N: {v:?}");
    }
}

#[test]
fn the_same_box_with_mu_0_05_slips() {
    // 2 · 0.05 · 70 N = 7 N of friction against 9.2 N of weight.
    let (object, pose) = steel_block();
    let v = judge(&object, Some(0.05)).judge(&pose, 0.06);
    assert!(
        matches!(v.outcome, PhysicsOutcome::Slips | PhysicsOutcome::Dropped),
        "{v:?}"
    );
    assert!(v.max_slip_m > 0.01, "{v:?}");
}

/// A 400 × 30 × 30 mm steel bar (2.8 kg) lying along x.
fn steel_bar() -> SimObject {
    block(
        Point3::new(-0.2, -0.015, 0.0),
        Point3::new(0.2, 0.015, 0.03),
        STEEL_KG_M3,
    )
}

#[test]
fn a_heavy_bar_pinched_at_its_centre_is_held() {
    let bar = steel_bar();
    let v = judge(&bar, None).judge(&top_down(Point3::new(0.0, 0.0, 0.02)), 0.05);
    assert_eq!(v.outcome, PhysicsOutcome::Held, "{v:?}");
    assert!(v.max_turn_rad < 3f64.to_radians(), "{v:?}");
}

#[test]
fn a_heavy_bar_pinched_at_one_end_turns_out_of_the_hand() {
    // 27.7 N at 0.17 m: 4.7 N·m about the pads' normal, far above what two 18 mm pads
    // squeezed at 70 N with μ = 0.5 resist by torsion.
    let bar = steel_bar();
    let v = judge(&bar, None).judge(&top_down(Point3::new(-0.17, 0.0, 0.02)), 0.05);
    assert!(
        matches!(v.outcome, PhysicsOutcome::Turns | PhysicsOutcome::Dropped),
        "{v:?}"
    );
    assert!(v.max_turn_rad > 10f64.to_radians(), "{v:?}");
}

#[test]
fn a_hand_beside_the_box_closes_on_air_and_one_inside_it_starts_in_collision() {
    let (object, _) = steel_block();
    let j = judge(&object, None);
    let beside = j.judge(&top_down(Point3::new(0.1, 0.0, 0.03)), 0.06);
    assert_eq!(beside.outcome, PhysicsOutcome::ClosesOnAir, "{beside:?}");
    // Open 20 mm around a 40 mm block: the fingers start inside it.
    let inside = j.judge(&top_down(Point3::new(0.0, 0.0, 0.03)), 0.02);
    assert_eq!(
        inside.outcome,
        PhysicsOutcome::StartsInCollision,
        "{inside:?}"
    );
    // A bad opening is a failed grasp with a reason, not a panic.
    let nan = j.judge(&top_down(Point3::new(0.0, 0.0, 0.03)), f64::NAN);
    assert_eq!(nan.outcome, PhysicsOutcome::ClosesOnAir);
    assert!(nan.reason.contains("opening"), "{}", nan.reason);
}

#[test]
fn mass_properties_are_those_of_the_solid() {
    let (object, _) = steel_block();
    let (m, com, inertia) = solid_inertia(&object.mesh, |_| STEEL_KG_M3);
    let expected_m = 0.06 * 0.04 * 0.05 * STEEL_KG_M3;
    assert!((m - expected_m).abs() < 1e-9, "{m}");
    assert!((com - Point3::new(0.0, 0.0, 0.025)).norm() < 1e-12, "{com}");
    // A box's principal moments: m (b² + c²) / 12.
    let (a, b, c) = (0.06f64, 0.04f64, 0.05f64);
    let want = [
        m * (b * b + c * c) / 12.0,
        m * (a * a + c * c) / 12.0,
        m * (a * a + b * b) / 12.0,
    ];
    for k in 0..3 {
        assert!((inertia[(k, k)] - want[k]).abs() < 1e-12, "{inertia}");
    }
    assert!(inertia[(0, 1)].abs() < 1e-12 && inertia[(1, 2)].abs() < 1e-12);
    let rigid = RigidObject::from_sim(&object).expect("decomposes");
    assert_eq!(rigid.pieces.len(), 1, "a box is its own convex hull");
    assert!((rigid.mass_kg - expected_m).abs() < 1e-9);
}

#[test]
fn bad_settings_and_objects_are_errors() {
    let (object, _) = steel_block();
    let rigid = RigidObject::from_sim(&object).expect("decomposes");
    let bad = PhysicsConfig {
        timestep_s: 0.0,
        ..PhysicsConfig::default()
    };
    assert!(PhysicsJudge::new(rigid, &Plane::table_z0(), &gripper(), bad).is_err());
    let mut unlabelled = object.clone();
    unlabelled.triangle_part.pop();
    assert!(RigidObject::from_sim(&unlabelled).is_err());
    let mut inside_out = object;
    for t in &mut inside_out.mesh.triangles {
        t.swap(1, 2);
    }
    let err = RigidObject::from_sim(&inside_out).expect_err("negative mass");
    assert!(err.to_string().contains("mass"), "{err}");
}

/// A 120 × 80 × 3 mm steel plate (0.23 kg) 200 mm above the table, pinched across its 3 mm
/// at one short edge from the side: its weight, 52 mm out, tilts it against the pads with
/// 0.12 N·m. Flat pads carry that by pressure; a friction couple across 3 mm could not.
fn plate_at_its_edge() -> (SimObject, Isometry3) {
    let plate = block(
        Point3::new(-0.008, -0.04, 0.2),
        Point3::new(0.112, 0.04, 0.203),
        STEEL_KG_M3,
    );
    (
        plate,
        tcp(Point3::new(0.0, 0.0, 0.2015), Vector3::z(), Vector3::x()),
    )
}

#[test]
fn both_judges_agree_on_a_fixed_set_of_grasps() {
    let (block, block_pose) = steel_block();
    let bar = steel_bar();
    let (plate, plate_pose) = plate_at_its_edge();
    // (name, object, pose, opening, held)
    let cases: [(&str, &SimObject, Isometry3, f64, bool); 4] = [
        (
            "block at its centre of mass",
            &block,
            block_pose,
            0.06,
            true,
        ),
        (
            "heavy bar at its centre",
            &bar,
            top_down(Point3::new(0.0, 0.0, 0.02)),
            0.05,
            true,
        ),
        (
            "heavy bar 170 mm out",
            &bar,
            top_down(Point3::new(-0.17, 0.0, 0.02)),
            0.05,
            false,
        ),
        ("thin plate at its edge", &plate, plate_pose, 0.02, true),
    ];
    let g = gripper();
    for (name, object, pose, opening, held) in cases {
        let qs = Judge::new(object, &Plane::table_z0(), &g, JudgeConfig::default())
            .expect("judge builds")
            .judge(&pose, opening);
        let engine = judge(object, None).judge(&pose, opening);
        assert_eq!(qs.holds(), held, "{name}, quasi-static: {}", qs.reason);
        assert_eq!(engine.held(), held, "{name}, engine: {engine:?}");
    }
}
