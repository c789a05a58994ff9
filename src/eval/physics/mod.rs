//! A dynamic lift-and-hold judge in a real rigid-body engine (rapier3d-f64, built on the same
//! parry3d-f64 and nalgebra as the rest of the crate): the paper's robot trial of sec. IV
//! ("lift the object 10 cm from the table and hold it for 10 seconds") simulated, as a check
//! on the quasi-static judge of [`super::judge`] / [`super::hold`].
//!
//! The trial, step by step ([`world`] has the engine set-up):
//! 1. The hand is placed at the planned TCP pose, open at the planned width. If any of its
//!    boxes already overlaps the object's convex pieces or the table by more than
//!    [`PhysicsConfig::start_overlap_m`], the grasp fails before anything moves.
//! 2. The trial runs in the TCP frame: the hand stays put, and lifting is the table sinking
//!    while gravity grows by the lift's acceleration (a translating frame has no other
//!    inertial force). Each finger is a body that can only slide along the closing axis (its
//!    guide carries every other load). It closes at [`PhysicsConfig::closing_speed_m_s`]
//!    until it touches, then is pushed with the gripper file's `max_force_n` (70 N for the
//!    Panda) and nothing else, so the squeeze is exactly the rated force. The object is held
//!    fixed while the fingers close, as the planner and the quasi-static judge assume (the
//!    coupled jaws and the arm's compliance centre the hand on the object). Rapier's motorised
//!    joints were tried first: impulse joints let the light fingers tilt and jitter under
//!    70 N, and a multibody rooted on a moving hand does not follow it.
//! 3. The object is released (dynamic, with its true mass, centre of mass and inertia tensor
//!    from [`body`]) and the hand lifts along the table normal by [`PhysicsConfig::lift_m`]
//!    on a minimum-jerk profile over [`PhysicsConfig::lift_s`] (peak 0.06 g), then holds
//!    still for [`PhysicsConfig::hold_s`].
//! 4. Held means the object's point midway between the pads never moved more than
//!    [`PhysicsConfig::max_slip_m`] in the hand's frame and the object never turned more
//!    than [`PhysicsConfig::max_turn_rad`] relative to the hand, over the lift and the hold.
//!
//! Physics choices (and why):
//! - Pad friction is the gripper file's Coulomb coefficient, object on table
//!   [`PhysicsConfig::table_friction`]. Rapier's simplified friction model: one friction
//!   constraint per contact manifold at its centre plus a twist constraint about its normal,
//!   bounded by the same coefficient. Its full Coulomb model (one cone per contact point) was
//!   tried first: with 3–10 points spread over a pad it lets the object creep in torsion
//!   about the closing axis under a fraction of the torque the points' friction can resist
//!   (cups, brushes and screwdrivers turned 10° within a few seconds of hold with torsion
//!   loads of a few N·mm), so it failed grasps that a real pad holds.
//! - 240 Hz steps with 16 solver substeps each: a 0.26 ms substep resolves the pad contact
//!   (below), a falling object moves < 0.2 mm per step, and 11–12 s of simulated time cost
//!   about 2800 steps.
//! - The jaws are coupled once the object is released: the Panda's two fingers ride one
//!   mechanism, so their midpoint is held where it was (a stiff damped spring) while the
//!   squeeze stays the rated force, and slip is measured relative to the pads. Two fingers
//!   pushed independently, with the object between them, float along the closing axis as one
//!   body: the first version let any load along that axis carry all three away, and failed
//!   almost every grasp as a 10 mm "slip".
//! - Contacts are rapier's soft constraints; their natural frequency is set so that a pad
//!   (0.1 kg of moving finger) sinks about 0.3–0.8 mm under 70 N, of the order of the rubber
//!   pad's compliance the quasi-static judge uses (1 mm). The allowed penetration is 0.1 mm.
//! - Gravity is 1 g: the dynamics (lift acceleration included) are simulated, not a load
//!   factor; the quasi-static judge's load factor is this lift's peak (1.06 g).
//!
//! Departures from the paper: a simulated robot, rigid bodies (a pad is a box, the object
//! its convex pieces), the object does not move while the fingers close.

pub mod body;
pub mod world;

