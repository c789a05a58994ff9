//! Planning on a session, off the async workers: resolve the model, plan on the session's
//! [`ObjectSession`](crate::pipeline::ObjectSession), record the plan, render its artefacts.

use super::{App, RecentPlan};
use crate::grasp::{Gripper, PlannerConfig};
use crate::keypoints::ClassDef;
use crate::outcomes::{GraspScore, PlanCalibration};
use crate::pipeline::{plan_sequence, PlanRequest, SessionPlan, TaskScorer};
use crate::robot::Reachability;
use crate::service::api::{check_len, echo, PlanGrasps, PlannedGrasps, MAX_NAME_LEN};
use crate::service::artefacts;
use crate::service::config::ArtefactPolicy;
use crate::service::errors::ServiceError;
use crate::service::metrics;
use crate::service::session::{GraspDetail, PlanSummary, Session};
use crate::service::sessions::lock;
use crate::task_model::{ResolvedModel, TaskSequence};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Most grasps one plan may return.
const MAX_GRASPS: usize = 100;

impl App {
    /// Plans grasps for a task on a session's fused frames, off the async workers.
    pub async fn plan(self: &Arc<Self>, req: PlanGrasps) -> Result<PlannedGrasps, ServiceError> {
        check_len("task", &req.task, MAX_NAME_LEN)?;
        for task in &req.tasks {
            check_len("tasks", task, MAX_NAME_LEN)?;
        }
        if !req.tasks.is_empty() && !req.task.is_empty() && req.task != req.tasks[0] {
            return Err(ServiceError::InvalidArgument(format!(
                "task {} and tasks [{}] disagree: with a sequence, leave task empty or set it to the first",
                echo(&req.task),
                req.tasks.iter().map(|t| echo(t)).collect::<Vec<_>>().join(", ")
            )));
        }
        if !req.tasks.is_empty() && req.baseline {
            return Err(ServiceError::InvalidArgument(
                "the baseline has no task term: a task sequence needs the task-model mode".into(),
            ));
        }
        let session = self.session(&req.session_id)?;
        let config = self.planner_config(&req)?;
        let app = self.clone();
        let start = Instant::now();
        let planned = tokio::task::spawn_blocking(move || {
            tracing::info_span!("plan", task = %echo(&req.task))
                .in_scope(|| app.plan_on(&session, &req, config))
        })
        .await
        .map_err(ServiceError::from_join)??;
        tracing::info!(
            elapsed_ms = start.elapsed().as_secs_f64() * 1000.0,
            "planned"
        );
        Ok(planned)
    }

    /// The planner settings a request asks for, validated.
    fn planner_config(&self, req: &PlanGrasps) -> Result<PlannerConfig, ServiceError> {
        let max_grasps = match req.max_grasps {
            None | Some(0) => self.config.default_max_grasps as usize,
            Some(n) => n as usize,
        };
        if max_grasps > MAX_GRASPS {
            return Err(ServiceError::InvalidArgument(format!(
                "max_grasps {max_grasps} is more than {MAX_GRASPS}"
            )));
        }
        let mut config = PlannerConfig {
            baseline: req.baseline,
            max_grasps,
            seed: req.seed,
            ..PlannerConfig::default()
        };
        if let Some(w) = req.weights {
            config.weights = w;
        }
        // The planner's own check gives the message (weights sum to 1, non-negative, ...).
        config.effective_weights()?;
        Ok(config)
    }

