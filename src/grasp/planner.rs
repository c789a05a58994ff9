//! `plan`: sampling (∝ T_i, or uniform for the baseline), 135 candidates, closing, collision,
//! scoring (eq. 2–5), reachability, and local optimisation of the best (sec. III-D).

use super::candidates::{advanced, candidate_start, closing_axes};
use super::closing::{close_fingers, CloseFailure};
use super::criteria::{p1_contact_angle, p2_surface_quality, p3_task, Weights};
use super::gripper::Gripper;
use super::hand::HandGeometry;
use super::mass::{p4_hold, MassEstimate, PadGrip};
use super::optimise::optimise;
use super::patch::{crest_patch, PadPatch};
use super::refusal::refusal;
use super::sampling::sample_without_replacement;
use super::scene::PlanningScene;
use super::unknown::UnknownProbe;
use super::{Contact, DropReason, Grasp, GraspError, PlanOutput, PlannerConfig, Score};
use crate::geometry::{Isometry3, Plane, Surface, TriMesh, Vector3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

mod pad;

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

impl From<CloseFailure> for DropReason {
    fn from(f: CloseFailure) -> Self {
        match f {
            CloseFailure::NoContact => DropReason::NoContact,
            CloseFailure::TooWide => DropReason::TooWide,
            CloseFailure::TooNarrow => DropReason::TooNarrow,
        }
    }
}

/// Everything one candidate evaluation needs, shared read-only across threads.
struct Context<'a> {
    surface: &'a Surface,
    scores: Option<&'a [f64]>,
    /// The surface's kd-tree, and the reconstruction completed down to the table.
    scene: &'a PlanningScene,
    gripper: &'a Gripper,
    hand: HandGeometry,
    /// The world's up, from the robot's base.
    up: Vector3,
    reach: &'a dyn ArmReach,
    config: &'a PlannerConfig,
    weights: Weights,
    /// θ of eq. 3, radians.
    cone_rad: f64,
    /// The mass estimate for P4, and whether P4 drops and weighs (see `p4_active`).
    mass: Option<&'a MassEstimate>,
    p4_active: bool,
    grip: PadGrip,
    /// The fused grid's unknown space near the object, when the scene has it.
    unknown: Option<UnknownProbe<'a>>,
}

/// Depth of the band of recovered points nearest a pad that it rests on: its 1 mm of
/// rubber, metres (`patch::crest_patch`).
const CREST_BAND_M: f64 = 0.001;

