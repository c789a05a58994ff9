//! One real view: PCL's stereo frame of a mug on a table, with this project's own mask and
//! keypoints (`tests/fixtures/pcl_mug`, see its README for how they were made). Perception
//! lifts the keypoints with the depth under them and completes the mug, whose far side no
//! camera saw; the planner then closes on the handle for pouring and on the body for a
//! handover. Reads depth and colour from `../shared/data` and skips where it is absent.

mod rgbd_common;

use keygrasp::camera::{Frame, Keypoint2d, Mask};
use keygrasp::completion::RevolutionAxis;
use keygrasp::fusion::{ExtractConfig, FusionConfig};
use keygrasp::geometry::{Isometry3, Plane, Point3, PointOrigin, Vector3};
use keygrasp::grasp::{Gripper, PlannerConfig};
use keygrasp::keypoints::ClassDef;
use keygrasp::pipeline::perceive::{perceive_frames_with, PerceiveOptions, Perception};
use keygrasp::pipeline::{
    MemoryBudget, ObjectSession, Observation, PlanReport, PlanRequest, TaskScorer,
};
use keygrasp::robot::{default_world_from_base, Reachability, Robot};
use keygrasp::segment::{segment_frame, table_world_from_camera, SegmentConfig, Segmentation};
use keygrasp::store::ModelStore;
use keygrasp::task_model::ModelRegistry;
use nalgebra::{Matrix3, Rotation3, SymmetricEigen, Translation3, UnitQuaternion};
use std::path::Path;
use std::sync::Arc;

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/pcl_mug/fixture.json"
);
const MODELS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

#[derive(serde::Deserialize)]
struct Fixture {
    object_class: String,
    mug_polygon_px: Vec<[f64; 2]>,
    table_region_px: Vec<[f64; 2]>,
    mask_min_height_m: f64,
    mask_max_height_m: f64,
    keypoints_2d: Vec<Keypoint2d>,
}

fn inside(polygon: &[[f64; 2]], x: f64, y: f64) -> bool {
    let mut inside = false;
    let n = polygon.len();
    for i in 0..n {
        let (a, b) = (polygon[i], polygon[(i + n - 1) % n]);
        if (a[1] > y) != (b[1] > y) && x < (b[0] - a[0]) * (y - a[1]) / (b[1] - a[1]) + a[0] {
            inside = !inside;
        }
    }
    inside
}

/// Total least squares plane (centroid, unit normal) through `points`, refitted twice
/// without points farther than 3× the median residual.
fn fit_plane(points: &[Point3]) -> (Point3, Vector3) {
    let mut kept: Vec<Point3> = points.to_vec();
    let mut result = (Point3::origin(), Vector3::z());
    for _ in 0..3 {
        let centroid = kept.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / kept.len() as f64;
        let mut cov = Matrix3::zeros();
        for p in &kept {
            let d = p.coords - centroid;
            cov += d * d.transpose();
        }
        let eigen = SymmetricEigen::new(cov);
        let i = eigen.eigenvalues.imin();
        let normal = eigen.eigenvectors.column(i).into_owned().normalize();
        result = (Point3::from(centroid), normal);
        let mut residuals: Vec<f64> = points
            .iter()
            .map(|p| (p.coords - centroid).dot(&normal).abs())
            .collect();
        residuals.sort_by(f64::total_cmp);
        let limit = 3.0 * residuals[residuals.len() / 2];
        kept = points
            .iter()
            .copied()
            .filter(|p| (p.coords - centroid).dot(&normal).abs() <= limit)
            .collect();
    }
    result
}

/// The PCL frame as it was recorded (camera frame, no mask) with our keypoints, and the
/// table plane fitted by hand (a point on it and its unit normal toward the camera, camera
/// frame), or `None` where the shared data is absent.
fn pcl_mug_raw() -> Option<(Frame, Fixture, (Point3, Vector3))> {
    let mut frame =
        rgbd_common::frame(&rgbd_common::capture_dir("pcl_table_scene_mug"), &[], true)?;
    let fixture: Fixture =
        serde_json::from_str(&std::fs::read_to_string(FIXTURE).unwrap()).unwrap();
    frame.keypoints_2d = fixture.keypoints_2d.clone();
    let (intrinsics, depth) = (&frame.intrinsics, &frame.depth);
    let mut table_points = Vec::new();
    for y in 0..intrinsics.height {
        for x in 0..intrinsics.width {
            let (fx, fy) = (x as f64, y as f64);
            if inside(&fixture.table_region_px, fx, fy) && !inside(&fixture.mug_polygon_px, fx, fy)
            {
                table_points.extend(
                    depth
                        .get_m(x, y)
                        .map(|d| intrinsics.backproject(fx, fy, d as f64)),
                );
            }
        }
    }
    let (on_table, mut normal) = fit_plane(&table_points);
    if normal.dot(&on_table.coords) > 0.0 {
        normal = -normal; // toward the camera, which sits at the camera frame's origin
    }
    Some((frame, fixture, (on_table, normal)))
}

