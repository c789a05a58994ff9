//! The grasp planner of sec. III-B and III-D: a gripper described by data, the criteria
//! P1–P3 (eq. 2–5), sampling of starting points ∝ T_i, closing the fingers on the
//! reconstructed mesh, collision and reachability checks, and local optimisation of the best
//! candidate.
//!
//! Where this departs from the paper, and why:
//! - **Closing.** The paper closes the hand with Eigengrasps in GraspIt. For a parallel-jaw
//!   hand the eigengrasp is the single closing axis, so we close each finger along the TCP's
//!   y axis by casting rays over its pad onto the extraction's mesh (parry). The first pad ray
//!   to touch stops the finger; the rays touching within the pad's compliance form the
//!   contact (see P1 below). The TCP is then re-centred between the two contacts, as the
//!   coupled jaws of a real hand would push the object (or the arm would follow).
//! - **What the fingers close on.** A reconstruction's underside and far side are never
//!   observed. On a scene fused from cameras (`PlanningScene::set_space`) the fingers close
//!   on the observed and the completed mesh, and treat the pSDF's unknown space near the
//!   object as possibly solid (`unknown`): inside the recovered shape, or within 1 cm of
//!   observed surface. A finger that meets such space before a surface stops on nothing
//!   known and the pose is dropped; a hand box overlapping it collides. A contact on
//!   completed surface takes the completed points' larger c_i into P2. A surface not fused
//!   from cameras (no space map) is completed down to the table under its lower rims
//!   (`support`) instead, and a contact on that completion counts only within 6 mm of seen
//!   surface, with the seen surface's normal made level.
//! - **Candidates.** Level closing axes, a second axis across the surface's footprint, and
//!   several depths along the approach per candidate (`candidates`): the paper's single pose
//!   per sample closes, on a tabletop object, through the table or the unseen underside.
//! - **Contact normals** are fitted to the patch the pad touches, not one sample's: a plane
//!   through the recovered points under the pad's whole footprint (within 1 mm of the
//!   contact along the push), weighted by 1/c_i; a strip too thin to fix a plane (a 6 mm
//!   shaft) takes the 1/c_i-weighted mean normal of its points. A single pSDF normal is tens
//!   of degrees noisy where the views were grazing.
//! - **The fingertip ray.** Where a finger's centre and corner rays find nothing, the pads
//!   close again with a ray along the fingertip's line as well, so a knife, spatula or spoon handle lying flat, lower than the
//!   corner rays reach at the deepest pose the table allows, is pinched from above with the
//!   fingertips within a few millimetres of the table (the gripper file's finger box and pad
//!   give the line).
//! - **Only two-finger parallel hands** are planned for; a gripper file with another finger
//!   count is rejected with an error that says so, rather than planned for wrongly.
//! - **P3 (eq. 5)** is stated per constraint, not per contact. With one constraint per
//!   (class, task) we evaluate T at every contact (the nearest surface point's T) and take the
//!   geometric mean: it is zero if any finger is off the task region (as a product would be)
//!   but stays on the scale of a single T, so the weights keep their meaning for any number of
//!   fingers.
//! - **P1 (eq. 3)** uses θ as the friction cone's full aperture, exactly as the equation
//!   reads: a contact is inside the cone when |π − α| < θ/2. θ comes from the gripper file's
//!   pad friction, θ/2 = atan(μ) (Coulomb's cone): the paper's θ = 0.54 rad is μ = tan(0.27)
//!   ≈ 0.28, while the Panda's rubber pads have μ = 0.5, θ = 0.93 rad, the coefficient the
//!   evaluation's judge uses. `PlannerConfig::friction_cone_rad` still sets θ explicitly. α is measured against the line
//!   joining the two contacts, not the closing axis: contacts offset across the axis make the
//!   squeeze turn the object unless that line is inside both cones (the antipodal condition).
//!   A finger's contact is the centroid of its pad rays that touch within the pad's 1 mm
//!   compliance, as the evaluation's judge takes it. Candidates outside the cone (P1 = 0) are
//!   dropped rather than returned with a low score, so every returned grasp is force-closing
//!   in the paper's sense.
//! - **P2 (eq. 4)**: the factor (1 − 3u) is clamped to [0, 1] because a noisy variation
//!   estimate can exceed 1/3 by a hair.
//! - **P4, the weight (not in the paper)** (`mass`): the centre of mass is estimated from
//!   the completed shape and the class's per-part densities, and a grasp scores 1 − the
//!   friction utilisation of its pads carrying the weight (gravity torque about the contact
//!   line against the pads' torsional and tangential friction at the gripper's rated force).
//!   Eq. 2 becomes `(1 − w4)(w1·P1 + w2·P2 + w3·P3) + w4·P4`, so the paper's three weights
//!   keep their ratios; a grasp with P4 = 0 is dropped. The paper's baseline keeps w4 = 0
//!   and drops nothing for P4 (the evaluation reports a "baseline + P4" beside it). P4 is
//!   physical: it changes with size and gravity, where T_i is invariant (H3).
//! - **Refusals (not in the paper).** A task plan returns only grasps whose P3 reaches a
//!   floor (0.2); when none does, the output is an explicit refusal naming the criterion
//!   (P3, P4 or no candidate at all) with the drop counts, and the best grasp found is
//!   offered apart, marked not task-suitable, never as a task grasp.
//! - **Reachability** is the last check (it costs an IK solve per pose): a grasp is kept only
//!   if the arm reaches it and a pre-grasp pose 10 cm back along the approach axis.

