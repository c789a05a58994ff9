//! The planner's output as the JSON object of issue 4 (`keygrasp plan --json`, and what the
//! service returns): poses as `{"translation", "rotation_xyzw"}`, vectors as arrays.

use super::{Contact, Grasp, PlanOutput, Score};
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

/// The whole plan on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanOutputJson {
    /// Ranked grasps.
    pub grasps: Vec<GraspJson>,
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
            grasps: p.grasps.iter().map(GraspJson::from).collect(),
            dropped: p.dropped.clone(),
            timings_ms: p.timings_ms.clone(),
        }
    }
}
