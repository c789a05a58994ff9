//! The trials of Table I, Fig. 5 and the H3 sweep (sec. IV). One trial: an unseen instance
//! (1–3, round robin so the trials split evenly), a random yaw, four noisy views, one
//! perception (pSDF surface and triangulated keypoints), then for each model the same scene
//! is planned (paired comparison), the best grasp is judged on the ground truth, and, if it
//! holds, checked against both tasks' criteria. A planner that returns no grasp, or a model
//! that cannot score the scene (missing keypoints), is a failed trial — never skipped.
//!
//! Departure, for time: the views are rendered at 640×360 (the D415's 1280×720 intrinsics
//! halved) so that 30 trials per class and model finish in minutes on two cores; the noise
//! model still uses the D415's focal length (eq. 7–8).

use super::judge::{Judge, JudgeConfig, Verdict};
use super::physics::{PhysicsConfig, PhysicsJudge, PhysicsVerdict, RigidObject};
use super::suitability::suitability;
use super::EvalError;
use crate::camera::Intrinsics;
use crate::fusion::FusionConfig;
use crate::geometry::Plane;
use crate::grasp::{Gripper, PlannerConfig};
use crate::keypoints::{ClassDef, Keypoints3d};
use crate::pipeline::perceive::Perception;
use crate::pipeline::plan::TaskScorer;
use crate::pipeline::{MemoryBudget, ObjectSession, Observation, PlanRequest};
use crate::robot::Reachability;
use crate::sim::{render_object_scene, render_scene, RenderConfig, Scene, SceneSpec, SimObject};
use crate::task_model::ModelRegistry;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

/// The classes of Table I, in the paper's row order.
pub const TABLE_CLASSES: [&str; 5] = ["brush", "cup", "dustpan", "screwdriver", "spoon"];

/// The task that is not handover: pour for the cup, tool use for the rest.
pub fn tool_task(class: &str) -> &'static str {
    if class == "cup" {
        "pour"
    } else {
        "tool_use"
    }
}

/// A model as the protocol runs it: the baseline or a task model.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum ModelKind {
    /// P1 and P2 only, uniform sampling.
    Baseline,
    /// The baseline with P4 (mass-aware holding) weighed in and enforced.
    BaselineP4,
    /// The (possibly borrowed) task model of this task.
    Task(String),
}

impl ModelKind {
    /// Column name.
    pub fn label(&self) -> String {
        match self {
            ModelKind::Baseline => "baseline".into(),
            ModelKind::BaselineP4 => "baseline_p4".into(),
            ModelKind::Task(t) => t.clone(),
        }
    }
}

/// What happened to one model on one scene.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ModelTrial {
    /// The model.
    pub model: String,
    /// Id of the task model used (e.g. `screwdriver/tool_use` for a borrowed one).
    pub model_id: Option<String>,
    /// Why the planner gave nothing, if it did.
    pub planning_failure: Option<String>,
    /// The planner's estimate of the object's mass (P4's), kg, when it had a volume to weigh:
    /// set beside the judge's true mass (`verdict.mass_kg`) it tells a refusal by a wrong
    /// weight from one by a grasp that truly cannot hold.
    pub estimated_mass_kg: Option<f64>,
    /// The best grasp as judged (TCP pose and opening), if there was one: enough to replay
    /// it in either judge on the trial's ground truth.
    pub grasp: Option<JudgedGrasp>,
    /// The judge's verdict on the best grasp, if there was one.
    pub verdict: Option<Verdict>,
    /// True when the grasp lifts and holds: the physics engine's verdict when it ran, else
    /// the quasi-static judge's.
    pub stable: bool,
    /// The physics engine's verdict on the same grasp, when the engine ran.
    pub physics: Option<PhysicsVerdict>,
    /// Wall time of the engine's trial of this grasp, milliseconds.
    pub physics_ms: Option<f64>,
    /// Task suitability of the grasp (task → suitable), filled for stable grasps.
    pub suits: BTreeMap<String, bool>,
    /// Why each task's criteria failed.
    pub suit_reasons: BTreeMap<String, Vec<String>>,
}

/// The grasp a trial judged.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JudgedGrasp {
    /// TCP pose (y = closing axis, z = approach), world frame.
    pub world_from_tcp: crate::geometry::Isometry3,
    /// Opening before closing, metres.
    pub width_m: f64,
    /// The planner's score (eq. 2 total): what the success calibration maps to a probability.
    pub score: f64,
    /// Its stability part (P1, P2, P4, `outcomes::stability_score`): what the hold
    /// calibration maps to the probability that it holds.
    pub stability: f64,
}

