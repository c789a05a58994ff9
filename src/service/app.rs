//! The one service core that gRPC and HTTP share: sessions, the model registry behind a
//! swappable `Arc`, and the calls into the pipeline. Handlers in `grpc.rs` and `http.rs`
//! only convert and call methods here.
//!
//! Every CPU-heavy step (fusion, planning, retraining) runs in `spawn_blocking`, so a slow
//! plan occupies one blocking thread and never an async worker: other sessions keep being
//! served while it runs.

use super::artefacts;
use super::config::ServiceConfig;
use super::errors::ServiceError;
use super::models::Models;
use super::proto::v1 as pb;
use super::session::{KeypointView, Outcome, PlanSummary, Session};
use super::sessions::{lock, SessionTable};
use super::{convert, metrics};
use crate::fusion::ExtractConfig;
use crate::fusion::{FusionConfig, PsdfGrid};
use crate::grasp::PlannerConfig;
use crate::pipeline::perceive::perceive;
use crate::pipeline::plan::{plan as pipeline_plan, TaskScorer};
use crate::robot::Reachability;
use crate::task_model::{Exemplar, ResolvedModel};
use convert::PlanMode;
use metrics_exporter_prometheus::PrometheusHandle;
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Success counts of one model, for the dashboard.
#[derive(Debug, Clone, Default)]
pub struct OutcomeCounts {
    /// Outcomes reported.
    pub reported: u64,
    /// Of which the object was held.
    pub held: u64,
    /// Of which the task was met.
    pub task_met: u64,
}

/// A plan shown on the dashboard.
#[derive(Debug, Clone)]
pub struct RecentPlan {
    /// Plan id.
    pub plan_id: String,
    /// Object class.
    pub object_class: String,
    /// Task.
    pub task: String,
    /// Model used.
    pub model_id: String,
    /// Its version.
    pub model_version: u64,
    /// Grasps returned.
    pub grasps: usize,
    /// Best score, if any grasp.
    pub best_score: Option<f64>,
    /// Wall time of the whole plan call, milliseconds.
    pub latency_ms: f64,
    /// The heatmap of the task scores with the best grasp, PNG bytes.
    pub heatmap_png: Option<Vec<u8>>,
    /// The scored surface as a binary PLY (points, normals, `score` property).
    pub surface_ply: Option<Vec<u8>>,
}

/// The shared state of a running server.
pub struct App {
    /// Configuration it was started with.
    pub config: ServiceConfig,
    /// Open sessions.
    pub sessions: SessionTable<Session>,
    /// Prometheus handle (renders `/metrics`).
    pub metrics: PrometheusHandle,
    /// The model store, once loaded (`None`: not ready, see `load_error`).
    models: Option<Models>,
    load_error: Option<String>,
    ready: AtomicBool,
    started: Instant,
    recent_plans: Mutex<VecDeque<RecentPlan>>,
    outcomes: Mutex<BTreeMap<String, OutcomeCounts>>,
}

impl App {
    /// Builds the state: installs metrics and loads the models from `config.models_dir`.
    pub fn new(config: ServiceConfig) -> Result<Arc<App>, ServiceError> {
        config
            .validate()
            .map_err(|e| ServiceError::InvalidArgument(e.to_string()))?;
        let metrics = metrics::handle().map_err(ServiceError::Internal)?;
        let sessions = SessionTable::new(
            config.sessions.max_sessions,
            Duration::from_secs_f64(config.sessions.idle_ttl_s),
        );
        // A store that fails to load leaves the server up but not ready: health and /readyz
        // say so, and every planning call answers UNAVAILABLE with the reason.
        let (models, load_error) = match Models::load(&config.models_dir) {
            Ok(models) => (Some(models), None),
            Err(err) => {
                tracing::error!(models_dir = %config.models_dir.display(), error = %err, "cannot load the model store");
                (None, Some(err.to_string()))
            }
        };
        let ready = models.is_some();
        let app = App {
            config,
            sessions,
            metrics,
            models,
            load_error,
            ready: AtomicBool::new(ready),
            started: Instant::now(),
            recent_plans: Mutex::new(VecDeque::new()),
            outcomes: Mutex::new(BTreeMap::new()),
        };
        Ok(Arc::new(app))
    }

