//! The Panda model: our URDF parses, its FK matches Franka's reference point, and it agrees
//! with Franka's own description (joint table in the README, URDF, FK at random q). Bad
//! URDFs give errors that name the file and the problem.

use keygrasp::geometry::{Isometry3, UnitQuaternion, Vector3};
use keygrasp::robot::{Robot, RobotError, DOF};
use nalgebra::Translation3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
use std::path::{Path, PathBuf};

const OUR_URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/robots/panda.urdf");
const FRANKA_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/panda");

fn ours() -> Robot {
    Robot::from_urdf(Path::new(OUR_URDF)).expect("our URDF parses")
}

/// Franka's description, or `None` (with a message) where the shared data is absent.
fn franka() -> Option<Robot> {
    let path = PathBuf::from(FRANKA_DIR).join("panda.urdf");
    if !path.exists() {
        eprintln!("skipping: {} not found", path.display());
        return None;
    }
    Some(Robot::from_urdf(&path).expect("Franka's URDF parses"))
}

fn random_q(robot: &Robot, rng: &mut ChaCha8Rng) -> [f64; DOF] {
    let mut q = [0.0; DOF];
    for (v, (lo, hi)) in q.iter_mut().zip(robot.joint_limits()) {
        *v = rng.random_range(*lo..*hi);
    }
    q
}

fn assert_pose_close(a: &Isometry3, b: &Isometry3, tol: f64, what: &str) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    assert!(
        dp < tol && dr < tol,
        "{what}: {dp:.2e} m, {dr:.2e} rad apart"
    );
}

