//! `plan`: sampling (∝ T_i, or uniform for the baseline), 135 candidates, closing, collision,
//! scoring (eq. 2–5), reachability, and local optimisation of the best (sec. III-D).

use super::closing::{candidate_pose, close_fingers, ApproachRule, CloseFailure};
use super::criteria::{p1_contact_angle, p2_surface_quality, p3_task, Weights};
use super::gripper::Gripper;
use super::hand::HandGeometry;
use super::nearest::NearestPoints;
use super::optimise::optimise;
use super::sampling::sample_without_replacement;
use super::{Contact, Grasp, GraspError, PlanOutput, Score};
use crate::geometry::{Isometry3, Plane, Point3, Surface, TriMesh, Vector3};
use parry3d_f64::shape::TriMesh as ParryMesh;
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

/// Why a candidate was dropped.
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
    /// The hand at the pre-closing opening overlaps the reconstructed mesh.
    ObjectCollision,
    /// A contact is outside the friction cone (P1 = 0).
    FrictionCone,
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
        ];
        if lengths.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return bad("steps, clearances and the retreat must be finite and non-negative");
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
    nearest: NearestPoints,
    mesh: ParryMesh,
    gripper: &'a Gripper,
    hand: HandGeometry,
    table: &'a Plane,
    reach: &'a dyn ArmReach,
    config: &'a PlannerConfig,
    weights: Weights,
}

impl Context<'_> {
    /// Close, check and score a pose; the same path for candidates and optimiser moves.
    fn evaluate(&self, pose: &Isometry3) -> Result<Grasp, DropReason> {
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
        if self.hand.hits_mesh(&tcp, closed.opening_m, &self.mesh) {
            return Err(DropReason::ObjectCollision);
        }
        let y = tcp.rotation * Vector3::y();
        let mut contacts = Vec::with_capacity(2);
        let mut angles = Vec::with_capacity(2);
        let mut quality = Vec::with_capacity(2);
        let mut task = Vec::with_capacity(2);
        for (point, push) in closed.contact_points.iter().zip([-y, y]) {
            let (i, _) = self.nearest.nearest(point).ok_or(DropReason::NoContact)?;
            let normal = self.surface.normals[i];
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
        let joints = self
            .reach
            .reach_with_pregrasp(&tcp, cfg.pregrasp_retreat_m)
            .ok_or(DropReason::Unreachable)?;
        Ok(Grasp {
            world_from_tcp: tcp,
            width_m: closed.opening_m,
            contacts,
            score: Score {
                total: self.weights.total(p1, p2, p3),
                p1,
                p2,
                p3,
            },
            joints,
        })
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
    let parry_mesh = mesh.to_parry()?;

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

    let base = reach.world_from_base();
    let up = base.rotation * Vector3::z();
    let centroid = surface
        .points
        .iter()
        .fold(Vector3::zeros(), |acc, p| acc + p.coords)
        / surface.len() as f64;
    let toward_object = Point3::from(centroid) - Point3::from(base.translation.vector);
    let rule = ApproachRule {
        up,
        fallback_approach: toward_object,
        level_within_rad: config.friction_cone_rad / 2.0,
    };
    let ctx = Context {
        surface,
        scores: task_scores,
        nearest: NearestPoints::new(&surface.points, 0.004),
        mesh: parry_mesh,
        gripper,
        hand: HandGeometry::new(gripper),
        table,
        reach,
        config,
        weights,
    };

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
            let pose = candidate_pose(
                &surface.points[i],
                &surface.normals[i],
                rotation_rad,
                &rule,
                &ctx.mesh,
                gripper,
            )?;
            ctx.evaluate(&pose)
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
