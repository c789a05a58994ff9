//! The planner's output as the JSON object of issue 4 (`keygrasp plan --json`, and what the
//! service returns): poses as `{"translation", "rotation_xyzw"}`, vectors as arrays.

use super::{Contact, DensitySource, Grasp, PlanOutput, RefusalReason, Score};
use crate::geometry::PoseJson;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A contact on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactJson {
    /// Contact point, world frame, metres.
    pub point: [f64; 3],
    /// Outward unit surface normal.
    pub normal: [f64; 3],
}

/// A score breakdown on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScoreJson {
    /// Eq. 2.
    pub total: f64,
    /// Eq. 3.
    pub p1: f64,
    /// Eq. 4.
    pub p2: f64,
    /// Eq. 5.
    pub p3: f64,
    /// Ours: the pads hold the estimated weight.
    pub p4: f64,
}

/// A grasp on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspJson {
    /// world_from_tcp.
    pub pose: PoseJson,
    /// Opening before closing, metres.
    pub width_m: f64,
    /// Finger contacts.
    pub contacts: Vec<ContactJson>,
    /// Score breakdown.
    pub score: ScoreJson,
    /// Joint solution, radians.
    pub joints: [f64; 7],
}

/// A refusal on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefusalJson {
    /// `p3_below_floor`, `p4_cannot_hold` or `no_candidate`.
    pub reason: RefusalReason,
    /// What was found and why it is not returned.
    pub message: String,
}

/// The mass estimate on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MassJson {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass, world frame, metres.
    pub centre_of_mass: [f64; 3],
    /// Volume of the completed shape, m³.
    pub volume_m3: f64,
    /// `class_parts` or `uniform`.
    pub source: DensitySource,
}

/// The whole plan on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanOutputJson {
    /// True when `grasps` holds at least one (for a task plan: task-suitable) grasp.
    pub found: bool,
    /// Ranked grasps.
    pub grasps: Vec<GraspJson>,
    /// Why no grasp is returned, when none is.
    pub refusal: Option<RefusalJson>,
    /// With a P3 refusal: the best grasp found, which is NOT task-suitable.
    pub not_task_suitable: Option<GraspJson>,
    /// The mass estimate P4 used.
    pub mass: Option<MassJson>,
    /// Dropped candidates by reason.
    pub dropped: BTreeMap<String, usize>,
    /// Per-stage wall time, milliseconds.
    pub timings_ms: BTreeMap<String, f64>,
}

impl From<&Contact> for ContactJson {
    fn from(c: &Contact) -> Self {
        ContactJson {
            point: [c.point.x, c.point.y, c.point.z],
            normal: [c.normal.x, c.normal.y, c.normal.z],
        }
    }
}

impl From<&Score> for ScoreJson {
    fn from(s: &Score) -> Self {
        ScoreJson {
            total: s.total,
            p1: s.p1,
            p2: s.p2,
            p3: s.p3,
            p4: s.p4,
        }
    }
}

impl From<&Grasp> for GraspJson {
    fn from(g: &Grasp) -> Self {
        GraspJson {
            pose: PoseJson::from_isometry(&g.world_from_tcp),
            width_m: g.width_m,
            contacts: g.contacts.iter().map(ContactJson::from).collect(),
            score: ScoreJson::from(&g.score),
            joints: g.joints,
        }
    }
}

impl From<&PlanOutput> for PlanOutputJson {
    fn from(p: &PlanOutput) -> Self {
        PlanOutputJson {
            found: !p.grasps.is_empty(),
            grasps: p.grasps.iter().map(GraspJson::from).collect(),
            refusal: p.refusal.as_ref().map(|r| RefusalJson {
                reason: r.reason,
                message: r.message.clone(),
            }),
            not_task_suitable: p.not_task_suitable.as_ref().map(GraspJson::from),
            mass: p.mass.as_ref().map(|m| MassJson {
                mass_kg: m.mass_kg,
                centre_of_mass: m.centre_of_mass.coords.into(),
                volume_m3: m.volume_m3,
                source: m.source,
            }),
            dropped: p.dropped.clone(),
            timings_ms: p.timings_ms.clone(),
        }
    }
}