/// One scene and every model's result on it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Trial {
    /// Class.
    pub class: String,
    /// Instance (1–3).
    pub instance: u32,
    /// Yaw on the table, radians.
    pub yaw_rad: f64,
    /// Uniform scale.
    pub scale: f64,
    /// Seed of the scene and the planner.
    pub seed: u64,
    /// Keypoints the triangulation could not place.
    pub missing_keypoints: Vec<String>,
    /// Per model.
    pub models: Vec<ModelTrial>,
}

/// Everything a trial needs that does not change between trials.
pub struct Bench<'a> {
    /// Task models and class definitions.
    pub registry: &'a ModelRegistry,
    /// The hand.
    pub gripper: &'a Gripper,
    /// The arm.
    pub reach: &'a Reachability,
    /// Planner settings (the baseline flag is set per model).
    pub planner: PlannerConfig,
    /// Judge settings.
    pub judge: JudgeConfig,
    /// Settings of the physics engine's judge; `None` runs the quasi-static judge alone.
    pub physics: Option<PhysicsConfig>,
    /// Render settings.
    pub render: RenderConfig,
}

impl<'a> Bench<'a> {
    /// The evaluation's defaults: the paper's planner and judge settings, 640×360 views.
    pub fn new(registry: &'a ModelRegistry, gripper: &'a Gripper, reach: &'a Reachability) -> Self {
        Bench {
            registry,
            gripper,
            reach,
            planner: PlannerConfig::default(),
            judge: JudgeConfig::default(),
            physics: None,
            render: eval_render_config(),
        }
    }
}

/// 640×360 views with the D415's field of view.
pub fn eval_render_config() -> RenderConfig {
    RenderConfig {
        intrinsics: Intrinsics::d415_at_width(640),
        ..RenderConfig::default()
    }
}

/// The spec of trial `index` of a class: instance round robin over 1–3, yaw uniform.
pub fn trial_spec(class: &str, index: usize, seed: u64, scale: f64) -> SceneSpec {
    let class_salt = class
        .bytes()
        .fold(0u64, |h, b| h.wrapping_mul(131).wrapping_add(b as u64));
    let mut rng =
        ChaCha8Rng::seed_from_u64(seed ^ class_salt.rotate_left(17) ^ (index as u64) << 40);
    SceneSpec {
        class: class.to_string(),
        instance: 1 + (index % 3) as u32,
        seed: rng.random(),
        yaw_rad: rng.random_range(0.0..std::f64::consts::TAU),
        scale,
    }
}

/// A rendered, perceived scene.
pub struct Perceived {
    /// The scene with its ground truth.
    pub scene: Scene,
    /// What the robot recovered.
    pub perception: std::sync::Arc<Perception>,
    /// The robot's session on it (the perception is cached there for every model).
    pub session: ObjectSession,
}

