//! `plan`: sampling (∝ T_i, or uniform for the baseline), 135 candidates, closing, collision,
//! scoring (eq. 2–5), reachability, and local optimisation of the best (sec. III-D).

use super::candidates::{advanced, candidate_start, closing_axes};
use super::closing::{close_fingers, CloseFailure};
use super::criteria::{p1_contact_angle, p2_surface_quality, p3_task, Weights};
use super::gripper::Gripper;
use super::hand::HandGeometry;
use super::optimise::optimise;
use super::sampling::sample_without_replacement;
use super::support::ClosingMesh;
use super::{Contact, Grasp, GraspError, PlanOutput, Score};
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{Isometry3, Plane, Point3, Surface, TriMesh, Vector3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

/// The arm's side of planning: where its base is and whether it reaches a TCP pose.
///
/// Implemented by `robot::Reachability`; tests may use simpler stand-ins.
pub trait ArmReach: Sync {
    /// Pose of the robot's base in the world.
    fn world_from_base(&self) -> Isometry3;
    /// Joint solution for `world_from_tcp` if both it and the pre-grasp pose `retreat_m`
    /// back along the approach axis (−z of the TCP) are reachable within joint limits.
    fn reach_with_pregrasp(&self, world_from_tcp: &Isometry3, retreat_m: f64) -> Option<[f64; 7]>;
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
    /// A finger touches the reconstruction where nothing was observed: a wall of the
    /// table-supported completion of the underside.
    UnobservedContact,
    /// A contact is outside the friction cone (P1 = 0).
    FrictionCone,
    /// The hand at the pre-closing opening overlaps the reconstructed mesh.
    ObjectCollision,
    /// The arm reaches the grasp or its pre-grasp pose only outside its limits, or not at all.
    Unreachable,
}

impl DropReason {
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
            DropReason::Unreachable => "unreachable",
        }
    }
}

impl From<CloseFailure> for DropReason {
    fn from(f: CloseFailure) -> Self {
        match f {
            CloseFailure::NoContact => DropReason::NoContact,
            CloseFailure::TooWide => DropReason::TooWide,
            CloseFailure::TooNarrow => DropReason::TooNarrow,
        }
    }
}

/// Planner settings; the defaults are the paper's (sec. III-B, III-D) where it gives them.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    /// Starting points sampled on the surface (45).
    pub samples: usize,
    /// Hand rotations about the closing axis per starting point, degrees (0, ±20).
    pub rotations_deg: Vec<f64>,
    /// Weights (w1, w2, w3) of P1, P2, P3 in eq. 2; must sum to 1.
    pub weights: [f64; 3],
    /// θ of eq. 3: the friction cone's full aperture, radians (0.54).
    pub friction_cone_rad: f64,
    /// c_max of eq. 4, metres (0.005).
    pub c_max_m: f64,
    /// The paper's baseline: uniform sampling, P1 and P2 only.
    pub baseline: bool,
    /// Most grasps returned.
    pub max_grasps: usize,
    /// Rounds of local optimisation (3).
    pub optimise_rounds: usize,
    /// First round's rotation step, degrees (15).
    pub optimise_rotation_deg: f64,
    /// First round's position step, metres (0.005).
    pub optimise_position_m: f64,
    /// Gap left between each pad and the surface in the opening before closing, metres.
    pub approach_clearance_m: f64,
    /// The least gap per side that must fit within the opening range, metres.
    pub min_clearance_m: f64,
    /// How far every hand box must stay above the table, metres.
    pub table_clearance_m: f64,
    /// Pre-grasp retreat along −z of the TCP, metres (0.10).
    pub pregrasp_retreat_m: f64,
    /// Spacing of the depths each candidate is tried at along its approach, metres.
    pub depth_step_m: f64,
    /// Deepest advance beyond the sampled point, metres (0 = the paper's single depth).
    pub max_depth_m: f64,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            samples: 45,
            rotations_deg: vec![0.0, 20.0, -20.0],
            weights: DEFAULT_WEIGHTS,
            friction_cone_rad: 0.54,
            c_max_m: 0.005,
            baseline: false,
            max_grasps: 10,
            optimise_rounds: 3,
            optimise_rotation_deg: 15.0,
            optimise_position_m: 0.005,
            approach_clearance_m: 0.005,
            min_clearance_m: 0.001,
            table_clearance_m: 0.002,
            pregrasp_retreat_m: 0.10,
            depth_step_m: 0.004,
            max_depth_m: 0.028,
            seed: 0,
        }
    }
}

/// Default weights of (P1, P2, P3). The task term carries the most weight so that the
/// optimiser cannot trade the task region for a slightly better contact angle; P1 and P2
/// still rank grasps within the region. See the planner tests on unseen instances.
pub const DEFAULT_WEIGHTS: [f64; 3] = [0.25, 0.15, 0.6];