pub mod analytic;
mod candidates;
mod closing;
mod config;
mod criteria;
mod gripper;
mod hand;
mod json;
mod mass;
mod optimise;
mod patch;
mod planner;
mod refusal;
mod rim;
mod sampling;
mod scene;
mod support;
mod unknown;

pub use candidates::{advanced, candidate_start, closing_axes, ClosingAxis};
pub use closing::{close_fingers, CloseFailure, ClosedGrasp};
pub use config::{PlannerConfig, DEFAULT_P4_WEIGHT, DEFAULT_WEIGHTS};
pub use criteria::{p1_contact_angle, p2_surface_quality, p3_task, Weights};
pub use gripper::{BoxSpec, Gripper, PadSpec};
pub use hand::HandGeometry;
pub use json::{ContactJson, GraspJson, MassJson, PlanOutputJson, RefusalJson, ScoreJson};
pub use mass::{
    contact_patch_radius_m, hold_utilisation, p4_hold, volume_samples, DensitySource, MassEstimate,
    PadGrip, VolumeSample, UNIFORM_DENSITY_KG_M3,
};
pub use planner::{plan, plan_in_scene, ArmReach};
pub use rim::Rim;
pub use sampling::sample_without_replacement;
pub use scene::PlanningScene;
pub use support::{table_walls, ClosingMesh};
pub use unknown::{UnknownProbe, NEAR_OBSERVED_M};

use crate::geometry::{Isometry3, Point3, Vector3};
use std::collections::BTreeMap;

/// Why planning failed (as opposed to individual candidates being dropped, which is counted
/// in [`PlanOutput::dropped`]).
#[derive(Debug, thiserror::Error)]
pub enum GraspError {
    /// A gripper file could not be read.
    #[error("cannot read gripper file {path}: {source}")]
    GripperIo {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A gripper file is not valid JSON of the expected shape.
    #[error("gripper file {path} is not a valid gripper description: {message}")]
    GripperParse {
        /// The file.
        path: String,
        /// What serde said.
        message: String,
    },
    /// A gripper description has impossible values.
    #[error("invalid gripper '{name}': {reason}")]
    InvalidGripper {
        /// The gripper's name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// The planner's configuration is unusable.
    #[error("invalid planner configuration: {0}")]
    InvalidConfig(String),
    /// The surface is empty or inconsistent.
    #[error("invalid surface: {0}")]
    Surface(#[from] crate::geometry::SurfaceError),
    /// The mesh cannot be used for ray casts and collision tests.
    #[error("invalid mesh: {0}")]
    Mesh(#[from] crate::geometry::MeshError),
    /// The task scores do not match the surface.
    #[error("task scores: {0}")]
    TaskScores(String),
}

/// Why a candidate was dropped, in the order of the checks: a candidate tried at several
/// depths reports the furthest check any depth reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum DropReason {
    /// The second finger made no contact.
    NoContact,
    /// The object is wider than the opening range along the closing axis.
    TooWide,
    /// The contacts are closer than the smallest opening.
    TooNarrow,
    /// The hand at the pre-closing opening goes below the table plane.
    TableCollision,
    /// A finger stops where nothing is known: on unknown space near the object that may be
    /// solid (`unknown`), or, on a scene without a space map, on a wall of the table
    /// completion farther than 6 mm from any seen surface.
    UnobservedContact,
    /// A contact is outside the friction cone (P1 = 0).
    FrictionCone,
    /// The pads cannot hold the estimated weight at these contacts (P4 = 0).
    CannotHold,
    /// The hand at the pre-closing opening overlaps the reconstructed mesh, or unknown
    /// space near the object that may be solid.
    ObjectCollision,
    /// The arm reaches the grasp or its pre-grasp pose only outside its limits, or not at all.
    Unreachable,
    /// A task plan's grasp whose P3 is below `PlannerConfig::p3_floor`: it holds, but not
    /// where the task needs it (offered apart as not task-suitable, never as a task grasp).
    BelowP3Floor,
}

impl DropReason {
    /// Every reason, in the order of the checks.
    pub const ALL: [DropReason; 10] = [
        DropReason::NoContact,
        DropReason::TooWide,
        DropReason::TooNarrow,
        DropReason::TableCollision,
        DropReason::UnobservedContact,
        DropReason::FrictionCone,
        DropReason::CannotHold,
        DropReason::ObjectCollision,
        DropReason::Unreachable,
        DropReason::BelowP3Floor,
    ];

    /// The reason whose [`DropReason::key`] is `key`.
    pub fn from_key(key: &str) -> Option<DropReason> {
        DropReason::ALL.into_iter().find(|r| r.key() == key)
    }

    /// The key used in [`PlanOutput::dropped`].
    pub fn key(&self) -> &'static str {
        match self {
            DropReason::NoContact => "no_contact",
            DropReason::TooWide => "too_wide",
            DropReason::TooNarrow => "too_narrow",
            DropReason::TableCollision => "table_collision",
            DropReason::UnobservedContact => "unobserved_contact",
            DropReason::ObjectCollision => "object_collision",
            DropReason::FrictionCone => "friction_cone",
            DropReason::CannotHold => "p4_cannot_hold",
            DropReason::Unreachable => "unreachable",
            DropReason::BelowP3Floor => "p3_below_floor",
        }
    }
}

/// A finger's contact with the object, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Where the finger pad touches the reconstructed mesh, metres.
    pub point: Point3,
    /// Outward unit surface normal there (from the nearest recovered surface point).
    pub normal: Vector3,
}

/// The score breakdown of eq. 2 with our P4: `total = (1 − w4)(w1·p1 + w2·p2 + w3·p3) + w4·p4`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Score {
    /// Weighted total P(S | x, g) in [0, 1].
    pub total: f64,
    /// Contact angle against the friction cone (eq. 3).
    pub p1: f64,
    /// Surface recovery quality at the contacts (eq. 4).
    pub p2: f64,
    /// Task suitability at the contacts (eq. 5). Reported in baseline mode too when task
    /// scores are available, but then weighted by zero.
    pub p3: f64,
    /// The pads hold the estimated weight (`mass`): 1 − the worse pad's friction
    /// utilisation. Reported in the paper's baseline too, but then weighted by zero.
    pub p4: f64,
}

