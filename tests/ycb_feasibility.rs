//! Which task grasps on a real scan can hold at all: a brute-force sweep of top-down pinches
//! over the scanned object, each judged on the true mesh (the evaluation's quasi-static
//! judge) and for task suitability. It tells a planner that refuses apart from one that
//! misses grasps that exist. Reads the scans from ../shared/data/ycb; skipped where absent.
//!
//! `cargo test --release --test ycb_feasibility -- --ignored --nocapture` prints the sweep
//! for the objects whose task rows miss (hammer, mug).

use keygrasp::eval::{suitability, Judge, JudgeConfig, Verdict};
use keygrasp::geometry::{Isometry3, Plane, Point3, Vector3};
use keygrasp::grasp::Gripper;
use keygrasp::sim::ycb::{YcbCatalog, YCB_CATALOG_FILE};
use keygrasp::sim::SimObject;
use std::path::{Path, PathBuf};

const SCANS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/ycb");
const MODELS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

fn scans() -> Option<PathBuf> {
    let dir = PathBuf::from(SCANS);
    if dir.join("048_hammer.stl").exists() {
        Some(dir)
    } else {
        eprintln!("skipping: {SCANS} not found");
        None
    }
}

/// Counts of a sweep.
#[derive(Debug, Default, Clone, Copy)]
struct Sweep {
    /// Poses whose fingers found two contacts.
    touched: usize,
    /// Of them, held by the judge.
    held: usize,
    /// Suitable for the task (held or not).
    suitable: usize,
    /// Held and suitable.
    held_suitable: usize,
    /// Least utilisation among the suitable grasps that did not fail the cone.
    best_suitable_utilisation: f64,
}

/// A top-down pinch at `centre` (TCP), closing along the level direction at `yaw_rad`.
fn top_down(centre: Point3, yaw_rad: f64) -> Isometry3 {
    let y_axis = Vector3::new(yaw_rad.cos(), yaw_rad.sin(), 0.0);
    let z_axis = -Vector3::z();
    let x_axis = y_axis.cross(&z_axis);
    let rotation = nalgebra::Rotation3::from_basis_unchecked(&[x_axis, y_axis, z_axis]);
    Isometry3::from_parts(
        centre.coords.into(),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// Every top-down pinch over the object's footprint on a 4 mm grid, 12 closing directions,
/// TCP heights from 4 mm to the top in 4 mm steps, opened fully; one count per task.
fn sweep(object: &SimObject, gripper: &Gripper, tasks: &[&str]) -> Vec<Sweep> {
    let judge =
        Judge::new(object, &Plane::table_z0(), gripper, JudgeConfig::default()).expect("judge");
    let (mut lo, mut hi) = (Point3::new(1.0, 1.0, 1.0), Point3::new(-1.0, -1.0, -1.0));
    for v in &object.mesh.vertices {
        lo = lo.inf(v);
        hi = hi.sup(v);
    }
    let mut out = vec![
        Sweep {
            best_suitable_utilisation: f64::INFINITY,
            ..Sweep::default()
        };
        tasks.len()
    ];
    let step = 0.004;
    let nx = ((hi.x - lo.x) / step).ceil() as usize;
    let ny = ((hi.y - lo.y) / step).ceil() as usize;
    let nz = (hi.z / step).floor().max(1.0) as usize;
    for ix in 0..=nx {
        for iy in 0..=ny {
            for iz in 1..=nz {
                let centre = Point3::new(
                    lo.x + ix as f64 * step,
                    lo.y + iy as f64 * step,
                    iz as f64 * step,
                );
                for k in 0..12 {
                    let pose = top_down(centre, k as f64 * std::f64::consts::PI / 12.0);
                    let verdict: Verdict = judge.judge(&pose, gripper.opening_max_m);
                    if verdict.contacts.len() != 2 {
                        continue;
                    }
                    let held = verdict.holds();
                    for (task, out) in tasks.iter().zip(out.iter_mut()) {
                        out.touched += 1;
                        let suits = suitability(object, task, &verdict, &pose, gripper)
                            .map(|s| s.suitable)
                            .unwrap_or(false);
                        out.held += held as usize;
                        out.suitable += suits as usize;
                        out.held_suitable += (held && suits) as usize;
                        if suits {
                            if let Some(h) = &verdict.hold {
                                out.best_suitable_utilisation =
                                    out.best_suitable_utilisation.min(h.utilisation);
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

fn gripper() -> Gripper {
    Gripper::load(&Path::new(MODELS).join("grippers/panda_hand.json")).expect("gripper")
}

#[test]
#[ignore = "a sweep of some 10^5 judged poses per object: run with --release --ignored"]
fn print_the_top_down_sweep_of_every_object_and_task() {
    let Some(dir) = scans() else {
        return;
    };
    let catalog = YcbCatalog::load(&Path::new(MODELS).join(YCB_CATALOG_FILE)).expect("catalog");
    let gripper = gripper();
    for entry in catalog
        .objects
        .iter()
        .filter(|e| ["048_hammer", "025_mug"].contains(&e.id.as_str()))
    {
        let y = catalog.build(&entry.id, &dir).expect("build");
        let tasks: &[&str] = match y.object.class.as_str() {
            "cup" => &["handover", "pour"],
            _ => &["handover", "tool_use"],
        };
        for (task, s) in tasks.iter().zip(sweep(&y.object, &gripper, tasks)) {
            println!("{} {task}: {s:?}", entry.id);
        }
    }
}