/// The PCL frame with our mask and keypoints in a world frame whose table is z = 0, or
/// `None` where the shared data is absent.
fn pcl_mug_frame() -> Option<(Frame, String)> {
    let (mut frame, fixture, (on_table, normal)) = pcl_mug_raw()?;
    let (width, height) = (frame.intrinsics.width, frame.intrinsics.height);
    let point_at = |x: u32, y: u32| {
        frame
            .depth
            .get_m(x, y)
            .map(|d| frame.intrinsics.backproject(x as f64, y as f64, d as f64))
    };
    let height_of = |p: &Point3| (p - on_table).dot(&normal);
    let mut object = vec![false; (width * height) as usize];
    let mut mug_sum = Vector3::zeros();
    let mut mug_count = 0usize;
    for y in 0..height {
        for x in 0..width {
            if !inside(&fixture.mug_polygon_px, x as f64, y as f64) {
                continue;
            }
            if let Some(p) = point_at(x, y) {
                let h = height_of(&p);
                if h >= fixture.mask_min_height_m && h <= fixture.mask_max_height_m {
                    object[(y * width + x) as usize] = true;
                    mug_sum += p.coords;
                    mug_count += 1;
                }
            }
        }
    }
    let mug_centre = Point3::from(mug_sum / mug_count as f64);
    frame.mask = Some(Mask::new(width, height, object).unwrap());
    frame.world_from_camera = world_on_table(on_table, normal, mug_centre);
    frame.validate().unwrap();
    Some((frame, fixture.object_class))
}

/// `world_from_camera` of a world whose z is `normal` and whose table (through `on_table`)
/// is z = 0, with its origin under `centre` (all in the camera frame).
fn world_on_table(on_table: Point3, normal: Vector3, centre: Point3) -> Isometry3 {
    let origin = centre - normal * (centre - on_table).dot(&normal);
    let x_axis = (Vector3::x() - normal * Vector3::x().dot(&normal)).normalize();
    let y_axis = normal.cross(&x_axis);
    let camera_from_world_rotation =
        Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x_axis, y_axis, normal]));
    Isometry3::from_parts(
        Translation3::from(origin.coords),
        UnitQuaternion::from_rotation_matrix(&camera_from_world_rotation),
    )
    .inverse()
}

fn class(name: &str) -> ClassDef {
    ModelStore::open(Path::new(MODELS))
        .unwrap()
        .classes()
        .unwrap()[name]
        .clone()
}

fn perceive(frame: &Frame, class: &ClassDef) -> Perception {
    perceive_frames_with(
        std::slice::from_ref(frame),
        &FusionConfig::default(),
        class,
        &Default::default(),
        &ExtractConfig::default(),
        &PerceiveOptions::default(),
    )
    .unwrap()
}