impl Bench<'_> {
    /// Renders a scene, fuses its views into a session and perceives it.
    pub fn perceive(&self, spec: &SceneSpec) -> Result<Perceived, EvalError> {
        self.perceive_scene(render_scene(spec, &self.render)?, spec)
    }

    /// Renders and perceives `object` (its own frame) placed as `spec` says, for objects
    /// that are not procedural instances (the scanned ones of `sim::ycb`).
    pub fn perceive_object(
        &self,
        object: &SimObject,
        spec: &SceneSpec,
    ) -> Result<Perceived, EvalError> {
        self.perceive_scene(render_object_scene(object, spec, &self.render)?, spec)
    }

    fn perceive_scene(&self, scene: Scene, spec: &SceneSpec) -> Result<Perceived, EvalError> {
        let class: &ClassDef = self
            .registry
            .class(&spec.class)
            .map_err(|e| EvalError::Model(e.to_string()))?;
        let table = scene.capture.table.unwrap_or_else(Plane::table_z0);
        let perceived = (|| {
            let mut session = ObjectSession::new(
                std::sync::Arc::new(class.clone()),
                table,
                FusionConfig::default(),
                MemoryBudget::unlimited(),
            )?;
            for frame in &scene.capture.frames {
                session.integrate(Observation {
                    frame: frame.clone(),
                    keypoints_3d: Keypoints3d::new(),
                })?;
            }
            let perception = session.perception(spec.seed)?;
            Ok::<_, crate::pipeline::SessionError>((session, perception))
        })();
        let (session, perception) = perceived.map_err(|e| EvalError::Perception(e.to_string()))?;
        Ok(Perceived {
            scene,
            perception,
            session,
        })
    }

    /// Runs every model in `models` on one scene; `tasks` are the criteria checked on
    /// stable grasps.
    pub fn run_trial(
        &self,
        spec: &SceneSpec,
        models: &[ModelKind],
        tasks: &[&str],
    ) -> Result<Trial, EvalError> {
        let perceived = self.perceive(spec)?;
        self.run_perceived(perceived, spec, models, tasks)
    }

    /// [`Bench::run_trial`] on a given object (its own frame) instead of a procedural
    /// instance: the same views, perception, planning and judging.
    pub fn run_trial_on(
        &self,
        object: &SimObject,
        spec: &SceneSpec,
        models: &[ModelKind],
        tasks: &[&str],
    ) -> Result<Trial, EvalError> {
        let perceived = self.perceive_object(object, spec)?;
        self.run_perceived(perceived, spec, models, tasks)
    }

    fn run_perceived(
        &self,
        mut perceived: Perceived,
        spec: &SceneSpec,
        models: &[ModelKind],
        tasks: &[&str],
    ) -> Result<Trial, EvalError> {
        let object = &perceived.scene.object;
        let table = perceived
            .scene
            .capture
            .table
            .unwrap_or_else(Plane::table_z0);
        let judge = Judge::new(object, &table, self.gripper, self.judge.clone())?;
        let engine = match &self.physics {
            None => None,
            Some(config) => Some(PhysicsJudge::new(
                RigidObject::from_sim(object)?,
                &table,
                self.gripper,
                config.clone(),
            )?),
        };
        let mut results = Vec::new();
        for kind in models {
            let resolved = match kind {
                ModelKind::Baseline | ModelKind::BaselineP4 => None,
                ModelKind::Task(task) => Some(
                    self.registry
                        .resolve(&spec.class, task)
                        .map_err(|e| EvalError::Model(e.to_string()))?,
                ),
            };
            let config = PlannerConfig {
                baseline: resolved.is_none(),
                baseline_with_p4: matches!(kind, ModelKind::BaselineP4),
                seed: spec.seed,
                ..self.planner.clone()
            };
            let mut trial = ModelTrial {
                model: kind.label(),
                model_id: resolved.as_ref().map(|r| r.model_id()),
                planning_failure: None,
                estimated_mass_kg: None,
                grasp: None,
                verdict: None,
                stable: false,
                physics: None,
                physics_ms: None,
                suits: BTreeMap::new(),
                suit_reasons: BTreeMap::new(),
            };
            // One session per scene: its perception and planning scene serve every model.
            let request = PlanRequest {
                model: resolved.as_ref().map(|m| m as &dyn TaskScorer),
                gripper: self.gripper,
                reach: self.reach,
                config,
            };
            let report = perceived
                .session
                .plan(&request)
                .map(|p| p.report)
                .map_err(|e| e.to_string());
            let best = match report {
                Err(e) => {
                    trial.planning_failure = Some(e);
                    None
                }
                Ok(r) => {
                    trial.estimated_mass_kg = r.output.mass.map(|m| m.mass_kg);
                    match r.output.grasps.first() {
                        None => {
                            trial.planning_failure = Some(match &r.output.refusal {
                                Some(refusal) => format!(
                                    "refused ({}): {}",
                                    refusal.reason.key(),
                                    refusal.message
                                ),
                                None => format!("no grasp (dropped: {:?})", r.output.dropped),
                            });
                            None
                        }
                        Some(g) => Some(g.clone()),
                    }
                }
            };
            if let Some(g) = best {
                let verdict = judge.judge(&g.world_from_tcp, g.width_m);
                trial.stable = verdict.holds();
                if let Some(engine) = &engine {
                    let started = std::time::Instant::now();
                    let physics = engine.judge(&g.world_from_tcp, g.width_m);
                    trial.physics_ms = Some(started.elapsed().as_secs_f64() * 1e3);
                    trial.stable = physics.held();
                    trial.physics = Some(physics);
                }
                if trial.stable {
                    for task in tasks {
                        let s =
                            suitability(object, task, &verdict, &g.world_from_tcp, self.gripper)?;
                        trial.suits.insert(task.to_string(), s.suitable);
                        trial.suit_reasons.insert(task.to_string(), s.reasons);
                    }
                }
                trial.verdict = Some(verdict);
                trial.grasp = Some(JudgedGrasp {
                    world_from_tcp: g.world_from_tcp,
                    width_m: g.width_m,
                    score: g.score.total,
                    stability: crate::outcomes::stability_score(&g.score),
                });
            }
            results.push(trial);
        }
        Ok(Trial {
            class: spec.class.clone(),
            instance: spec.instance,
            yaw_rad: spec.yaw_rad,
            scale: spec.scale,
            seed: spec.seed,
            missing_keypoints: perceived.perception.keypoints.missing.clone(),
            models: results,
        })
    }
}