impl PlannerConfig {
    /// Checks the settings and returns the effective weights (renormalised for the baseline).
    pub fn effective_weights(&self) -> Result<Weights, GraspError> {
        let bad = |m: &str| Err(GraspError::InvalidConfig(m.to_string()));
        if self.samples == 0 {
            return bad("samples must be at least 1");
        }
        if self.rotations_deg.is_empty() || self.rotations_deg.iter().any(|r| !r.is_finite()) {
            return bad("rotations_deg must hold at least one finite angle");
        }
        if !(self.friction_cone_rad > 0.0 && self.friction_cone_rad < std::f64::consts::PI) {
            return bad("friction_cone_rad must be in (0, π)");
        }
        if !(self.c_max_m > 0.0 && self.c_max_m.is_finite()) {
            return bad("c_max_m must be positive");
        }
        if self.max_grasps == 0 {
            return bad("max_grasps must be at least 1");
        }
        let lengths = [
            self.optimise_position_m,
            self.approach_clearance_m,
            self.min_clearance_m,
            self.table_clearance_m,
            self.pregrasp_retreat_m,
            self.optimise_rotation_deg,
            self.depth_step_m,
            self.max_depth_m,
        ];
        if lengths.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return bad("steps, clearances and the retreat must be finite and non-negative");
        }
        if self.max_depth_m > 0.0 && self.depth_step_m <= 0.0 {
            return bad("depth_step_m must be positive when max_depth_m is");
        }
        let weights = Weights::new(self.weights)?;
        if self.baseline {
            weights.baseline()
        } else {
            Ok(weights)
        }
    }
}

/// Everything one candidate evaluation needs, shared read-only across threads.
struct Context<'a> {
    surface: &'a Surface,
    scores: Option<&'a [f64]>,
    index: PointIndex,
    /// The reconstruction and its completion down to the table (see `support`).
    mesh: ClosingMesh,
    gripper: &'a Gripper,
    hand: HandGeometry,
    table: &'a Plane,
    reach: &'a dyn ArmReach,
    config: &'a PlannerConfig,
    weights: Weights,
}

/// Radius of the patch whose mean normal is a contact's normal, as a fraction of the pad's
/// larger side (see `Context::pad_normal`).
const PAD_FOOTPRINT: f64 = 0.25;

/// Points whose normal is within 60° of facing the pad count towards its normal; the
/// side faces of a small part (a handle's edges, at 90°) are left out.
const FACING_COS: f64 = 0.5;

/// A pose that passed the cheap checks and has been scored; collision and reach are left.
struct Scored {
    grasp: Grasp,
    opening_m: f64,
}