fn radius(axis: &RevolutionAxis, p: &Point3) -> f64 {
    let v = p - axis.point;
    (v - axis.direction * v.dot(&axis.direction)).norm()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn one_real_view_gives_a_mug_whose_far_side_exists() {
    let Some((frame, class_name)) = pcl_mug_frame() else {
        return;
    };
    let class = class(&class_name);
    let perception = perceive(&frame, &class);
    assert!(
        perception.keypoints.missing.is_empty(),
        "{:?}",
        perception.keypoints
    );
    let completion = perception.completion.as_ref().unwrap();
    let axis = completion
        .applied
        .iter()
        .find_map(|a| a.axis)
        .expect("the cup's body is revolved");
    let fitted = axis.fitted_radius_m.expect("the circle fit is usable");
    let surface = &perception.extraction.surface;
    let camera = Point3::from(frame.world_from_camera.translation.vector);
    let toward = camera - axis.point;
    let toward = (toward - axis.direction * toward.dot(&axis.direction)).normalize();
    let side = |p: &Point3| (p - axis.point).dot(&toward);
    let body = |p: &Point3| radius(&axis, p) < 1.3 * fitted && p.z > 0.01;
    let observed: Vec<f64> = surface
        .points
        .iter()
        .zip(&surface.origin)
        .filter(|(p, o)| **o == PointOrigin::Observed && body(p) && side(p) > 0.5 * fitted)
        .map(|(p, _)| radius(&axis, p))
        .collect();
    let far: Vec<f64> = surface
        .points
        .iter()
        .zip(&surface.origin)
        .filter(|(p, o)| **o == PointOrigin::Completed && body(p) && side(p) < -0.5 * fitted)
        .map(|(p, _)| radius(&axis, p))
        .collect();
    let observed_far = surface
        .points
        .iter()
        .zip(&surface.origin)
        .filter(|(p, o)| **o == PointOrigin::Observed && body(p) && side(p) < -0.5 * fitted)
        .count();
    let (r_near, r_far) = (median(observed.clone()), median(far.clone()));
    println!(
        "observed {} completed {} | fitted radius {:.1} mm, visible front {:.1} mm over {} points, completed back {:.1} mm over {} points (observed back points: {observed_far})",
        surface.len() - surface.completed_count(),
        surface.completed_count(),
        fitted * 1e3,
        r_near * 1e3,
        observed.len(),
        r_far * 1e3,
        far.len()
    );
    for a in &completion.applied {
        println!(
            "  {} {}: +{} triangles; {}",
            a.kind, a.link, a.triangles_added, a.note
        );
    }
    assert!(
        far.len() > 300,
        "the far side has {} completed points",
        far.len()
    );
    // What the view saw of the back is the inner wall, through the opening.
    assert!(
        far.len() > observed_far,
        "the far side was mostly seen, not completed"
    );
    assert!(
        (r_far - r_near).abs() < 0.004,
        "radius back {r_far} vs front {r_near}"
    );
    assert!(
        (0.03..0.06).contains(&fitted),
        "fitted radius {fitted} m is not a mug's"
    );
}

/// Plans `task` on the completed single-view mug; returns the report, the body's axis and
/// the handle keypoint.
fn plan_on_the_mug(task: &str) -> Option<(PlanReport, RevolutionAxis, Point3)> {
    let (frame, class_name) = pcl_mug_frame()?;
    Some(plan_on(&frame, &class_name, task))
}

/// Plans `task` on the single view `frame` of a `class_name` as a session does
/// (`pipeline::ObjectSession`: fusion, completion, the scene with its unknown space, the
/// completed mesh, the cup's rim and the class's densities), closing against unknown space.
fn plan_on(frame: &Frame, class_name: &str, task: &str) -> (PlanReport, RevolutionAxis, Point3) {
    let class = class(class_name);
    let models = Path::new(MODELS);
    let store = ModelStore::open(models).unwrap();
    let gripper = Gripper::load(&models.join("grippers/panda_hand.json")).unwrap();
    let robot = Robot::from_urdf(&models.join("robots/panda.urdf")).unwrap();
    let table = Plane::table_z0();
    let reach = Reachability::new(
        Arc::new(robot),
        default_world_from_base(),
        gripper.flange_from_tcp().unwrap(),
    )
    .with_table(Some(table));
    let registry = ModelRegistry::load(&store).unwrap();
    let model = registry.resolve(&class.name, task).unwrap();
    let mut session = ObjectSession::new(
        Arc::new(class),
        table,
        FusionConfig::default(),
        MemoryBudget::unlimited(),
    )
    .unwrap();
    session
        .integrate(Observation {
            frame: frame.clone(),
            keypoints_3d: Default::default(),
        })
        .unwrap();
    let planned = session
        .plan(&PlanRequest {
            model: Some(&model as &dyn TaskScorer),
            gripper: &gripper,
            reach: &reach,
            config: PlannerConfig {
                close_against_unknown: true,
                ..PlannerConfig::default()
            },
        })
        .unwrap();
    let perception = &planned.perception;
    let axis = perception
        .completion
        .as_ref()
        .and_then(|c| c.applied.iter().find_map(|a| a.axis))
        .expect("the cup's body is revolved");
    let handle = perception.keypoints.keypoints["handle"];
    let report = planned.report;
    let output = &report.output;
    println!(
        "{task}: {} grasps, dropped {:?}; fitted body radius {:.1} mm, handle keypoint {:.3?}",
        output.grasps.len(),
        output.dropped,
        axis.fitted_radius_m.unwrap_or(f64::NAN) * 1e3,
        handle.coords.as_slice(),
    );
    if let Some(g) = output.grasps.first() {
        let s = &g.score;
        println!(
            "  best: total {:.3}, P1 {:.3} P2 {:.3} P3 {:.3} P4 {:.3}, width {:.1} mm, approach {:.2?}",
            s.total,
            s.p1,
            s.p2,
            s.p3,
            s.p4,
            g.width_m * 1e3,
            (g.world_from_tcp.rotation * Vector3::z()).as_slice(),
        );
        for c in &g.contacts {
            println!(
                "  contact {:.3?}: {:.1} mm from the axis, {:.1} mm from the handle keypoint",
                c.point.coords.as_slice(),
                radius(&axis, &c.point) * 1e3,
                (c.point - handle).norm() * 1e3
            );
        }
    }
    (report, axis, handle)
}

/// A contact farther than this outside the body's fitted radius is off the body, metres.
const OFF_BODY_M: f64 = 0.01;

/// A contact on the handle is within this distance of the handle keypoint (its outermost
/// point; the loop is some 5 cm tall), metres.
const NEAR_HANDLE_M: f64 = 0.035;

/// A body contact is at least this far from the handle keypoint, metres.
const CLEAR_OF_HANDLE_M: f64 = 0.03;

/// The best pour grasp holds (P1, P4 > 0), suits the task, and both its contacts are on the
/// handle: off the body and near the handle keypoint.
fn assert_on_the_handle(report: &PlanReport, axis: &RevolutionAxis, handle: &Point3) {
    let body = axis.fitted_radius_m.unwrap();
    let best = report.output.grasps.first().expect("a pour grasp");
    assert!(
        best.score.p1 > 0.0 && best.score.p4 > 0.0,
        "{:?}",
        best.score
    );
    assert!(best.score.p3 >= PlannerConfig::default().p3_floor);
    for c in &best.contacts {
        assert!(
            radius(axis, &c.point) > body + 0.5 * OFF_BODY_M
                && (c.point - handle).norm() < NEAR_HANDLE_M,
            "a contact is not on the handle: {:?}",
            best.contacts
        );
    }
}

/// The best handover grasp holds, suits the task, and both its contacts are on the body (or
/// its rim): within the body's radius and clear of the handle.
fn assert_on_the_body(report: &PlanReport, axis: &RevolutionAxis, handle: &Point3) {
    let body = axis.fitted_radius_m.unwrap();
    let best = report.output.grasps.first().expect("a handover grasp");
    assert!(
        best.score.p1 > 0.0 && best.score.p4 > 0.0,
        "{:?}",
        best.score
    );
    assert!(best.score.p3 >= PlannerConfig::default().p3_floor);
    for c in &best.contacts {
        assert!(
            radius(axis, &c.point) < body + OFF_BODY_M
                && (c.point - handle).norm() > CLEAR_OF_HANDLE_M,
            "a contact is off the body: {:?}",
            best.contacts
        );
    }
}

#[test]
fn pouring_from_one_real_view_grasps_the_handle() {
    let Some((report, axis, handle)) = plan_on_the_mug("pour") else {
        return;
    };
    assert_on_the_handle(&report, &axis, &handle);
}

#[test]
#[ignore = "planner: no handover grasp; the body is too wide for the hand and every rim pinch stops on the wall's unseen, uncompleted face (too_wide 75, unobserved_contact 42, no_contact 30, object_collision 9, friction_cone 3 of 135 + 24); README, Known problems"]
fn a_handover_from_one_real_view_grasps_the_body() {
    let Some((report, axis, handle)) = plan_on_the_mug("handover") else {
        return;
    };
    assert_on_the_body(&report, &axis, &handle);
}

/// The PCL frame WITHOUT a mask, segmented from its depth (`keygrasp::segment`), in a
/// world frame built on the fitted table; with the segmentation and the hand-fitted plane.
fn pcl_mug_maskless() -> Option<(Frame, String, Segmentation, (Point3, Vector3))> {
    let (mut frame, fixture, hand) = pcl_mug_raw()?;
    let segmentation = segment_frame(&frame, &SegmentConfig::default()).unwrap();
    let (width, height) = (frame.intrinsics.width, frame.intrinsics.height);
    let mut sum = Vector3::zeros();
    let mut count = 0usize;
    for y in 0..height {
        for x in 0..width {
            if segmentation.mask.is_object(x, y) {
                if let Some(d) = frame.depth.get_m(x, y) {
                    sum += frame
                        .intrinsics
                        .backproject(x as f64, y as f64, d as f64)
                        .coords;
                    count += 1;
                }
            }
        }
    }
    let centre = Point3::from(sum / count as f64);
    frame.world_from_camera = table_world_from_camera(&segmentation.table_in_camera, &centre);
    frame.mask = Some(segmentation.mask.clone());
    frame.validate().unwrap();
    Some((frame, fixture.object_class, segmentation, hand))
}

#[test]
fn without_a_mask_the_mug_and_its_table_are_found() {
    let Some((_, _, s, (on_table, normal))) = pcl_mug_maskless() else {
        return;
    };
    let fitted = &s.table_in_camera;
    let angle_deg = fitted
        .normal_in_camera
        .dot(&normal)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    // The two planes' distance where the mug stands (the hand fit's centroid is under it).
    let offset_mm = fitted.height_m(&on_table).abs() * 1e3;
    println!(
        "segmented: cluster {} of {}, {} px ({}); plane {:.2}° and {:.1} mm from the hand fit, rms {:.1} mm over {} points",
        s.chosen,
        s.clusters.len(),
        s.pixel_count(),
        s.reason,
        angle_deg,
        offset_mm,
        fitted.rms_m * 1e3,
        fitted.inliers
    );
    assert!(angle_deg < 2.0, "{angle_deg}° from the hand-fitted table");
    assert!(
        offset_mm < 10.0,
        "{offset_mm} mm from the hand-fitted table"
    );
    assert!(s.reason.contains("top, bottom, handle"), "{}", s.reason);
    // The hand-made mask's pixels are (nearly all) the segmented ones, and few more.
    let (hand_mask, _) = pcl_mug_frame().unwrap();
    let hand_mask = hand_mask.mask.unwrap();
    let both = hand_mask
        .object
        .iter()
        .zip(&s.mask.object)
        .filter(|(a, b)| **a && **b)
        .count();
    let hand_count = hand_mask.object.iter().filter(|&&b| b).count();
    println!(
        "hand mask {hand_count} px, segmented {} px, both {both}",
        s.pixel_count()
    );
    assert!(both as f64 > 0.9 * hand_count as f64);
    assert!((s.pixel_count() as f64) < 1.15 * hand_count as f64);
}

#[test]
fn without_a_mask_pouring_grasps_the_handle() {
    let Some((frame, class_name, _, _)) = pcl_mug_maskless() else {
        return;
    };
    let (report, axis, handle) = plan_on(&frame, &class_name, "pour");
    assert_on_the_handle(&report, &axis, &handle);
}

#[test]
#[ignore = "planner: as with the hand-made mask (too_wide 74, unobserved_contact 45, no_contact 36, object_collision 3, friction_cone 1 of 135 + 24)"]
fn without_a_mask_a_handover_grasps_the_body() {
    let Some((frame, class_name, _, _)) = pcl_mug_maskless() else {
        return;
    };
    let (report, axis, handle) = plan_on(&frame, &class_name, "handover");
    assert_on_the_body(&report, &axis, &handle);
}

#[test]
fn a_keypoint_over_missing_depth_is_an_error_naming_it() {
    let Some((mut frame, class_name)) = pcl_mug_frame() else {
        return;
    };
    // Left of the mug the stereo matcher found nothing: the window around this pixel holds
    // no valid depth.
    for kp in &mut frame.keypoints_2d {
        if kp.name == "handle" {
            (kp.u, kp.v) = (322.0, 285.0);
        }
    }
    let err = perceive_frames_with(
        std::slice::from_ref(&frame),
        &FusionConfig::default(),
        &class(&class_name),
        &Default::default(),
        &ExtractConfig::default(),
        &PerceiveOptions::default(),
    )
    .unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(
            err,
            keygrasp::pipeline::PerceiveError::Keypoints(keygrasp::keypoints::KeypointError::NoDepth { ref name, .. }) if name == "handle"
        ),
        "{text}"
    );
    assert!(
        text.contains("handle") && text.contains("valid depth"),
        "{text}"
    );
}
