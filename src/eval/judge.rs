//! The lift-and-hold judge (issue 5): it trusts nothing the planner saw. It places the hand
//! at the planned pose and opening next to the *ground-truth* object, closes both fingers on
//! the true mesh, and asks [`super::hold`] whether the true contacts carry the true mass.
//!
//! Closing: each finger's whole inner face (the finger box's face toward the other finger)
//! is a grid of rays no more than 2 mm apart, cast along the closing direction onto the
//! ground-truth mesh (parry). Since the fingers only translate along the closing axis, the
//! leading face sweeps all the volume the finger will occupy, so the grid sees every
//! obstacle wider than its spacing. The first ray to touch stops the finger; every ray that
//! touches within the pad's compliance (1 mm of rubber) belongs to the contact patch, whose
//! area sets the soft-finger patch radius and whose triangles give the touched parts. The
//! contact normal is the flat pad's own unless the first touch is on the pad's rim.
//! As the planner assumes, the coupled jaws close symmetrically and the arm's compliance
//! re-centres the hand, so the +y finger closes first and the −y finger then closes the
//! remaining gap; the object does not move.

use super::hold::{analyse_hold, HoldAnalysis, HoldContact, HoldFailure, HoldLoad};
use super::EvalError;
use crate::geometry::{Isometry3, Plane, Point3, Vector3};
use crate::grasp::{Gripper, HandGeometry};
use crate::sim::SimObject;
use parry3d_f64::query::Ray;
use parry3d_f64::shape::{CompositeShapeRef, TriMesh as ParryMesh};
use std::collections::BTreeSet;

/// Settings of the judge.
#[derive(Debug, Clone, PartialEq)]
pub struct JudgeConfig {
    /// Coulomb friction coefficient; `None` takes the gripper file's pad coefficient.
    pub friction_coefficient: Option<f64>,
    /// Total acceleration the grasp must resist, in g: gravity plus the peak of the lift's
    /// acceleration (10 cm in 1 s on a minimum-jerk profile: 1.06).
    pub load_factor_g: f64,
    /// Depth of pad compliance: rays touching within this of the first belong to the patch.
    pub pad_compliance_m: f64,
    /// Largest spacing of the closing rays over a finger's inner face, metres.
    pub ray_spacing_m: f64,
}

impl Default for JudgeConfig {
    fn default() -> Self {
        JudgeConfig {
            friction_coefficient: None,
            load_factor_g: 1.06,
            pad_compliance_m: 0.001,
            ray_spacing_m: 0.002,
        }
    }
}

/// Standard gravity, m/s².
pub const GRAVITY_M_S2: f64 = 9.81;

/// How a judged grasp ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The contacts carry the object through the lift.
    Holds,
    /// The hand (at the planned opening, or a finger after closing) goes below the table.
    TableCollision,
    /// The hand at the planned opening overlaps the object.
    ObjectCollision,
    /// A finger's face starts inside the object.
    StartsInside,
    /// A finger closed its whole travel without touching the object.
    ClosesOnAir,
    /// A contact is outside the friction cone of its finger's push, whatever the load.
    OutsideFrictionCone,
    /// The contacts are within their cones but cannot carry the load: the object slips or
    /// turns in the grasp.
    Slips,
    /// The contacts give no usable torque balance (coincident contacts).
    Degenerate,
}

impl Outcome {
    /// Short stable key for tables and JSON.
    pub fn key(&self) -> &'static str {
        match self {
            Outcome::Holds => "holds",
            Outcome::TableCollision => "table_collision",
            Outcome::ObjectCollision => "object_collision",
            Outcome::StartsInside => "starts_inside",
            Outcome::ClosesOnAir => "closes_on_air",
            Outcome::OutsideFrictionCone => "outside_friction_cone",
            Outcome::Slips => "slips",
            Outcome::Degenerate => "degenerate",
        }
    }
}

/// A true contact of one finger on the ground-truth mesh.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrueContact {
    /// Patch centre, world frame, metres.
    pub point: [f64; 3],
    /// Outward contact normal: the pad's when the first touch is inside its face, else the
    /// mean of the touched triangles' normals.
    pub normal: [f64; 3],
    /// Part under the first ray that touched.
    pub part: String,
    /// Every part the patch touches.
    pub parts: BTreeSet<String>,
    /// Equivalent-disc radius of the patch, metres.
    pub patch_radius_m: f64,
    /// How far the finger travelled from the planned opening, metres.
    pub travel_m: f64,
}

