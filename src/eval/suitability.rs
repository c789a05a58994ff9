//! Task suitability from ground-truth part labels (sec. IV-A b: "a grasp is suitable for
//! handover if it leaves the handle unobstructed ...", judged visually in the paper; here by
//! the labels of `sim::task_region`). A grasp suits a task when both fingers' first contacts
//! are on the task's grasp parts, no contact patch touches a keep-clear part, and no box of
//! the closed hand (palm and both fingers) comes within [`FOOTPRINT_MARGIN_M`] of a
//! keep-clear part — the hand's footprint must leave room for the receiver's hand, the
//! working end or the liquid.

use super::judge::Verdict;
use super::EvalError;
use crate::geometry::{Isometry3, TriMesh};
use crate::grasp::Gripper;
use crate::sim::{task_region, SimObject};
use nalgebra::Translation3;
use parry3d_f64::query;
use parry3d_f64::shape::Cuboid;

/// How close a hand box may come to a keep-clear part, metres: 5 mm is about the room a
/// receiving hand or a tool's working contact needs to be "unobstructed".
pub const FOOTPRINT_MARGIN_M: f64 = 0.005;

/// Whether a judged grasp suits a task, and why not.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Suitability {
    /// The task.
    pub task: String,
    /// True when every criterion is met.
    pub suitable: bool,
    /// What failed (empty when suitable).
    pub reasons: Vec<String>,
    /// Closest distance of the hand to a keep-clear part, metres (infinite if none).
    pub keep_clear_distance_m: f64,
}

/// Judges the task suitability of a grasp whose verdict has two contacts.
pub fn suitability(
    object: &SimObject,
    task: &str,
    verdict: &Verdict,
    world_from_tcp: &Isometry3,
    gripper: &Gripper,
) -> Result<Suitability, EvalError> {
    let region = task_region(&object.class, task).ok_or_else(|| EvalError::UnknownTask {
        class: object.class.clone(),
        task: task.to_string(),
    })?;
    let mut reasons = Vec::new();
    if verdict.contacts.len() != 2 {
        reasons.push("the grasp has no two contacts".to_string());
    }
    for (i, c) in verdict.contacts.iter().enumerate() {
        if !region.grasp_parts.contains(&c.part) {
            reasons.push(format!(
                "finger {i} is on the {} (wants {:?})",
                c.part, region.grasp_parts
            ));
        }
        for p in &c.parts {
            if region.keep_clear_parts.contains(p) {
                reasons.push(format!("finger {i} touches the {p}, which must stay clear"));
            }
        }
    }
    let keep_clear: Vec<[u32; 3]> = (0..object.mesh.triangles.len())
        .filter(|&t| {
            region
                .keep_clear_parts
                .iter()
                .any(|p| p == object.part_name(t))
        })
        .map(|t| object.mesh.triangles[t])
        .collect();
    let mut keep_clear_distance_m = f64::INFINITY;
    if !keep_clear.is_empty() && !verdict.contacts.is_empty() {
        let mesh = TriMesh::new(object.mesh.vertices.clone(), keep_clear)?.to_parry()?;
        let identity = Isometry3::identity();
        for (tcp_from_box, shape) in closed_boxes(gripper, verdict.closed_pad_y_m) {
            let world_from_box = world_from_tcp * tcp_from_box;
            let d = query::distance(&world_from_box, &shape, &identity, &mesh).map_err(|_| {
                EvalError::InvalidConfig("parry cannot measure box–mesh distance".into())
            })?;
            keep_clear_distance_m = keep_clear_distance_m.min(d);
        }
        if keep_clear_distance_m < FOOTPRINT_MARGIN_M {
            reasons.push(format!(
                "the hand comes within {:.1} mm of {:?}",
                keep_clear_distance_m * 1e3,
                region.keep_clear_parts
            ));
        }
    }
    Ok(Suitability {
        task: task.to_string(),
        suitable: reasons.is_empty(),
        reasons,
        keep_clear_distance_m,
    })
}

/// The palm boxes and both finger boxes with the fingers at their closed positions.
fn closed_boxes(gripper: &Gripper, pad_y_m: [f64; 2]) -> Vec<(Isometry3, Cuboid)> {
    let mut boxes: Vec<(Isometry3, Cuboid)> = gripper
        .palm_boxes
        .iter()
        .map(|b| {
            (
                Isometry3::from(Translation3::from(b.centre())),
                Cuboid::new(b.half_extents()),
            )
        })
        .collect();
    let fb = &gripper.finger_box;
    let c = fb.centre();
    for (side, y) in [(1.0, pad_y_m[0]), (-1.0, pad_y_m[1])] {
        let centre = nalgebra::Vector3::new(c.x, y + side * c.y, c.z);
        boxes.push((
            Isometry3::from(Translation3::from(centre)),
            Cuboid::new(fb.half_extents()),
        ));
    }
    boxes
}
