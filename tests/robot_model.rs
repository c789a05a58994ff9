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
    let text = our_text().replacen("<sphere radius=\"0.07\"/>", "<sphere radius=\"-0.07\"/>", 1);
    let (result, _, _dir) = parse_text(&text);
    let message = result.unwrap_err().to_string();
    assert!(
        message.contains("panda_link2") && message.contains("-0.07"),
        "{message}"
    );
}