impl Context<'_> {
    /// Close, check the table, look up the contacts and score: everything but the object
    /// collision and the arm, which cost the most.
    fn score(&self, pose: &Isometry3) -> Result<Scored, DropReason> {
        let cfg = self.config;
        let closed = close_fingers(
            pose,
            &self.mesh,
            self.gripper,
            cfg.approach_clearance_m,
            cfg.min_clearance_m,
        )?;
        let tcp = closed.world_from_tcp;
        if self
            .hand
            .table_clearance_m(&tcp, closed.opening_m, self.table)
            < cfg.table_clearance_m
        {
            return Err(DropReason::TableCollision);
        }
        let y = tcp.rotation * Vector3::y();
        let mut contacts = Vec::with_capacity(2);
        let mut angles = Vec::with_capacity(2);
        let mut quality = Vec::with_capacity(2);
        let mut task = Vec::with_capacity(2);
        if !closed.contacts_observed.iter().all(|&seen| seen) {
            return Err(DropReason::UnobservedContact);
        }
        for (point, push) in closed.contact_points.iter().zip([-y, y]) {
            let (i, _) = self.index.nearest(point).ok_or(DropReason::NoContact)?;
            let normal = self
                .pad_normal(point, &push)
                .unwrap_or(self.surface.normals[i]);
            contacts.push(Contact {
                point: *point,
                normal,
            });
            angles.push((push, normal));
            quality.push((self.surface.uncertainty_m[i], self.surface.variation[i]));
            if let Some(s) = self.scores {
                task.push(s[i]);
            }
        }
        let p1 = p1_contact_angle(&angles, cfg.friction_cone_rad);
        if p1 <= 0.0 {
            return Err(DropReason::FrictionCone);
        }
        let p2 = p2_surface_quality(&quality, cfg.c_max_m);
        let p3 = if task.is_empty() { 0.0 } else { p3_task(&task) };
        Ok(Scored {
            grasp: Grasp {
                world_from_tcp: tcp,
                width_m: closed.opening_m,
                contacts,
                score: Score {
                    total: self.weights.total(p1, p2, p3),
                    p1,
                    p2,
                    p3,
                },
                joints: [0.0; 7],
            },
            opening_m: closed.opening_m,
        })
    }

    /// The normal a finger pad feels at `contact` when pushing along `push`: the mean normal
    /// of the recovered points within [`PAD_FOOTPRINT`] of the pad's size that face the pad.
    /// One recovered normal carries the noise of a single pSDF cell (a median error near 20°
    /// on a cup seen at 55–70° incidence); the mean over the footprint is within the
    /// friction cone's half-angle where the surface is. The whole pad would be too wide: on
    /// a 12 mm handle it spans the curve up to where the observed surface ends, and tilts
    /// the mean towards the cameras. Points on the far side of a thin wall face away and
    /// are left out.
    fn pad_normal(&self, contact: &Point3, push: &Vector3) -> Option<Vector3> {
        let radius_m = PAD_FOOTPRINT * self.gripper.pad.width_m.max(self.gripper.pad.height_m);
        self.index
            .within(contact, radius_m)
            .iter()
            .map(|&(j, _)| self.surface.normals[j])
            .filter(|n| n.dot(push) < -FACING_COS)
            .fold(Vector3::zeros(), |acc, n| acc + n)
            .try_normalize(1e-9)
    }

    /// The expensive checks of a scored pose: the hand against the object, then the arm.
    fn finish(&self, scored: Scored) -> Result<Grasp, DropReason> {
        let mut grasp = scored.grasp;
        if self.mesh.parts().any(|(part, _)| {
            self.hand
                .hits_mesh(&grasp.world_from_tcp, scored.opening_m, part)
        }) {
            return Err(DropReason::ObjectCollision);
        }
        grasp.joints = self
            .reach
            .reach_with_pregrasp(&grasp.world_from_tcp, self.config.pregrasp_retreat_m)
            .ok_or(DropReason::Unreachable)?;
        Ok(grasp)
    }

    /// How far `start` may advance along its approach before a hand box comes within the
    /// table clearance (capped by `max_depth_m`; negative when it must back off). The closing axis is level, so the opening
    /// does not change the boxes' heights; the full opening stands for any.
    fn depth_limit_m(&self, start: &Isometry3) -> f64 {
        let cfg = self.config;
        let clearance_m =
            self.hand
                .table_clearance_m(start, self.gripper.opening_max_m, self.table);
        let descent_per_m = -(start.rotation * Vector3::z()).dot(&self.table.normal);
        if descent_per_m <= 1e-6 {
            return cfg.max_depth_m;
        }
        // A hair above the clearance so that the deepest pose passes the table check.
        let room_m = clearance_m - cfg.table_clearance_m - 1e-4;
        (room_m / descent_per_m).min(cfg.max_depth_m)
    }

    /// Close, check and score a pose: the path of optimiser moves.
    fn evaluate(&self, pose: &Isometry3) -> Result<Grasp, DropReason> {
        self.finish(self.score(pose)?)
    }

    /// The best grasp among a candidate's depths: all are scored, then the expensive checks
    /// run best-first until one passes. On failure, the furthest check any depth reached.
    fn best_of(&self, poses: &[Isometry3]) -> Result<Grasp, DropReason> {
        let mut furthest = DropReason::NoContact;
        let mut scored = Vec::with_capacity(poses.len());
        for pose in poses {
            match self.score(pose) {
                Ok(s) => scored.push(s),
                Err(reason) => furthest = furthest.max(reason),
            }
        }
        // Stable: equal scores keep the shallower depth first.
        scored.sort_by(|a, b| b.grasp.score.total.total_cmp(&a.grasp.score.total));
        for s in scored {
            match self.finish(s) {
                Ok(g) => return Ok(g),
                Err(reason) => furthest = furthest.max(reason),
            }
        }
        Err(furthest)
    }
}

fn validate_scores(scores: &[f64], surface: &Surface) -> Result<(), GraspError> {
    if scores.len() != surface.len() {
        return Err(GraspError::TaskScores(format!(
            "{} scores for {} surface points",
            scores.len(),
            surface.len()
        )));
    }
    if let Some(i) = scores
        .iter()
        .position(|t| !(t.is_finite() && (0.0..=1.0).contains(t)))
    {
        return Err(GraspError::TaskScores(format!(
            "score {} at point {i} is not in [0, 1]",
            scores[i]
        )));
    }
    Ok(())
}