/// One planned grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasp {
    /// TCP pose (Franka convention: origin between the fingertips, z = approach into the
    /// object, y = closing axis).
    pub world_from_tcp: Isometry3,
    /// Opening before closing, metres (the contact width plus the approach clearance,
    /// capped by the gripper's opening range).
    pub width_m: f64,
    /// The finger contacts, +y finger first.
    pub contacts: Vec<Contact>,
    /// Score breakdown.
    pub score: Score,
    /// The arm's joint solution for `world_from_tcp` (radians).
    pub joints: [f64; 7],
}

/// Why a plan returned no grasp (for a task: no task-suitable grasp).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RefusalReason {
    /// Grasps were found, but every one's P3 is below the configured floor.
    P3BelowFloor,
    /// Every candidate that closed inside the friction cone was dropped by P4: the pads
    /// cannot hold the object's weight there.
    P4CannotHold,
    /// No candidate passed the checks (the drop counts say which failed).
    NoCandidate,
}

impl RefusalReason {
    /// The key on the wire.
    pub fn key(&self) -> &'static str {
        match self {
            RefusalReason::P3BelowFloor => "p3_below_floor",
            RefusalReason::P4CannotHold => "p4_cannot_hold",
            RefusalReason::NoCandidate => "no_candidate",
        }
    }
}

/// An explicit "no (task-suitable) grasp": the reason, in words and as a key, with the drop
/// counts of [`PlanOutput::dropped`] alongside.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    /// Which criterion refused.
    pub reason: RefusalReason,
    /// A sentence for people: what was found and why it is not returned.
    pub message: String,
}

/// The planner's result.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlanOutput {
    /// Grasps ranked best first; the first is the locally optimised best candidate. For a
    /// task-guided plan only task grasps (P3 at or above the floor) are here.
    pub grasps: Vec<Grasp>,
    /// Set when `grasps` is empty: why.
    pub refusal: Option<Refusal>,
    /// With a refusal for P3: the best grasp found, which holds by the planner's checks but
    /// is **not task-suitable**; never a task grasp.
    pub not_task_suitable: Option<Grasp>,
    /// The mass estimate P4 used (`None`: the completed shape had no volume, P4 unused).
    pub mass: Option<MassEstimate>,
    /// How many candidates were dropped, by reason (see [`DropReason::key`]).
    pub dropped: BTreeMap<String, usize>,
    /// Wall time per stage, milliseconds.
    pub timings_ms: BTreeMap<String, f64>,
}

impl PlanOutput {
    /// One line for people: the best grasp's score breakdown, or the refusal.
    pub fn breakdown_line(&self) -> String {
        match (self.grasps.first(), &self.refusal) {
            (Some(g), _) => {
                let s = g.score;
                format!(
                    "P1 {:.2} · P2 {:.2} · P3 {:.2} · P4 {:.2}",
                    s.p1, s.p2, s.p3, s.p4
                )
            }
            (None, Some(r)) => format!("refused ({})", r.reason.key()),
            (None, None) => "no grasp".to_string(),
        }
    }
}

#[cfg(test)]
mod tests;