/// The judge's decision with its evidence.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Verdict {
    /// How it ended.
    pub outcome: Outcome,
    /// Human-readable reason with the numbers.
    pub reason: String,
    /// True contacts found (+y finger first); empty if closing never started.
    pub contacts: Vec<TrueContact>,
    /// Object mass from the part densities, kg.
    pub mass_kg: f64,
    /// Centre of mass, world frame.
    pub centre_of_mass: [f64; 3],
    /// Forces and utilisations, when the hold test ran.
    pub hold: Option<HoldAnalysis>,
    /// Pose of each finger box after closing (tcp frame y offset of its inner face), metres.
    pub closed_pad_y_m: [f64; 2],
}

impl Verdict {
    /// True when the grasp lifts and holds the object.
    pub fn holds(&self) -> bool {
        self.outcome == Outcome::Holds
    }
}

/// The judge of one ground-truth object on one table with one gripper; build once per
/// scene, ask for many grasps.
pub struct Judge<'a> {
    object: &'a SimObject,
    table: Plane,
    gripper: &'a Gripper,
    hand: HandGeometry,
    mesh: ParryMesh,
    config: JudgeConfig,
    mass_kg: f64,
    centre_of_mass: Point3,
}

struct FingerHit {
    toi_m: f64,
    point: Point3,
    triangle: usize,
    front: bool,
    /// The ray lies on the rim of the pad's face.
    rim: bool,
}

