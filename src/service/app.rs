//! The one service core that gRPC and HTTP share: sessions, the model registry behind a
//! swappable `Arc`, and the calls into the pipeline. Handlers in `grpc.rs` and `http.rs`
//! only convert and call methods here.
//!
//! Every CPU-heavy step (fusion, planning, retraining) runs in `spawn_blocking`, so a slow
//! plan occupies one blocking thread and never an async worker: other sessions keep being
//! served while it runs.

use super::config::ServiceConfig;
use super::errors::ServiceError;
use super::models::Models;
use super::proto::v1 as pb;
use super::session::{KeypointView, Outcome, Session};
use super::sessions::{lock, SessionTable};
use super::{convert, metrics};
use crate::fusion::{FusionConfig, PsdfGrid};
use crate::grasp::PlannerConfig;
use crate::robot::Reachability;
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
        let session = lock(session);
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
        let gripper = models.gripper(&session.gripper)?;
        let _reach = Reachability::new(
            models.robot.clone(),
            session.world_from_base,
            gripper.flange_from_tcp()?,
        )
        .with_table(Some(session.table));
        let _ = config;
        Err(ServiceError::Unavailable(
            "PlanGrasp needs the one-call pipeline (pipeline::plan of kg/planner: perceive, \
             score with the task model, plan) and the task-model registry of kg/task; neither \
             is merged into this build"
                .into(),
        ))
    }

    /// Every (class, task) the server can plan for.
    pub fn list_models(&self) -> Result<Vec<pb::ModelInfo>, ServiceError> {
        Err(no_registry())
    }

    /// `GET /v1/models`.
    pub fn models_json(&self) -> Result<serde_json::Value, ServiceError> {
        Err(no_registry())
    }

    /// `GET /v1/models/{class}/{task}`.
    pub fn model_json(&self, _class: &str, _task: &str) -> Result<serde_json::Value, ServiceError> {
        Err(no_registry())
    }

    /// `POST /v1/exemplars`: validate, store, retrain, swap; returns the new model version.
    pub async fn add_exemplar(
        self: &Arc<Self>,
        _exemplar: serde_json::Value,
    ) -> Result<serde_json::Value, ServiceError> {
        Err(no_registry())
    }

    /// `GET /v1/exemplars/{id}`.
    pub fn exemplar_json(&self, _id: &str) -> Result<serde_json::Value, ServiceError> {
        Err(no_registry())
    }

    /// `DELETE /v1/exemplars/{id}`: remove, retrain, swap.
    pub async fn delete_exemplar(
        self: &Arc<Self>,
        _id: &str,
    ) -> Result<serde_json::Value, ServiceError> {
        Err(no_registry())
    }
}

fn no_registry() -> ServiceError {
    ServiceError::Unavailable(
        "models need kg/task's registry, which is not merged into this build".into(),
    )
}

/// The default robot base of the team's world conventions: 0.45 m behind the object.
pub fn default_world_from_base() -> crate::geometry::Isometry3 {
    crate::geometry::Isometry3::translation(-0.45, 0.0, 0.0)
}
