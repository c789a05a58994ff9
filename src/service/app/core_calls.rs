//! The service core's calls into the pipeline and the model store: fusing a frame, planning,
//! listing models and changing exemplars. Each CPU-heavy call runs in `spawn_blocking`.

use super::{App, RecentPlan};
use crate::fusion::ExtractConfig;
use crate::grasp::{PlannerConfig, PlanningScene};
use crate::pipeline::perceive::perceive;
use crate::pipeline::plan::{plan as pipeline_plan, TaskScorer};
use crate::robot::Reachability;
use crate::service::artefacts;
use crate::service::errors::ServiceError;
use crate::service::proto::v1 as pb;
use crate::service::session::{CachedPerception, KeypointView, PlanSummary, Session};
use crate::service::sessions::lock;
use crate::service::{convert, metrics};
use crate::task_model::{Exemplar, ResolvedModel};
use convert::PlanMode;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// What fusing one frame did, and the session's totals after it.
#[derive(Debug, Clone, Copy, Default)]
pub struct FuseStats {
    /// Frames fused in the session so far.
    pub frames_total: u32,
    /// Pixels of this frame that went into the grid.
    pub pixels_used: u64,
    /// Pixels dropped (invalid depth, outside the mask or the depth range).
    pub pixels_dropped: u64,
    /// Voxel blocks this frame allocated.
    pub blocks_allocated: u64,
    /// Blocks in the grid.
    pub block_count: u64,
    /// Memory of the session (grid and observations).
    pub memory_bytes: u64,
}

impl App {
    /// Decodes, validates and fuses one frame into a session, off the async workers.
    pub async fn fuse_frame(
        self: &Arc<Self>,
        session_id: &str,
        frame: pb::Frame,
    ) -> Result<FuseStats, ServiceError> {
        let session = self.sessions.get(session_id)?;
        convert::check_frame_size(&frame, self.config.sessions.max_frame_pixels)?;
        let app = self.clone();
        tokio::task::spawn_blocking(move || app.fuse_blocking(&session, &frame))
            .await
            .map_err(ServiceError::from_join)?
    }

    fn fuse_blocking(
        &self,
        session: &Mutex<Session>,
        frame: &pb::Frame,
    ) -> Result<FuseStats, ServiceError> {
        let limits = &self.config.sessions;
        let (frame, keypoints_3d) = convert::frame_from_pb(frame)?;
        let mut session = lock(session);
        if session.frames_fused >= limits.max_frames_per_session {
            return Err(ServiceError::ResourceExhausted(format!(
                "the session already holds its maximum of {} frames; plan, or open a new session",
                limits.max_frames_per_session
            )));
        }
        let held = session.memory_bytes() as u64;
        if held >= limits.max_session_memory_bytes {
            return Err(ServiceError::ResourceExhausted(format!(
                "the session holds {held} bytes, its limit is {}; plan, or open a new session",
                limits.max_session_memory_bytes
            )));
        }
        let total = self.total_memory_bytes(Some(held));
        if total >= limits.max_total_memory_bytes {
            return Err(ServiceError::ResourceExhausted(format!(
                "sessions hold {total} bytes in total, the server's limit is {}; retry later",
                limits.max_total_memory_bytes
            )));
        }
        let stats = tracing::info_span!("fuse", frame = session.frames_fused).in_scope(|| {
            let start = Instant::now();
            let stats = session.grid.integrate(&frame);
            metrics::stage_ms("fuse", start.elapsed().as_secs_f64() * 1000.0);
            stats
        })?;
        session.frames_fused += 1;
        // The grid now holds what the depth said; keep only what triangulation needs.
        session.keypoint_views.push(KeypointView {
            intrinsics: frame.intrinsics,
            world_from_camera: frame.world_from_camera,
            keypoints_2d: frame.keypoints_2d,
        });
        session.given_keypoints_3d.extend(keypoints_3d);
        metrics::frames_fused(1);
        Ok(FuseStats {
            frames_total: session.frames_fused,
            pixels_used: stats.pixels_used as u64,
            pixels_dropped: stats.pixels_dropped as u64,
            blocks_allocated: stats.blocks_allocated as u64,
            block_count: session.grid.block_count() as u64,
            memory_bytes: session.memory_bytes() as u64,
        })
    }