    /// True once the models are loaded and the server can plan.
    pub fn is_ready(&self) -> bool {
        self.ready.load(Ordering::Acquire)
    }

    /// The loaded models, or UNAVAILABLE with the reason they are not.
    pub fn models(&self) -> Result<&Models, ServiceError> {
        self.models.as_ref().ok_or_else(|| {
            ServiceError::Unavailable(format!(
                "the model store is not loaded: {}",
                self.load_error.as_deref().unwrap_or("still loading")
            ))
        })
    }

    /// Time since start.
    pub fn uptime(&self) -> Duration {
        self.started.elapsed()
    }

    /// The limits a new session gets.
    pub fn limits(&self) -> pb::SessionLimits {
        let s = &self.config.sessions;
        pb::SessionLimits {
            max_frames: s.max_frames_per_session,
            max_frame_pixels: s.max_frame_pixels,
            max_memory_bytes: s.max_session_memory_bytes,
            idle_ttl_s: s.idle_ttl_s,
        }
    }

    /// Opens a session.
    pub fn open_session(&self, req: &pb::OpenSessionRequest) -> Result<String, ServiceError> {
        self.models()?.class(&req.object_class)?;
        let table = convert::plane_from_pb(req.table.as_ref())?;
        let world_from_base = match &req.world_from_base {
            Some(pose) => convert::pose_from_pb(Some(pose), "world_from_base")?,
            None => default_world_from_base(),
        };
        if !(req.voxel_size_m == 0.0 || (req.voxel_size_m.is_finite() && req.voxel_size_m > 0.0)) {
            return Err(ServiceError::InvalidArgument(format!(
                "voxel_size_m must be positive (or 0 for the default), got {}",
                req.voxel_size_m
            )));
        }
        let gripper = if req.gripper.is_empty() {
            self.config.default_gripper.clone()
        } else {
            req.gripper.clone()
        };
        self.models()?.gripper(&gripper)?;
        let mut fusion = FusionConfig::default();
        if req.voxel_size_m > 0.0 {
            fusion.voxel_size_m = req.voxel_size_m;
            // Keep the default truncation of three voxels at any voxel size.
            fusion.truncation_m = 3.0 * req.voxel_size_m;
        }
        let grid = PsdfGrid::new(fusion)?;
        let id = self.sessions.insert(Session {
            object_class: req.object_class.clone(),
            table,
            world_from_base,
            gripper,
            grid,
            frames_fused: 0,
            keypoint_views: Vec::new(),
            given_keypoints_3d: BTreeMap::new(),
            plans: Vec::new(),
            outcomes: Vec::new(),
        })?;
        metrics::sessions_open(self.sessions.len());
        Ok(id)
    }

    /// Records an outcome reported by the robot.
    pub fn report_outcome(&self, req: &pb::ReportOutcomeRequest) -> Result<u32, ServiceError> {
        if req.note.len() > 1024 {
            return Err(ServiceError::InvalidArgument(
                "note is longer than 1 KiB".into(),
            ));
        }
        let session = self.sessions.get(&req.session_id)?;
        let mut session = lock(&session);
        let plan = session.plan(&req.plan_id).cloned().ok_or_else(|| {
            ServiceError::NotFound(format!(
                "plan {:?} was not produced by this session",
                req.plan_id
            ))
        })?;
        if req.grasp_rank == 0 || req.grasp_rank as usize > plan.grasps {
            return Err(ServiceError::InvalidArgument(format!(
                "grasp_rank {} is not in 1..={} for plan {:?}",
                req.grasp_rank, plan.grasps, plan.plan_id
            )));
        }
        session.outcomes.push(Outcome {
            plan_id: plan.plan_id.clone(),
            grasp_rank: req.grasp_rank,
            held: req.held,
            task_met: req.task_met,
            note: req.note.clone(),
        });
        let model = format!("{}@{}", plan.model_id, plan.model_version);
        metrics::outcome(&model, req.held, req.task_met);
        let mut outcomes = lock(&self.outcomes);
        let counts = outcomes.entry(model).or_default();
        counts.reported += 1;
        counts.held += u64::from(req.held);
        counts.task_met += u64::from(req.task_met);
        Ok(session.outcomes.len() as u32)
    }