    /// Resolves the model(s), plans on the session's object and records the plan.
    fn plan_on(
        &self,
        session: &Mutex<Session>,
        req: &PlanGrasps,
        config: PlannerConfig,
    ) -> Result<PlannedGrasps, ServiceError> {
        let models = self.models()?;
        let mut session = lock(session);
        let class = session.object.class().clone();
        let tasks = req.task_list();
        for task in &tasks {
            if !class.tasks.contains(task) {
                return Err(ServiceError::NotFound(format!(
                    "class {:?} has no task {}; its tasks are {}",
                    class.name,
                    echo(task),
                    class.tasks.join(", ")
                )));
            }
        }
        if session.object.frames_fused() == 0 {
            return Err(ServiceError::FailedPrecondition(
                "the session has no fused frame yet: stream frames before planning".into(),
            ));
        }
        let gripper = models.gripper(&session.gripper)?.clone();
        let reach = Reachability::new(
            models.robot.clone(),
            session.world_from_base,
            gripper.flange_from_tcp()?,
        )
        .with_table(Some(*session.object.table()));
        // The registry as it is now: an upload during this plan does not change it.
        let registry = models.registry();
        let mut sequence_parts = None;
        // The weight of P3 in the total: a sequence's calibration takes each task's factor
        // in its place (see `App::success_estimates`).
        let w3_effective = (1.0 - config.p4_weight) * config.weights[2];
        let mut task_versions = Vec::new();
        let plan = if req.tasks.is_empty() {
            let resolved: Option<ResolvedModel> = if config.baseline {
                // The baseline ignores the model, but reports its scores when there is one.
                registry.resolve(&class.name, &req.task).ok()
            } else {
                Some(registry.resolve(&class.name, &req.task)?)
            };
            let request = PlanRequest {
                model: resolved.as_ref().map(|m| m as &dyn TaskScorer),
                gripper: &gripper,
                reach: &reach,
                config,
            };
            tracing::info_span!("plan_grasps").in_scope(|| session.object.plan(&request))?
        } else {
            let sequence = TaskSequence::new(
                tasks
                    .iter()
                    .map(|t| registry.resolve(&class.name, t))
                    .collect::<Result<Vec<_>, _>>()?,
            )?;
            task_versions = sequence.models().iter().map(|m| m.version()).collect();
            let request = PlanRequest {
                model: None,
                gripper: &gripper,
                reach: &reach,
                config,
            };
            let planned = tracing::info_span!("plan_sequence")
                .in_scope(|| plan_sequence(&mut session.object, &sequence, &request))?;
            sequence_parts = Some((
                planned.factors,
                planned.not_task_suitable_factors.unwrap_or_default(),
                planned.conflict,
            ));
            planned.plan
        };
        let factors: &[Vec<crate::task_model::TaskFactor>] = sequence_parts
            .as_ref()
            .map_or(&[][..], |(factors, _, _)| factors.as_slice());
        let calibration = SequenceCalibration {
            task_versions: &task_versions,
            w3_effective,
            factors,
        };
        let mut planned = self.record(
            &mut session,
            req,
            plan.report.clone(),
            &plan,
            &class.name,
            &calibration,
        )?;
        if let Some((factors, apart, conflict)) = sequence_parts {
            planned.task_factors = factors;
            planned.not_task_suitable_factors = apart;
            planned.conflict = conflict;
        }
        drop(session);
        self.remember(req, &planned, &plan, &gripper, &class);
        Ok(planned)
    }