#[test]
fn ready_posture_puts_the_tcp_at_franka_reference_point() {
    let robot = ours();
    let q = [
        0.0,
        -FRAC_PI_4,
        0.0,
        -3.0 * FRAC_PI_4,
        0.0,
        FRAC_PI_2,
        FRAC_PI_4,
    ];
    let tcp = robot.fk_tcp(&q);
    let t = tcp.translation.vector;
    assert!(
        (t - Vector3::new(0.3069, 0.0, 0.4869)).norm() < 1e-4,
        "TCP at {t:?}"
    );
    let z = tcp.rotation * Vector3::z();
    assert!(
        (z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9,
        "TCP z = {z:?}"
    );
    // The flange sits 0.1034 m above the TCP along the same vertical.
    let flange = robot.fk_flange(&q).translation.vector;
    assert!((flange - Vector3::new(0.3069, 0.0, 0.4869 + 0.1034)).norm() < 1e-4);
}

#[test]
fn our_model_is_a_seven_joint_panda_with_primitive_collisions() {
    let robot = ours();
    assert_eq!(robot.joints().len(), 7);
    assert_eq!(robot.root_link(), "panda_link0");
    assert_eq!(
        robot.mesh_collisions_skipped(),
        0,
        "our URDF uses primitives only"
    );
    // Every arm link 1-7 and the hand have at least one shape.
    for link in (1..=7)
        .map(|i| format!("panda_link{i}"))
        .chain(["panda_hand".to_string()])
    {
        assert!(
            robot.collisions().iter().any(|c| c.link == link),
            "{link} has no collision shape"
        );
    }
    // Franka's datasheet reach is 855 mm from joint 2; our bound adds the flange and is
    // measured from joint 1, which coincides with joint 2's origin.
    assert!(
        (robot.max_reach_m() - 0.9858).abs() < 1e-3,
        "{}",
        robot.max_reach_m()
    );
    let (lo4, hi4) = robot.joint_limits()[3];
    assert_eq!((lo4, hi4), (-3.0718, -0.0698));
}

/// `pi/2`, `-pi/4`, `0.333` as written in the README's table.
fn parse_value(token: &str) -> f64 {
    let (sign, body) = token
        .strip_prefix('-')
        .map_or((1.0, token), |rest| (-1.0, rest));
    let value = match body.strip_prefix("pi") {
        Some("") => PI,
        Some(rest) => PI / rest.trim_start_matches('/').parse::<f64>().expect("pi/N"),
        None => body.parse().expect("a number"),
    };
    sign * value
}

fn parse_triple(cell: &str) -> [f64; 3] {
    let v: Vec<f64> = cell.split_whitespace().map(parse_value).collect();
    [v[0], v[1], v[2]]
}

fn origin(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3 {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

#[test]
fn joints_agree_with_the_readme_table() {
    let readme = PathBuf::from(FRANKA_DIR).join("README.md");
    let Ok(text) = std::fs::read_to_string(&readme) else {
        eprintln!("skipping: {} not found", readme.display());
        return;
    };
    let robot = ours();
    let mut revolute_rows = 0;
    let mut fixed = std::collections::BTreeMap::new();
    for line in text.lines().filter(|l| l.starts_with("| panda_")) {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        let name = cells[0].split_whitespace().next().unwrap_or_default();
        let pose = origin(parse_triple(cells[2]), parse_triple(cells[3]));
        match cells[1] {
            "revolute" => {
                let joint = robot
                    .joints()
                    .iter()
                    .find(|j| j.name == name)
                    .unwrap_or_else(|| panic!("{name} missing from our URDF"));
                assert_pose_close(&joint.parent_from_joint, &pose, 1e-9, name);
                assert!(
                    (joint.axis.into_inner() - Vector3::z()).norm() < 1e-12,
                    "{name} axis"
                );
                assert_eq!(joint.lower_rad, parse_value(cells[4]), "{name} lower");
                assert_eq!(joint.upper_rad, parse_value(cells[5]), "{name} upper");
                assert!(
                    (joint.velocity_rad_s - parse_value(cells[6])).abs() < 1e-9,
                    "{name} velocity"
                );
                assert!(
                    (joint.effort_nm - parse_value(cells[7])).abs() < 1e-9,
                    "{name} effort"
                );
                revolute_rows += 1;
            }
            "fixed" => {
                fixed.insert(name.to_string(), pose);
            }
            _ => {}
        }
    }
    assert_eq!(revolute_rows, 7);
    // The hand mount and TCP rows compose to the URDF's flange_from_tcp.
    let flange_from_tcp = fixed["panda_hand_joint"] * fixed["panda_hand_tcp_joint"];
    assert_pose_close(
        robot.urdf_flange_from_tcp(),
        &flange_from_tcp,
        1e-9,
        "flange_from_tcp",
    );
    // The flange row: link 7 to link 8.
    let q = [0.1, -0.2, 0.3, -1.4, 0.5, 1.6, -0.7];
    let frames = robot.chain_frames(&q);
    let link7_from_flange = frames.base_from_joint[6].inverse() * frames.base_from_flange;
    assert_pose_close(&link7_from_flange, &fixed["panda_joint8"], 1e-9, "flange");
}

#[test]
fn matches_franka_urdf_joint_by_joint_and_in_fk() {
    let Some(reference) = franka() else { return };
    let robot = ours();
    assert!(
        reference.mesh_collisions_skipped() > 0,
        "Franka's collisions are meshes"
    );
    for (a, b) in robot.joints().iter().zip(reference.joints()) {
        assert_eq!(a.name, b.name);
        assert_eq!(
            (a.parent_link.as_str(), a.child_link.as_str()),
            (b.parent_link.as_str(), b.child_link.as_str())
        );
        assert_pose_close(&a.parent_from_joint, &b.parent_from_joint, 1e-9, &a.name);
        assert!(
            (a.axis.into_inner() - b.axis.into_inner()).norm() < 1e-12,
            "{} axis",
            a.name
        );
        assert_eq!(
            (a.lower_rad, a.upper_rad),
            (b.lower_rad, b.upper_rad),
            "{} limits",
            a.name
        );
    }
    assert_eq!(robot.joint_limits(), reference.joint_limits());
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..20 {
        let q = random_q(&robot, &mut rng);
        assert_pose_close(
            &robot.fk_flange(&q),
            &reference.fk_flange(&q),
            1e-6,
            "flange",
        );
        assert_pose_close(&robot.fk_tcp(&q), &reference.fk_tcp(&q), 1e-6, "tcp");
    }
}

/// Writes `text` to a temporary file and parses it.
fn parse_text(text: &str) -> (Result<Robot, RobotError>, PathBuf, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("broken.urdf");
    std::fs::write(&path, text).expect("write");
    (Robot::from_urdf(&path), path, dir)
}

fn our_text() -> String {
    std::fs::read_to_string(OUR_URDF).expect("read our URDF")
}

/// Our URDF with the `<joint>` element of `name` removed.
fn without_joint(name: &str) -> String {
    let text = our_text();
    let start = text
        .find(&format!("<joint name=\"{name}\""))
        .expect("joint present");
    let end = start + text[start..].find("</joint>").expect("joint end") + "</joint>".len();
    format!("{}{}", &text[..start], &text[end..])
}

#[test]
fn bad_urdfs_say_which_file_and_what_is_wrong() {
    let missing = Robot::from_urdf(Path::new("/nonexistent/panda.urdf")).unwrap_err();
    assert!(matches!(missing, RobotError::Io { .. }));
    assert!(missing.to_string().contains("/nonexistent/panda.urdf"));

    let (result, path, _dir) = parse_text("<robot name=\"x\"><link name=\"a\"></robot");
    let err = result.unwrap_err();
    assert!(matches!(err, RobotError::Parse { .. }), "{err}");
    assert!(err.to_string().contains(&path.display().to_string()));

    // Without joint 4 the chain from the TCP stops at link 4: three revolute joints.
    let (result, path, _dir) = parse_text(&without_joint("panda_joint4"));
    let err = result.unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(err, RobotError::NotSevenRevolute { .. }),
        "{message}"
    );
    assert!(
        message.contains("found 3 revolute joints") && message.contains("panda_link4"),
        "{message}"
    );
    assert!(message.contains(&path.display().to_string()));

    // A continuous joint on the arm is not a revolute one with limits.
    let text = our_text().replacen(
        "<joint name=\"panda_joint3\" type=\"revolute\">",
        "<joint name=\"panda_joint3\" type=\"continuous\">",
        1,
    );
    let (result, _, _dir) = parse_text(&text);
    let message = result.unwrap_err().to_string();
    assert!(
        message.contains("panda_joint3") && message.contains("Continuous"),
        "{message}"
    );

    // Inverted limits.
    let text = our_text().replacen(
        "<limit lower=\"-1.7628\" upper=\"1.7628\"",
        "<limit lower=\"1.7628\" upper=\"-1.7628\"",
        1,
    );
    let (result, _, _dir) = parse_text(&text);
    let err = result.unwrap_err();
    assert!(
        matches!(&err, RobotError::BadLimits { joint, .. } if joint == "panda_joint2"),
        "{err}"
    );

    // No TCP link.
    let text = without_joint("panda_hand_tcp_joint").replace("<link name=\"panda_hand_tcp\"/>", "");
    let (result, _, _dir) = parse_text(&text);
    let err = result.unwrap_err();
    assert!(
        matches!(&err, RobotError::MissingLink { link, .. } if link == "panda_hand_tcp"),
        "{err}"
    );

    // A negative collision radius.
    let text = our_text().replacen("<sphere radius=\"0.04\"/>", "<sphere radius=\"-0.04\"/>", 1);
    let (result, _, _dir) = parse_text(&text);
    let message = result.unwrap_err().to_string();
    assert!(
        message.contains("panda_link7") && message.contains("-0.04"),
        "{message}"
    );
}

#[test]
fn fingers_match_franka_hand() {
    let path = PathBuf::from(FRANKA_DIR).join("panda.urdf");
    let Ok(reference) = urdf_rs::read_file(&path) else {
        eprintln!("skipping: {} not readable", path.display());
        return;
    };
    let ours = urdf_rs::read_file(OUR_URDF).expect("our URDF parses");
    for name in ["panda_finger_joint1", "panda_finger_joint2"] {
        let find = |robot: &urdf_rs::Robot| {
            robot
                .joints
                .iter()
                .find(|j| j.name == name)
                .cloned()
                .unwrap_or_else(|| panic!("{name} missing"))
        };
        let (a, b) = (find(&ours), find(&reference));
        assert_eq!(a.joint_type, urdf_rs::JointType::Prismatic, "{name}");
        assert_eq!(a.joint_type, b.joint_type, "{name}");
        assert_eq!(
            (a.parent.link, a.child.link),
            (b.parent.link, b.child.link),
            "{name}"
        );
        assert_eq!(*a.origin.xyz, *b.origin.xyz, "{name} origin");
        assert_eq!(*a.axis.xyz, *b.axis.xyz, "{name} axis");
        // 0-40 mm each: an 80 mm opening.
        assert_eq!((a.limit.lower, a.limit.upper), (0.0, 0.04), "{name} travel");
        assert_eq!(
            (a.limit.lower, a.limit.upper),
            (b.limit.lower, b.limit.upper),
            "{name}"
        );
        assert_eq!(
            a.mimic.map(|m| m.joint),
            b.mimic.map(|m| m.joint),
            "{name} mimic"
        );
    }
}

/// Vertices of a binary STL file (Franka's collision hulls), in the file's frame.
fn stl_vertices(path: &Path) -> Vec<keygrasp::geometry::Point3> {
    let bytes = std::fs::read(path).expect("read STL");
    let count = u32::from_le_bytes(bytes[80..84].try_into().expect("4 bytes")) as usize;
    assert_eq!(
        bytes.len(),
        84 + 50 * count,
        "{} is a binary STL",
        path.display()
    );
    let float =
        |at: usize| f32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes")) as f64;
    (0..count)
        .flat_map(|t| (0..3).map(move |v| 84 + 50 * t + 12 + 12 * v))
        .map(|at| keygrasp::geometry::Point3::new(float(at), float(at + 4), float(at + 8)))
        .collect()
}

#[test]
fn our_primitives_enclose_franka_collision_hulls() {
    let meshes = PathBuf::from(FRANKA_DIR).join("meshes/collision");
    if !meshes.exists() {
        eprintln!("skipping: {} not found", meshes.display());
        return;
    }
    let robot = ours();
    // The hand's shapes are stored relative to link 7; bring them back to the hand frame.
    let frames = robot.chain_frames(&[0.0; DOF]);
    let flange_from_hand = robot.urdf_flange_from_tcp() * Isometry3::translation(0.0, 0.0, -0.1034);
    let link7_from_hand =
        frames.base_from_joint[6].inverse() * frames.base_from_flange * flange_from_hand;
    for (link, file) in (0..=7)
        .map(|i| (format!("panda_link{i}"), format!("link{i}.stl")))
        .chain([("panda_hand".to_string(), "hand.stl".to_string())])
    {
        let shapes: Vec<_> = robot
            .collisions()
            .iter()
            .filter(|c| c.link == link)
            .map(|c| {
                let link_from_shape = if link == "panda_hand" {
                    link7_from_hand.inverse() * c.frame_from_shape
                } else {
                    c.frame_from_shape
                };
                (link_from_shape, c.shape)
            })
            .collect();
        let vertices = stl_vertices(&meshes.join(&file));
        let outside_m: Vec<f64> = vertices
            .iter()
            .map(|v| {
                shapes
                    .iter()
                    .map(|(pose, shape)| shape.signed_distance_m(&pose.inverse_transform_point(v)))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let worst_mm = outside_m.iter().cloned().fold(f64::NEG_INFINITY, f64::max) * 1e3;
        println!(
            "{link}: worst of {} hull vertices {worst_mm:.1} mm outside our shapes",
            vertices.len()
        );
        assert!(
            worst_mm <= 1.0,
            "{link}: a hull vertex is {worst_mm:.1} mm outside our shapes"
        );
    }
}