pub use body::{solid_inertia, RigidObject};

use crate::geometry::{Isometry3, Plane};
use crate::grasp::Gripper;

/// Why the physics judge could not be set up (a grasp that fails is a [`PhysicsVerdict`]).
#[derive(Debug, thiserror::Error)]
pub enum PhysicsError {
    /// The object cannot be simulated.
    #[error("physics object: {0}")]
    BadObject(String),
    /// A setting is out of range.
    #[error("physics setting: {0}")]
    InvalidConfig(String),
    /// The gripper is invalid.
    #[error("gripper: {0}")]
    Gripper(#[from] crate::grasp::GraspError),
}

/// Settings of the simulated trial (defaults as documented in the module header).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PhysicsConfig {
    /// Pad friction coefficient; `None` takes the gripper file's.
    pub friction_coefficient: Option<f64>,
    /// Friction coefficient of the object (and fingers) on the table.
    pub table_friction: f64,
    /// Step length, seconds.
    pub timestep_s: f64,
    /// Solver substeps per step. Rapier's friction lets a held object creep about the closing
    /// axis by an amount that shrinks with the substeps: over Table I the engine's "turned
    /// in the hand" verdicts on grasps the quasi-static judge holds fell from 90 at 16
    /// substeps to 30 at 48 and 25 at 64 (the limit), which is the numerical error, not the
    /// grasp.
    pub solver_iterations: usize,
    /// Projected Gauss–Seidel passes inside each substep (rapier's
    /// `num_internal_pgs_iterations`): more passes converge the friction impulses of one
    /// substep further, so a held object creeps less.
    pub pgs_iterations: usize,
    /// Rapier's simplified friction (one friction constraint per manifold plus a twist
    /// constraint about its normal) instead of one Coulomb cone per contact point.
    pub simplified_friction: bool,
    /// Natural frequency of the contact constraints, Hz (sets the pad's sinking).
    pub contact_frequency_hz: f64,
    /// Moving mass of each finger, kg.
    pub finger_mass_kg: f64,
    /// Speed of each finger while closing, m/s.
    pub closing_speed_m_s: f64,
    /// Squeezing time after both fingers touch, before the object is released, s.
    pub settle_s: f64,
    /// Lift height along the table normal, metres.
    pub lift_m: f64,
    /// Duration of the lift, s.
    pub lift_s: f64,
    /// Duration of the hold after the lift, s.
    pub hold_s: f64,
    /// Largest motion, in the hand's frame, of the object's point that started midway between
    /// the pads that still holds, metres.
    pub max_slip_m: f64,
    /// Largest turn of the object relative to the hand that still holds, radians.
    pub max_turn_rad: f64,
    /// Largest overlap of the open hand with the object or table before closing, metres.
    pub start_overlap_m: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            friction_coefficient: None,
            table_friction: 0.5,
            timestep_s: 1.0 / 240.0,
            solver_iterations: 64,
            pgs_iterations: 4,
            simplified_friction: true,
            contact_frequency_hz: 150.0,
            finger_mass_kg: 0.1,
            closing_speed_m_s: 0.05,
            settle_s: 0.25,
            lift_m: 0.10,
            lift_s: 1.0,
            hold_s: 10.0,
            max_slip_m: 0.01,
            max_turn_rad: 10f64.to_radians(),
            start_overlap_m: 0.0005,
        }
    }
}

impl PhysicsConfig {
    fn validate(&self) -> Result<(), PhysicsError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let non_neg = |v: f64| v.is_finite() && v >= 0.0;
        let ok = self.friction_coefficient.is_none_or(non_neg)
            && non_neg(self.table_friction)
            && pos(self.timestep_s)
            && self.timestep_s <= 0.02
            && (1..=128).contains(&self.solver_iterations)
            && (1..=8).contains(&self.pgs_iterations)
            && pos(self.contact_frequency_hz)
            && pos(self.finger_mass_kg)
            && pos(self.closing_speed_m_s)
            && non_neg(self.settle_s)
            && non_neg(self.lift_m)
            && pos(self.lift_s)
            && non_neg(self.hold_s)
            && self.lift_s + self.hold_s <= 120.0
            && pos(self.max_slip_m)
            && pos(self.max_turn_rad)
            && non_neg(self.start_overlap_m);
        if ok {
            Ok(())
        } else {
            Err(PhysicsError::InvalidConfig(format!(
                "every duration, length and coefficient must be finite and positive (step ≤ 20 ms, 1–128 substeps, 1–8 passes each, lift + hold ≤ 120 s): {self:?}"
            )))
        }
    }
}