impl<'a> Judge<'a> {
    /// Prepares the ground truth (BVH, mass properties) of `object` (world frame).
    pub fn new(
        object: &'a SimObject,
        table: &Plane,
        gripper: &'a Gripper,
        config: JudgeConfig,
    ) -> Result<Self, EvalError> {
        gripper.validate()?;
        if object.triangle_part.len() != object.mesh.triangles.len() {
            return Err(EvalError::BadObject(format!(
                "{} part labels for {} triangles",
                object.triangle_part.len(),
                object.mesh.triangles.len()
            )));
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(positive(config.load_factor_g)
            && positive(config.ray_spacing_m)
            && config.pad_compliance_m.is_finite()
            && config.pad_compliance_m >= 0.0
            && config.friction_coefficient.is_none_or(positive))
        {
            return Err(EvalError::InvalidConfig(format!(
                "judge settings must be positive and finite: {config:?}"
            )));
        }
        let mass = object.mass_properties();
        if !positive(mass.mass_kg) {
            return Err(EvalError::BadObject(format!(
                "object mass {} kg (is the mesh closed and outward-wound?)",
                mass.mass_kg
            )));
        }
        Ok(Judge {
            object,
            table: *table,
            gripper,
            hand: HandGeometry::new(gripper),
            mesh: object.mesh.to_parry()?,
            config,
            mass_kg: mass.mass_kg,
            centre_of_mass: mass.centre_of_mass,
        })
    }

    /// Object mass from the part densities, kg.
    pub fn mass_kg(&self) -> f64 {
        self.mass_kg
    }

    /// The friction coefficient in use.
    pub fn friction_coefficient(&self) -> f64 {
        self.config
            .friction_coefficient
            .unwrap_or(self.gripper.pad.friction_coefficient)
    }

    /// Judges a grasp: TCP pose (y = closing axis, z = approach) and opening before closing.
    pub fn judge(&self, world_from_tcp: &Isometry3, opening_m: f64) -> Verdict {
        let mut verdict = Verdict {
            outcome: Outcome::Holds,
            reason: String::new(),
            contacts: Vec::new(),
            mass_kg: self.mass_kg,
            centre_of_mass: self.centre_of_mass.coords.into(),
            hold: None,
            closed_pad_y_m: [opening_m / 2.0, -opening_m / 2.0],
        };
        let fail = |mut v: Verdict, outcome: Outcome, reason: String| {
            v.outcome = outcome;
            v.reason = reason;
            v
        };
        if !(opening_m.is_finite() && opening_m >= 0.0) {
            return fail(
                verdict,
                Outcome::ClosesOnAir,
                format!("opening {opening_m} m"),
            );
        }
        let clearance = self
            .hand
            .table_clearance_m(world_from_tcp, opening_m, &self.table);
        if clearance < 0.0 {
            return fail(
                verdict,
                Outcome::TableCollision,
                format!(
                    "the open hand reaches {:.1} mm below the table",
                    -clearance * 1e3
                ),
            );
        }
        if self.hand.hits_mesh(world_from_tcp, opening_m, &self.mesh) {
            return fail(
                verdict,
                Outcome::ObjectCollision,
                format!(
                    "the hand open at {:.1} mm overlaps the object before closing",
                    opening_m * 1e3
                ),
            );
        }
        let plus = self.close_finger(world_from_tcp, opening_m / 2.0, -1.0, opening_m);
        let plus = match plus {
            Ok(c) => c,
            Err((o, r)) => return fail(verdict, o, format!("+y finger: {r}")),
        };
        let remaining_m = opening_m - plus.travel_m;
        let minus = self.close_finger(world_from_tcp, -opening_m / 2.0, 1.0, remaining_m);
        let minus = match minus {
            Ok(c) => c,
            Err((o, r)) => return fail(verdict, o, format!("−y finger: {r}")),
        };
        verdict.closed_pad_y_m = [
            opening_m / 2.0 - plus.travel_m,
            -opening_m / 2.0 + minus.travel_m,
        ];
        verdict.contacts = vec![plus.clone(), minus.clone()];
        if let Some(depth_m) = self.closed_fingers_below_table(world_from_tcp, &verdict) {
            return fail(
                verdict,
                Outcome::TableCollision,
                format!(
                    "a closed finger reaches {:.1} mm below the table",
                    depth_m * 1e3
                ),
            );
        }
        let y = world_from_tcp.rotation * Vector3::y();
        let to_hold = |c: &TrueContact, push: Vector3| HoldContact {
            point: Point3::from(c.point),
            normal: Vector3::from(c.normal),
            push,
            patch_radius_m: c.patch_radius_m,
        };
        let load = HoldLoad {
            mass_kg: self.mass_kg,
            centre_of_mass: self.centre_of_mass,
            down: -self.table.normal.into_inner(),
            acceleration_m_s2: self.config.load_factor_g * GRAVITY_M_S2,
            grip_force_n: self.gripper.max_force_n,
            friction_coefficient: self.friction_coefficient(),
        };
        let analysis = match analyse_hold(&[to_hold(&plus, -y), to_hold(&minus, y)], &load) {
            Ok(a) => a,
            Err(HoldFailure::Degenerate) => {
                return fail(
                    verdict,
                    Outcome::Degenerate,
                    "the contacts give no torque balance (coincident contacts)".into(),
                )
            }
        };
        let worst = analysis
            .contacts
            .iter()
            .max_by(|a, b| a.utilisation.total_cmp(&b.utilisation))
            .copied();
        verdict.hold = Some(analysis.clone());
        let Some(w) = worst else {
            return fail(verdict, Outcome::Degenerate, "no contacts".into());
        };
        let numbers = format!(
            "mass {:.3} kg, load {:.2} N; worst contact: normal {:.1} N, friction {:.2} of {:.2} N, torsion {:.4} of {:.4} N·m (utilisation {:.2})",
            self.mass_kg,
            analysis.load_n,
            w.normal_n,
            w.tangential_n,
            w.tangential_available_n,
            w.torsion_nm,
            w.torsion_available_nm,
            w.utilisation
        );
        if analysis.unloaded_utilisation > 1.0 {
            return fail(
                verdict,
                Outcome::OutsideFrictionCone,
                format!(
                    "a contact is outside the friction cone (μ = {:.2}): squeezing alone uses {:.2} of its friction; {numbers}",
                    load.friction_coefficient, analysis.unloaded_utilisation
                ),
            );
        }
        if !analysis.holds() {
            return fail(
                verdict,
                Outcome::Slips,
                format!("the object slips: {numbers}"),
            );
        }
        verdict.reason = format!("holds: {numbers}");
        verdict
    }

    /// Closes one finger whose inner face starts at `pad_y_m` (TCP y) and moves along
    /// `direction`·y for at most `max_travel_m`.
    fn close_finger(
        &self,
        world_from_tcp: &Isometry3,
        pad_y_m: f64,
        direction: f64,
        max_travel_m: f64,
    ) -> Result<TrueContact, (Outcome, String)> {
        if max_travel_m <= 0.0 {
            return Err((
                Outcome::ClosesOnAir,
                "no travel left: the fingers meet".into(),
            ));
        }
        let fb = &self.gripper.finger_box;
        let (cx, cz) = (fb.centre_m[0], fb.centre_m[2]);
        let (hx, hz) = (fb.half_extents_m[0], fb.half_extents_m[2]);
        let spacing = self.config.ray_spacing_m;
        let nx = ((2.0 * hx / spacing).ceil() as usize).max(1) + 1;
        let nz = ((2.0 * hz / spacing).ceil() as usize).max(1) + 1;
        let dir = world_from_tcp.rotation * (Vector3::y() * direction);
        let mut hits: Vec<FingerHit> = Vec::new();
        for i in 0..nx {
            for k in 0..nz {
                // Rays from 2 % inside the face's edges: an edge-on touch counts as a touch.
                let x = cx + hx * 0.98 * (2.0 * i as f64 / (nx - 1) as f64 - 1.0);
                let z = cz + hz * 0.98 * (2.0 * k as f64 / (nz - 1) as f64 - 1.0);
                let origin = world_from_tcp * Point3::new(x, pad_y_m, z);
                if let Some(mut h) = self.cast(&origin, &dir, max_travel_m) {
                    h.rim = i == 0 || k == 0 || i + 1 == nx || k + 1 == nz;
                    hits.push(h);
                }
            }
        }
        let Some(first) = hits.iter().min_by(|a, b| a.toi_m.total_cmp(&b.toi_m)) else {
            return Err((
                Outcome::ClosesOnAir,
                format!(
                    "closed {:.1} mm on air without touching the object",
                    max_travel_m * 1e3
                ),
            ));
        };
        if !first.front {
            return Err((
                Outcome::StartsInside,
                "the finger's face starts inside the object".into(),
            ));
        }
        let limit = first.toi_m + self.config.pad_compliance_m;
        let patch: Vec<&FingerHit> = hits
            .iter()
            .filter(|h| h.front && h.toi_m <= limit)
            .collect();
        let n = patch.len() as f64;
        let centre = patch
            .iter()
            .fold(Vector3::zeros(), |acc, h| acc + h.point.coords)
            / n;
        let normal_sum = patch.iter().fold(Vector3::zeros(), |acc, h| {
            acc + self.object.mesh.triangle_normal(h.triangle)
        });
        // A flat pad whose first touch is inside its face touches where the surface is
        // parallel to it (a smooth surface's nearest point, or a convex edge or corner): the
        // contact normal is the pad's. Only a touch on the pad's rim (a face tilted against
        // the pad) takes the surface's normal, averaged over the patch.
        let normal = if first.rim {
            normal_sum
                .try_normalize(1e-12)
                .unwrap_or_else(|| self.object.mesh.triangle_normal(first.triangle))
        } else {
            -dir
        };
        let cell_m2 = (2.0 * hx / (nx - 1) as f64) * (2.0 * hz / (nz - 1) as f64);
        let pad_cap_m = 0.5 * self.gripper.pad.width_m.min(self.gripper.pad.height_m);
        let patch_radius_m = (n * cell_m2 / std::f64::consts::PI).sqrt().min(pad_cap_m);
        Ok(TrueContact {
            point: centre.into(),
            normal: normal.into(),
            part: self.object.part_name(first.triangle).to_string(),
            parts: patch
                .iter()
                .map(|h| self.object.part_name(h.triangle).to_string())
                .collect(),
            patch_radius_m,
            travel_m: first.toi_m,
        })
    }

    fn cast(&self, origin: &Point3, dir: &Vector3, max_m: f64) -> Option<FingerHit> {
        let ray = Ray::new(*origin, *dir);
        let (triangle, hit) =
            CompositeShapeRef(&self.mesh).cast_local_ray_and_get_normal(&ray, max_m, false)?;
        let triangle = triangle as usize;
        let front = self.object.mesh.triangle_normal(triangle).dot(dir) < 0.0;
        Some(FingerHit {
            toi_m: hit.time_of_impact,
            point: origin + dir * hit.time_of_impact,
            triangle,
            front,
            rim: false,
        })
    }

    /// Depth below the table of the lowest corner of either finger box after closing.
    fn closed_fingers_below_table(
        &self,
        world_from_tcp: &Isometry3,
        verdict: &Verdict,
    ) -> Option<f64> {
        let fb = &self.gripper.finger_box;
        let (c, h) = (fb.centre(), fb.half_extents());
        let mut lowest = f64::INFINITY;
        for (side, pad_y) in [
            (1.0, verdict.closed_pad_y_m[0]),
            (-1.0, verdict.closed_pad_y_m[1]),
        ] {
            for corner in 0..8 {
                let sx = if corner & 1 == 0 { -1.0 } else { 1.0 };
                let sy = if corner & 2 == 0 { -1.0 } else { 1.0 };
                let sz = if corner & 4 == 0 { -1.0 } else { 1.0 };
                // The box's inner face sits at pad_y; its body extends away from the centre.
                let local = Point3::new(
                    c.x + sx * h.x,
                    pad_y + side * (c.y + sy * h.y),
                    c.z + sz * h.z,
                );
                lowest = lowest.min(self.table.signed_distance_m(&(world_from_tcp * local)));
            }
        }
        (lowest < 0.0).then_some(-lowest)
    }
}