    /// Memory of every session; the one being fused (locked by the caller) counts as
    /// `locked_bytes`, and sessions busy in another request are skipped rather than waited for.
    fn total_memory_bytes(&self, locked_bytes: Option<u64>) -> u64 {
        let mut total = locked_bytes.unwrap_or(0);
        for (_, session, _) in self.sessions.snapshot() {
            if let Ok(s) = session.try_lock() {
                total += s.memory_bytes() as u64;
            }
        }
        total
    }

    /// Plans grasps for a task on a session's fused frames, off the async workers.
    pub async fn plan(
        self: &Arc<Self>,
        req: pb::PlanGraspRequest,
    ) -> Result<pb::PlanGraspResponse, ServiceError> {
        let session = self.sessions.get(&req.session_id)?;
        let config = self.planner_config(&req)?;
        let app = self.clone();
        let start = Instant::now();
        let response = tokio::task::spawn_blocking(move || {
            tracing::info_span!("plan", task = req.task)
                .in_scope(|| app.plan_blocking(&session, &req, config))
        })
        .await
        .map_err(ServiceError::from_join)??;
        tracing::info!(
            elapsed_ms = start.elapsed().as_secs_f64() * 1000.0,
            "planned"
        );
        Ok(response)
    }

    /// The planner settings a request asks for, validated.
    fn planner_config(&self, req: &pb::PlanGraspRequest) -> Result<PlannerConfig, ServiceError> {
        let mut config = PlannerConfig {
            baseline: convert::plan_mode_from_pb(req.mode)? == PlanMode::Baseline,
            max_grasps: if req.max_grasps == 0 {
                self.config.default_max_grasps as usize
            } else {
                req.max_grasps as usize
            },
            seed: req.seed,
            ..PlannerConfig::default()
        };
        if config.max_grasps > 100 {
            return Err(ServiceError::InvalidArgument(format!(
                "max_grasps {} is more than 100",
                config.max_grasps
            )));
        }
        if let Some(w) = &req.weights {
            config.weights = [w.w1, w.w2, w.w3];
        }
        // The planner's own check gives the message (weights sum to 1, non-negative, ...).
        config.effective_weights()?;
        Ok(config)
    }