/// How a simulated trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PhysicsOutcome {
    /// Lifted and held within the slip and turn tolerances.
    Held,
    /// The open hand overlaps the object or the table before closing.
    StartsInCollision,
    /// A finger closed without touching the object.
    ClosesOnAir,
    /// The object slid in the hand beyond the tolerance (still touched by a finger).
    Slips,
    /// The object turned in the hand beyond the tolerance (still touched by a finger).
    Turns,
    /// The object left the fingers (or never left the table).
    Dropped,
    /// The simulation produced non-finite numbers.
    Unstable,
}

impl PhysicsOutcome {
    /// Short stable key for tables and JSON.
    pub fn key(&self) -> &'static str {
        match self {
            PhysicsOutcome::Held => "held",
            PhysicsOutcome::StartsInCollision => "starts_in_collision",
            PhysicsOutcome::ClosesOnAir => "closes_on_air",
            PhysicsOutcome::Slips => "slips",
            PhysicsOutcome::Turns => "turns",
            PhysicsOutcome::Dropped => "dropped",
            PhysicsOutcome::Unstable => "unstable",
        }
    }
}

/// The engine's decision with its measurements.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PhysicsVerdict {
    /// How it ended.
    pub outcome: PhysicsOutcome,
    /// Human-readable reason with the numbers.
    pub reason: String,
    /// Largest motion of the object's point between the pads in the hand's frame, metres.
    pub max_slip_m: f64,
    /// Largest turn of the object relative to the hand, radians.
    pub max_turn_rad: f64,
    /// Normal force of each finger (+y first) on the object when it was released, newtons.
    pub squeeze_n: [f64; 2],
    /// Contact points the engine keeps between each finger and the object at release.
    pub contact_points: [usize; 2],
    /// Axis of the object's turn relative to the hand at the verdict, TCP frame (y is the
    /// closing axis: a turn about y is torsion at the pads); zero if it did not turn.
    pub turn_axis_tcp: [f64; 3],
    /// Simulated time until the verdict, seconds.
    pub simulated_s: f64,
    /// Engine steps taken.
    pub steps: usize,
}

impl PhysicsVerdict {
    /// True when the object was lifted and held.
    pub fn held(&self) -> bool {
        self.outcome == PhysicsOutcome::Held
    }
}

/// The physics judge of one object on one table with one gripper; build once per scene,
/// ask for many grasps (each runs in a fresh world).
pub struct PhysicsJudge {
    scene: world::SceneShapes,
    gripper: Gripper,
    config: PhysicsConfig,
}

impl PhysicsJudge {
    /// Prepares the engine's shapes of `object` (world frame) on `table`.
    pub fn new(
        object: RigidObject,
        table: &Plane,
        gripper: &Gripper,
        config: PhysicsConfig,
    ) -> Result<Self, PhysicsError> {
        gripper.validate()?;
        config.validate()?;
        Ok(PhysicsJudge {
            scene: world::SceneShapes::new(object, table)?,
            gripper: gripper.clone(),
            config,
        })
    }

    /// The pad friction coefficient in use.
    pub fn friction_coefficient(&self) -> f64 {
        self.config
            .friction_coefficient
            .unwrap_or(self.gripper.pad.friction_coefficient)
    }

    /// The object as simulated.
    pub fn object(&self) -> &RigidObject {
        &self.scene.object
    }

    /// Simulates the grasp: TCP pose (y = closing axis, z = approach) and opening before
    /// closing.
    pub fn judge(&self, world_from_tcp: &Isometry3, opening_m: f64) -> PhysicsVerdict {
        world::simulate(
            &self.scene,
            &self.gripper,
            &self.config,
            self.friction_coefficient(),
            world_from_tcp,
            opening_m,
        )
    }
}