    /// Gives the plan an id and its grasps their success probabilities (the grasp offered
    /// as not task-suitable: its hold probability), keeps its summary in the session and
    /// counts it.
    fn record(
        &self,
        session: &mut Session,
        req: &PlanGrasps,
        report: crate::pipeline::PlanReport,
        plan: &SessionPlan,
        class: &str,
        calibration: &SequenceCalibration<'_>,
    ) -> Result<PlannedGrasps, ServiceError> {
        for (stage, ms) in report.timings.stages() {
            metrics::stage_ms(stage, ms);
        }
        let (model_id, model_version) = match (&report.model, report.baseline) {
            (Some(m), false) => (m.id.clone(), m.version),
            _ => (String::new(), 0),
        };
        let (mode, label) = if report.baseline {
            ("baseline", "baseline".to_string())
        } else {
            ("task_model", format!("{model_id}@{model_version}"))
        };
        metrics::plan(mode, &label);
        let tasks = req.task_list();
        let inputs: Vec<GraspScore> = report
            .output
            .grasps
            .iter()
            .enumerate()
            .map(|(i, g)| GraspScore {
                total: g.score.total,
                p3: g.score.p3,
                factors: calibration
                    .factors
                    .get(i)
                    .map_or_else(Vec::new, |f| f.iter().map(|f| f.factor).collect()),
            })
            .collect();
        // The baseline's score has no task term; its outcomes are counted under "baseline"
        // and its probability comes from the same (class, task) calibration.
        let success = self.success_estimates(
            &PlanCalibration {
                class,
                tasks: &tasks,
                model_version,
                task_versions: calibration.task_versions,
                w3_effective: calibration.w3_effective,
            },
            &inputs,
        )?;
        let not_task_suitable_success = match &report.output.not_task_suitable {
            Some(g) => Some(self.hold_estimate(class, &g.score)?),
            None => None,
        };
        let plan_id = new_plan_id();
        let point = |p: &crate::geometry::Point3| [p.x, p.y, p.z];
        session.plans.push(PlanSummary {
            plan_id: plan_id.clone(),
            task: tasks.join(">"),
            model_id: if report.baseline {
                "baseline".into()
            } else {
                model_id.clone()
            },
            model_version,
            grasps: report.output.grasps.len(),
            tasks: tasks.clone(),
            grasp_details: report
                .output
                .grasps
                .iter()
                .zip(&success)
                .map(|(g, s)| GraspDetail {
                    score: g.score.total,
                    stability: crate::outcomes::stability_score(&g.score),
                    predicted_success: s.probability,
                    contacts_m: g.contacts.iter().map(|c| point(&c.point)).collect(),
                })
                .collect(),
            keypoints_m: report
                .keypoints
                .iter()
                .map(|(k, p)| (k.clone(), point(p)))
                .collect(),
        });
        Ok(PlannedGrasps {
            plan_id,
            missing_keypoints: plan.perception.keypoints.missing.clone(),
            report,
            model_id,
            model_version,
            tasks,
            task_factors: Vec::new(),
            not_task_suitable_factors: Vec::new(),
            conflict: None,
            success,
            not_task_suitable_success,
        })
    }

    /// Keeps the plan (and, unless the policy is off, its artefacts) for the dashboard.
    fn remember(
        &self,
        req: &PlanGrasps,
        planned: &PlannedGrasps,
        plan: &SessionPlan,
        gripper: &Gripper,
        class: &ClassDef,
    ) {
        let report = &planned.report;
        let (heatmap_png, surface_ply) = if self.config.plan_artefacts == ArtefactPolicy::Off {
            (None, None)
        } else {
            match artefacts::render(&plan.perception, report, class, gripper) {
                Ok(rendered) => rendered,
                Err(err) => {
                    tracing::warn!(error = %err, "cannot render the plan's heatmap");
                    (None, None)
                }
            }
        };
        self.remember_plan(RecentPlan {
            plan_id: planned.plan_id.clone(),
            session_id: req.session_id.clone(),
            object_class: class.name.clone(),
            task: planned.tasks.join(">"),
            model_id: if report.baseline {
                "baseline".into()
            } else {
                planned.model_id.clone()
            },
            model_version: planned.model_version,
            grasps: report.output.grasps.len(),
            best_score: report.output.grasps.first().map(|g| g.score.total),
            breakdown: report.output.breakdown_line(),
            latency_ms: report.timings.total_ms(),
            heatmap_png,
            surface_ply,
        });
    }
}

/// What a sequence's calibration needs beyond the plan: each task's model version, the
/// weight of P3 in the total, and each grasp's per-task factors (all empty for one task).
struct SequenceCalibration<'a> {
    task_versions: &'a [u64],
    w3_effective: f64,
    factors: &'a [Vec<crate::task_model::TaskFactor>],
}

/// 128 random bits as hex from the OS-seeded generator: under the capability policy a plan
/// id is what grants access to its artefacts, so it must not be guessable.
fn new_plan_id() -> String {
    format!("{:032x}", rand::random::<u128>())
}