    fn plan_blocking(
        &self,
        session: &Mutex<Session>,
        req: &pb::PlanGraspRequest,
        config: PlannerConfig,
    ) -> Result<pb::PlanGraspResponse, ServiceError> {
        let models = self.models()?;
        let mut session = lock(session);
        let class = models.class(&session.object_class)?;
        if !class.tasks.contains(&req.task) {
            return Err(ServiceError::NotFound(format!(
                "class {:?} has no task {:?}; its tasks are {}",
                class.name,
                req.task,
                class.tasks.join(", ")
            )));
        }
        if session.frames_fused == 0 {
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
        .with_table(Some(session.table));
        // The registry as it is now: an upload during this plan does not change it.
        let registry = models.registry();
        let resolved = if config.baseline {
            // The baseline ignores the model, but reports its scores when there is one.
            registry.resolve(&class.name, &req.task).ok()
        } else {
            Some(registry.resolve(&class.name, &req.task)?)
        };
        let start = Instant::now();
        let cached = session
            .perception
            .as_ref()
            .filter(|c| c.frames_fused == session.frames_fused && c.seed == req.seed)
            .map(|c| (c.perception.clone(), c.scene.clone()));
        let reused = cached.is_some();
        let (perception, scene) = match cached {
            Some(cached) => cached,
            None => {
                let frames = session.keypoint_frames();
                let extract = ExtractConfig {
                    seed: req.seed,
                    ..ExtractConfig::default()
                };
                let fresh = Arc::new(tracing::info_span!("perceive").in_scope(|| {
                    perceive(
                        &session.grid,
                        &frames,
                        &class,
                        &session.given_keypoints_3d,
                        &extract,
                    )
                })?);
                let extraction = &fresh.extraction;
                let mut scene =
                    PlanningScene::new(&extraction.surface, &extraction.mesh, &session.table)?;
                scene.set_class_densities(&class, &fresh.keypoints.keypoints);
                let scene = Arc::new(scene);
                session.perception = Some(CachedPerception {
                    frames_fused: session.frames_fused,
                    seed: req.seed,
                    perception: fresh.clone(),
                    scene: scene.clone(),
                });
                (fresh, scene)
            }
        };
        let perceive_ms = start.elapsed().as_secs_f64() * 1000.0;
        let scorer = resolved.as_ref().map(Scorer);
        let report = tracing::info_span!("plan_grasps").in_scope(|| {
            pipeline_plan(
                &perception.extraction,
                &perception.keypoints,
                scorer.as_ref().map(|s| s as &dyn TaskScorer),
                &scene,
                &gripper,
                &reach,
                &config,
            )
        })?;
        let mut timings_ms = report.output.timings_ms.clone();
        // "perceive_reused" marks a plan that took the session's last perception.
        let stage = if reused {
            "perceive_reused"
        } else {
            "perceive"
        };
        timings_ms.insert(stage.into(), perceive_ms);
        for (stage, ms) in &timings_ms {
            metrics::stage_ms(stage, *ms);
        }
        let (model_id, model_version) = match (&report.model, config.baseline) {
            (_, true) => (String::new(), 0),
            (Some(m), false) => (m.id.clone(), m.version),
            (None, false) => (String::new(), 0),
        };
        let mode = if config.baseline {
            "baseline"
        } else {
            "task_model"
        };
        let model_label = if config.baseline {
            "baseline".to_string()
        } else {
            format!("{model_id}@{model_version}")
        };
        metrics::plan(mode, &model_label);
        let plan_id = new_plan_id();
        session.plans.push(PlanSummary {
            plan_id: plan_id.clone(),
            task: req.task.clone(),
            model_id: if config.baseline {
                "baseline".into()
            } else {
                model_id.clone()
            },
            model_version,
            grasps: report.output.grasps.len(),
        });
        let object_class = session.object_class.clone();
        drop(session);

        let artefacts = artefacts::render(&perception, &report, &class, &gripper);
        if let Err(err) = &artefacts {
            tracing::warn!(error = %err, "cannot render the plan's heatmap");
        }
        let (heatmap_png, surface_ply) = artefacts.unwrap_or((None, None));
        self.remember_plan(RecentPlan {
            plan_id: plan_id.clone(),
            object_class,
            task: req.task.clone(),
            model_id: if config.baseline {
                "baseline".into()
            } else {
                model_id.clone()
            },
            model_version,
            grasps: report.output.grasps.len(),
            best_score: report.output.grasps.first().map(|g| g.score.total),
            breakdown: report.output.breakdown_line(),
            latency_ms: timings_ms.values().sum(),
            heatmap_png,
            surface_ply,
        });
        Ok(pb::PlanGraspResponse {
            plan_id,
            grasps: report
                .output
                .grasps
                .iter()
                .enumerate()
                .map(|(i, g)| convert::grasp_to_pb(i + 1, g))
                .collect(),
            keypoints: report
                .keypoints
                .iter()
                .map(|(name, p)| pb::Keypoint3d {
                    name: name.clone(),
                    position: Some(convert::point_to_pb(p)),
                })
                .collect(),
            missing_keypoints: perception.keypoints.missing.clone(),
            model_id,
            model_version,
            timings_ms: timings_ms.into_iter().collect(),
            dropped: report
                .output
                .dropped
                .iter()
                .map(|(k, v)| (k.clone(), *v as u64))
                .collect(),
            ..convert::refusal_fields(&report.output)
        })
    }

    /// Every (class, task) the server can plan for.
    pub fn list_models(&self) -> Result<Vec<pb::ModelInfo>, ServiceError> {
        Ok(self
            .models()?
            .rows()
            .into_iter()
            .map(|r| pb::ModelInfo {
                object_class: r.class,
                task: r.task,
                model_id: r.model_id,
                version: r.version,
                exemplar_count: r.exemplar_ids.len() as u32,
            })
            .collect())
    }

    /// `GET /v1/models`.
    pub fn models_json(&self) -> Result<serde_json::Value, ServiceError> {
        Ok(serde_json::json!({ "models": self.models()?.rows() }))
    }

    /// `GET /v1/models/{class}/{task}`.
    pub fn model_json(&self, class: &str, task: &str) -> Result<serde_json::Value, ServiceError> {
        let models = self.models()?;
        models
            .class(class)
            .map_err(|e| ServiceError::NotFound(e.to_string()))?;
        let row = models
            .rows()
            .into_iter()
            .find(|r| r.class == class && r.task == task)
            .ok_or_else(|| {
                ServiceError::NotFound(format!("class {class:?} has no task {task:?}"))
            })?;
        serde_json::to_value(row).map_err(|e| ServiceError::Internal(e.to_string()))
    }

    /// `POST /v1/exemplars`: validate, store, retrain off the runtime, swap; returns the new
    /// model version.
    pub async fn add_exemplar(
        self: &Arc<Self>,
        exemplar: Exemplar,
    ) -> Result<serde_json::Value, ServiceError> {
        self.models()?;
        let app = self.clone();
        let model = format!("{}/{}", exemplar.class, exemplar.task);
        let start = Instant::now();
        let result = tokio::task::spawn_blocking(move || {
            let models = app.models()?;
            tracing::info_span!("retrain", model = %format!("{}/{}", exemplar.class, exemplar.task))
                .in_scope(|| models.add_exemplar(exemplar))
        })
        .await
        .map_err(ServiceError::from_join)?;
        metrics::retrain(&model, result.is_ok(), start.elapsed());
        let added = result?;
        tracing::info!(
            model,
            version = added.model.version,
            "exemplar added, model swapped in"
        );
        Ok(serde_json::json!({
            "id": added.exemplar_id,
            "model_id": added.model.id(),
            "version": added.model.version,
            "exemplar_ids": added.model.exemplar_ids,
        }))
    }

    /// `GET /v1/exemplars/{id}`.
    pub fn exemplar_json(&self, id: &str) -> Result<serde_json::Value, ServiceError> {
        let exemplar = self.models()?.exemplar(id)?;
        serde_json::to_value(exemplar).map_err(|e| ServiceError::Internal(e.to_string()))
    }

    /// `DELETE /v1/exemplars/{id}`: remove, retrain, swap.
    pub async fn delete_exemplar(
        self: &Arc<Self>,
        id: &str,
    ) -> Result<serde_json::Value, ServiceError> {
        self.models()?;
        let app = self.clone();
        let owned = id.to_string();
        let start = Instant::now();
        let result = tokio::task::spawn_blocking(move || app.models()?.delete_exemplar(&owned))
            .await
            .map_err(ServiceError::from_join)?;
        let model = result?;
        metrics::retrain(&model.id(), true, start.elapsed());
        Ok(serde_json::json!({
            "deleted": id,
            "model_id": model.id(),
            "version": model.version,
        }))
    }
}

/// 64 random bits as hex: a plan id only has to be unique within a session.
fn new_plan_id() -> String {
    format!("{:016x}", rand::random::<u64>())
}

/// The registry's resolved model as the planner's [`TaskScorer`].
struct Scorer<'a>(&'a ResolvedModel);

impl TaskScorer for Scorer<'_> {
    fn model_id(&self) -> String {
        self.0.model_id()
    }
    fn model_version(&self) -> u64 {
        self.0.version()
    }
    fn required_keypoints(&self) -> Vec<String> {
        self.0.required_keypoints()
    }
    fn score_points(
        &self,
        points: &[crate::geometry::Point3],
        keypoints: &crate::keypoints::Keypoints3d,
    ) -> Result<Vec<f64>, String> {
        self.0.score(points, keypoints).map_err(|e| e.to_string())
    }
}