/// Plans grasps on a recovered surface (sec. III-D).
///
/// `mesh` is the extraction's mesh the fingers close on; `task_scores` holds T_i per surface
/// point (required unless `config.baseline`; in baseline mode they only fill in `p3` for
/// comparison). Candidates are evaluated in parallel and collected in sampling order, so the
/// result depends only on the inputs and `config.seed`.
pub fn plan(
    surface: &Surface,
    mesh: &TriMesh,
    task_scores: Option<&[f64]>,
    table: &Plane,
    gripper: &Gripper,
    reach: &dyn ArmReach,
    config: &PlannerConfig,
) -> Result<PlanOutput, GraspError> {
    let t_start = Instant::now();
    let weights = config.effective_weights()?;
    surface.validate()?;
    gripper.validate()?;
    if let Some(s) = task_scores {
        validate_scores(s, surface)?;
    } else if !config.baseline {
        return Err(GraspError::TaskScores(
            "task-guided planning needs task scores T_i (or use the baseline)".into(),
        ));
    }

    // Sampling: ∝ T_i, or uniform for the baseline.
    let t_sample = Instant::now();
    let sample_weights: Vec<f64> = match (config.baseline, task_scores) {
        (false, Some(s)) => s.to_vec(),
        _ => vec![1.0; surface.len()],
    };
    let starts = sample_without_replacement(&sample_weights, config.samples, config.seed);
    if starts.is_empty() {
        return Err(GraspError::TaskScores(
            "the task model scores every surface point 0: nowhere to sample a grasp".into(),
        ));
    }
    let sampling_ms = ms(t_sample);

    let up = reach.world_from_base().rotation * Vector3::z();
    let t_setup = Instant::now();
    let ctx = Context {
        surface,
        scores: task_scores,
        index: PointIndex::new(&surface.points),
        mesh: ClosingMesh::new(mesh, table)?,
        gripper,
        hand: HandGeometry::new(gripper),
        table,
        reach,
        config,
        weights,
    };

    let setup_ms = ms(t_setup);

    // Candidates: every start × every rotation, in a fixed order.
    let t_candidates = Instant::now();
    let jobs: Vec<(usize, f64)> = starts
        .iter()
        .flat_map(|&i| {
            config
                .rotations_deg
                .iter()
                .map(move |&r| (i, r.to_radians()))
        })
        .collect();
    let results: Vec<Result<Grasp, DropReason>> = jobs
        .par_iter()
        .map(|&(i, rotation_rad)| {
            let point = &surface.points[i];
            let normal = ctx
                .pad_normal(point, &-surface.normals[i])
                .unwrap_or(surface.normals[i]);
            let mut poses = Vec::new();
            let mut first_failure = None;
            for axis in closing_axes(point, &normal, &up, &ctx.index, &surface.points) {
                match candidate_start(point, &axis, rotation_rad, &up, &ctx.mesh, gripper) {
                    Ok(start) => poses.extend(advanced(
                        &start,
                        config.depth_step_m,
                        ctx.depth_limit_m(&start),
                    )),
                    Err(e) => first_failure = first_failure.or(Some(DropReason::from(e))),
                }
            }
            if poses.is_empty() {
                return Err(first_failure.unwrap_or(DropReason::NoContact));
            }
            ctx.best_of(&poses)
        })
        .collect();
    let mut dropped: BTreeMap<String, usize> = BTreeMap::new();
    let mut valid: Vec<Grasp> = Vec::new();
    for r in results {
        match r {
            Ok(g) => valid.push(g),
            Err(reason) => *dropped.entry(reason.key().to_string()).or_default() += 1,
        }
    }
    let candidates_ms = ms(t_candidates);

    // Stable sort: ties keep sampling order.
    valid.sort_by(|a, b| b.score.total.total_cmp(&a.score.total));
    let t_opt = Instant::now();
    if let Some(best) = valid.first().cloned() {
        let (optimised, _) = optimise(
            best,
            config.optimise_rounds,
            config.optimise_rotation_deg.to_radians(),
            config.optimise_position_m,
            |pose| ctx.evaluate(pose),
        );
        valid[0] = optimised;
    }
    let optimise_ms = ms(t_opt);
    valid.truncate(config.max_grasps);

    let mut timings_ms = BTreeMap::new();
    timings_ms.insert("sampling".to_string(), sampling_ms);
    // Completing the mesh to the table, its BVH and the kd-tree of the surface points.
    timings_ms.insert("setup".to_string(), setup_ms);
    timings_ms.insert("candidates".to_string(), candidates_ms);
    timings_ms.insert("optimisation".to_string(), optimise_ms);
    timings_ms.insert("total".to_string(), ms(t_start));
    Ok(PlanOutput {
        grasps: valid,
        dropped,
        timings_ms,
    })
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

impl ArmReach for crate::robot::Reachability {
    fn world_from_base(&self) -> Isometry3 {
        self.world_from_base
    }
    fn reach_with_pregrasp(&self, world_from_tcp: &Isometry3, retreat_m: f64) -> Option<[f64; 7]> {
        crate::robot::Reachability::reach_with_pregrasp(self, world_from_tcp, retreat_m)
    }
}