/// On a scene without a space map (a surface not fused from cameras), a contact on a wall of
/// the table completion counts when observed surface lies within this distance of it: the
/// wall's top band, right under a seen lower rim, metres. A scene with the map closes by
/// the unknown-space rule (`unknown`) instead.
const WALL_BAND_M: f64 = 0.006;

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
            &self.scene.mesh,
            self.unknown.as_ref(),
            self.gripper,
            cfg.approach_clearance_m,
            cfg.min_clearance_m,
        )?;
        let tcp = closed.world_from_tcp;
        if self
            .hand
            .table_clearance_m(&tcp, closed.opening_m, &self.scene.table)
            < cfg.table_clearance_m
        {
            return Err(DropReason::TableCollision);
        }
        let y = tcp.rotation * Vector3::y();
        let mut contacts = Vec::with_capacity(2);
        let mut angles = Vec::with_capacity(2);
        let mut quality = Vec::with_capacity(2);
        let mut task = Vec::with_capacity(2);
        // The patch each pad rests on, from the recovered points (`crest_patch`).
        let crests: [Option<PadPatch>; 2] = [(0usize, -1.0), (1, 1.0)].map(|(k, motion)| {
            closed.contacts_observed[k]
                .then(|| {
                    crest_patch(
                        &self.scene.index,
                        self.surface,
                        &self.gripper.pad,
                        &tcp,
                        -motion * closed.contact_width_m / 2.0,
                        motion,
                        CREST_BAND_M,
                    )
                })
                .flatten()
        });
        // Each finger pushes along the line to the other contact: with contacts offset
        // across the closing axis, squeezing turns the object unless that line is inside
        // both friction cones (the antipodal condition).
        let [c_plus, c_minus] = closed.contact_points;
        let line = (c_minus - c_plus).try_normalize(1e-9).unwrap_or(-y);
        // The normal the cone test uses: a pad resting on a crest inside its face presses
        // along its own normal, as the judge's does; elsewhere the measured one.
        let mut pressed = Vec::with_capacity(2);
        for (k, (point, push)) in closed.contact_points.iter().zip([line, -line]).enumerate() {
            let (i, distance_m) = self
                .scene
                .index
                .nearest(point)
                .ok_or(DropReason::NoContact)?;
            let normal = if let Some(c) = crests[k] {
                pressed.push((
                    push,
                    if c.crest_inside {
                        c.pad_normal
                    } else {
                        c.normal
                    },
                ));
                c.normal
            } else if closed.contacts_observed[k] {
                let n = self
                    .patch_normal(point, &push, &tcp)
                    .or_else(|| self.pad_normal(point, &push))
                    .unwrap_or(self.surface.normals[i]);
                pressed.push((push, n));
                n
            } else if self.unknown.is_none() && distance_m <= WALL_BAND_M {
                let n = self
                    .wall_normal(point, &push)
                    .unwrap_or(closed.touched_normals[k]);
                pressed.push((push, n));
                n
            } else {
                return Err(DropReason::UnobservedContact);
            };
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
        // Feasibility as the pads press; P1 (eq. 3) grades the measured surface.
        if p1_contact_angle(&pressed, self.cone_rad) <= 0.0 {
            return Err(DropReason::FrictionCone);
        }
        let p1 = p1_contact_angle(&angles, self.cone_rad);
        let p4 = self.mass.map_or(0.0, |mass| {
            p4_hold(
                &contacts[0].point,
                &contacts[1].point,
                mass,
                &-self.scene.table.normal.into_inner(),
                cfg.p4_load_factor_g * super::mass::GRAVITY_M_S2,
                &self.pad_grip(&contacts, &line, &tcp),
            )
        });
        if self.p4_active && p4 <= 0.0 {
            return Err(DropReason::CannotHold);
        }
        let p2 = p2_surface_quality(&quality, cfg.c_max_m);
        let p3 = if task.is_empty() { 0.0 } else { p3_task(&task) };
        Ok(Scored {
            grasp: Grasp {
                world_from_tcp: tcp,
                width_m: closed.opening_m,
                contacts,
                score: Score {
                    total: self.weights.total(p1, p2, p3, p4),
                    p1,
                    p2,
                    p3,
                    p4,
                },
                joints: [0.0; 7],
            },
            opening_m: closed.opening_m,
        })
    }

    /// The expensive checks of a scored pose: the hand against the object, then the arm.
    fn finish(&self, scored: Scored) -> Result<Grasp, DropReason> {
        let mut grasp = scored.grasp;
        if self
            .scene
            .mesh
            .closing_parts(self.unknown.is_some())
            .any(|(part, _)| {
                self.hand
                    .hits_mesh(&grasp.world_from_tcp, scored.opening_m, part)
            })
        {
            return Err(DropReason::ObjectCollision);
        }
        if let Some(unknown) = &self.unknown {
            let boxes = self.hand.boxes_at(scored.opening_m);
            if boxes.iter().rev().any(|(tcp_from_box, shape)| {
                unknown.box_blocked(&(grasp.world_from_tcp * tcp_from_box), &shape.half_extents)
            }) {
                return Err(DropReason::ObjectCollision);
            }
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
                .table_clearance_m(start, self.gripper.opening_max_m, &self.scene.table);
        let descent_per_m = -(start.rotation * Vector3::z()).dot(&self.scene.table.normal);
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

    /// Candidate `i` of the sampled starts turned by `rotation_rad` (sec. III-D): its closing
    /// axes, each at the depths the table allows, and the best of those poses.
    fn candidate(&self, i: usize, rotation_rad: f64) -> Result<Grasp, DropReason> {
        let point = &self.surface.points[i];
        let normal = self
            .pad_normal(point, &-self.surface.normals[i])
            .unwrap_or(self.surface.normals[i]);
        let mut poses = Vec::new();
        let mut first_failure = None;
        let axes = closing_axes(
            point,
            &normal,
            &self.up,
            &self.scene.index,
            &self.surface.points,
        );
        for axis in axes {
            match candidate_start(
                point,
                &axis,
                rotation_rad,
                &self.up,
                &self.scene.mesh,
                self.unknown.is_some(),
                self.gripper,
            ) {
                Ok(start) => poses.extend(advanced(
                    &start,
                    self.config.depth_step_m,
                    self.depth_limit_m(&start),
                )),
                Err(e) => first_failure = first_failure.or(Some(DropReason::from(e))),
            }
        }
        if poses.is_empty() {
            return Err(first_failure.unwrap_or(DropReason::NoContact));
        }
        self.best_of(&poses)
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

/// Plans grasps on a recovered surface (sec. III-D), indexing it first: [`plan_in_scene`]
/// on a fresh [`PlanningScene`], with the indexing reported as the `setup` stage.
///
/// `mesh` is the extraction's mesh the fingers close on; `task_scores` holds T_i per surface
/// point (required unless `config.baseline`; in baseline mode they only fill in `p3` for
/// comparison).
pub fn plan(
    surface: &Surface,
    mesh: &TriMesh,
    task_scores: Option<&[f64]>,
    table: &Plane,
    gripper: &Gripper,
    reach: &dyn ArmReach,
    config: &PlannerConfig,
) -> Result<PlanOutput, GraspError> {
    let t_setup = Instant::now();
    // Settings first: a bad request should not pay for the indexing.
    config.effective_weights()?;
    let scene = PlanningScene::new(surface, mesh, table)?;
    let setup_ms = ms(t_setup);
    let mut output = plan_in_scene(&scene, surface, task_scores, gripper, reach, config)?;
    output.timings_ms.insert("setup".to_string(), setup_ms);
    if let Some(total) = output.timings_ms.get_mut("total") {
        *total += setup_ms;
    }
    Ok(output)
}

/// Plans grasps on a surface already indexed in `scene` (which must have been built over
/// `surface`). Candidates are evaluated in parallel and collected in sampling order, so the
/// result depends only on the inputs and `config.seed`.
pub fn plan_in_scene(
    scene: &PlanningScene,
    surface: &Surface,
    task_scores: Option<&[f64]>,
    gripper: &Gripper,
    reach: &dyn ArmReach,
    config: &PlannerConfig,
) -> Result<PlanOutput, GraspError> {
    let t_start = Instant::now();
    let mut weights = config.effective_weights()?;
    scene.check_surface(surface)?;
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

    let mass = scene.mass.as_ref();
    if mass.is_none() {
        // No volume to weigh: P4 cannot be judged and neither weighs nor drops.
        weights = weights.with_p4(0.0);
    }
    let ctx = Context {
        surface,
        scores: task_scores,
        scene,
        gripper,
        hand: HandGeometry::new(gripper),
        up: reach.world_from_base().rotation * Vector3::z(),
        reach,
        config,
        weights,
        cone_rad: config.cone_rad(gripper),
        mass,
        p4_active: config.p4_active() && mass.is_some(),
        grip: PadGrip {
            force_n: gripper.max_force_n,
            friction_coefficient: gripper.pad.friction_coefficient,
            torsion_radius_m: gripper.pad.torsion_radius_m,
        },
        unknown: scene
            .unknown_probe(surface)
            .filter(|_| config.close_against_unknown),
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
        .map(|&(i, rotation_rad)| ctx.candidate(i, rotation_rad))
        .collect();
    let task_plan = !config.baseline;
    // Rim pinches on an open vessel (`rim`): one candidate per azimuth, scored and checked
    // like the sampled ones. Not for the paper's baseline, which samples uniformly alone.
    let rim_results: Vec<Result<Grasp, DropReason>> = match scene.rim().filter(|_| task_plan) {
        Some(rim) => {
            let seed = reach.world_from_base().rotation * Vector3::x();
            (0..super::rim::AZIMUTHS)
                .into_par_iter()
                .map(|k| ctx.best_of(&rim.poses(k, &seed)))
                .collect()
        }
        None => Vec::new(),
    };
    let mut dropped: BTreeMap<String, usize> = BTreeMap::new();
    let mut valid: Vec<Grasp> = Vec::new();
    for r in results.into_iter().chain(rim_results) {
        match r {
            Ok(g) => valid.push(g),
            Err(reason) => *dropped.entry(reason.key().to_string()).or_default() += 1,
        }
    }
    let candidates_ms = ms(t_candidates);

    // Stable sort: ties keep sampling order.
    valid.sort_by(|a, b| b.score.total.total_cmp(&a.score.total));
    // A task plan returns task grasps only; the rest are counted and the best kept apart.
    let (mut valid, below_floor): (Vec<Grasp>, Vec<Grasp>) = if task_plan {
        valid
            .into_iter()
            .partition(|g| g.score.p3 >= config.p3_floor)
    } else {
        (valid, Vec::new())
    };
    if !below_floor.is_empty() {
        dropped.insert(
            DropReason::BelowP3Floor.key().to_string(),
            below_floor.len(),
        );
    }
    let t_opt = Instant::now();
    if let Some(best) = valid.first().cloned() {
        let (optimised, _) = optimise(
            best,
            config.optimise_rounds,
            config.optimise_rotation_deg.to_radians(),
            config.optimise_position_m,
            |pose| ctx.evaluate(pose),
        );
        // The optimiser may not leave the task region: below the floor, keep the candidate.
        if !task_plan || optimised.score.p3 >= config.p3_floor {
            valid[0] = optimised;
        }
    }
    let optimise_ms = ms(t_opt);
    valid.truncate(config.max_grasps);
    let refusal = valid
        .is_empty()
        .then(|| refusal(&dropped, below_floor.first(), config, task_plan));
    let not_task_suitable = if valid.is_empty() {
        below_floor.into_iter().next()
    } else {
        None
    };

    let mut timings_ms = BTreeMap::new();
    timings_ms.insert("sampling".to_string(), sampling_ms);
    timings_ms.insert("candidates".to_string(), candidates_ms);
    timings_ms.insert("optimisation".to_string(), optimise_ms);
    timings_ms.insert("total".to_string(), ms(t_start));
    Ok(PlanOutput {
        grasps: valid,
        refusal,
        not_task_suitable,
        mass: mass.copied(),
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