    /// Closes a session and frees it.
    pub fn close_session(
        &self,
        session_id: &str,
    ) -> Result<pb::CloseSessionResponse, ServiceError> {
        let session = self.sessions.remove(session_id)?;
        metrics::sessions_open(self.sessions.len());
        let session = lock(&session);
        Ok(pb::CloseSessionResponse {
            frames_fused: session.frames_fused,
            plans: session.plans.len() as u32,
            outcomes: session.outcomes.len() as u32,
        })
    }

    /// Removes idle sessions (called by the sweeper).
    pub fn sweep(&self) {
        let expired = self.sessions.sweep();
        if expired > 0 {
            tracing::info!(expired, "closed idle sessions");
            metrics::sessions_expired(expired);
        }
        metrics::sessions_open(self.sessions.len());
    }

    /// Recent plans, newest first.
    pub fn recent_plans(&self) -> Vec<RecentPlan> {
        lock(&self.recent_plans).iter().rev().cloned().collect()
    }

    /// The heatmap PNG of a recent plan.
    pub fn plan_heatmap_png(&self, plan_id: &str) -> Result<Vec<u8>, ServiceError> {
        self.recent_plan(plan_id)?
            .heatmap_png
            .ok_or_else(|| ServiceError::NotFound(format!("plan {plan_id:?} has no heatmap")))
    }

    /// The scored surface PLY of a recent plan.
    pub fn plan_surface_ply(&self, plan_id: &str) -> Result<Vec<u8>, ServiceError> {
        self.recent_plan(plan_id)?
            .surface_ply
            .ok_or_else(|| ServiceError::NotFound(format!("plan {plan_id:?} has no surface")))
    }

    fn recent_plan(&self, plan_id: &str) -> Result<RecentPlan, ServiceError> {
        lock(&self.recent_plans)
            .iter()
            .find(|p| p.plan_id == plan_id)
            .cloned()
            .ok_or_else(|| {
                ServiceError::NotFound(format!(
                    "plan {plan_id:?} is not among the {} most recent plans",
                    self.config.recent_plans
                ))
            })
    }

    /// Outcome counts per `model@version`.
    pub fn outcome_counts(&self) -> BTreeMap<String, OutcomeCounts> {
        lock(&self.outcomes).clone()
    }

    /// Remembers a plan for the dashboard, keeping the configured number.
    pub fn remember_plan(&self, plan: RecentPlan) {
        let mut recent = lock(&self.recent_plans);
        recent.push_back(plan);
        while recent.len() > self.config.recent_plans {
            recent.pop_front();
        }
    }
}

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
        let frames = session.keypoint_frames();
        let extract = ExtractConfig {
            seed: req.seed,
            ..ExtractConfig::default()
        };
        let start = Instant::now();
        let perception = tracing::info_span!("perceive").in_scope(|| {
            perceive(
                &session.grid,
                &frames,
                &class,
                &session.given_keypoints_3d,
                &extract,
            )
        })?;
        let perceive_ms = start.elapsed().as_secs_f64() * 1000.0;
        let scorer = resolved.as_ref().map(Scorer);
        let report = tracing::info_span!("plan_grasps").in_scope(|| {
            pipeline_plan(
                &perception.extraction,
                &perception.keypoints,
                scorer.as_ref().map(|s| s as &dyn TaskScorer),
                &session.table,
                &gripper,
                &reach,
                &config,
            )
        })?;
        let mut timings_ms = report.output.timings_ms.clone();
        timings_ms.insert("perceive".into(), perceive_ms);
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

/// The default robot base of the team's world conventions: 0.45 m behind the object.
pub fn default_world_from_base() -> crate::geometry::Isometry3 {
    crate::geometry::Isometry3::translation(-0.45, 0.0, 0.0)
}
