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
use super::session::{Outcome, Session};
use super::sessions::{lock, SessionTable};
use super::{convert, metrics};
use crate::fusion::{FusionConfig, PsdfGrid};
use metrics_exporter_prometheus::PrometheusHandle;
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

mod core_calls;
pub use core_calls::FuseStats;

/// Success counts of one model, for the dashboard.
#[derive(Debug, Clone, Default)]
pub struct OutcomeCounts {
    /// Outcomes reported by a robot that executed the grasp (synthetic ones excluded).
    pub reported: u64,
    /// Of which the object was held.
    pub held: u64,
    /// Of which the task was met.
    pub task_met: u64,
    /// Synthetic outcomes (demo, load generator, tests): counted apart, never in the rates.
    pub synthetic: u64,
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
    /// The best grasp's P1–P4, or the refusal's reason.
    pub breakdown: String,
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
        if let Some(models) = &models {
            metrics::register_models(&models.model_versions());
        }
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
            None => crate::robot::default_world_from_base(),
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
            perception: None,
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
            synthetic: req.synthetic,
        });
        let model = format!("{}@{}", plan.model_id, plan.model_version);
        metrics::outcome(&model, req.held, req.task_met, req.synthetic);
        let mut outcomes = lock(&self.outcomes);
        let counts = outcomes.entry(model).or_default();
        if req.synthetic {
            counts.synthetic += 1;
        } else {
            counts.reported += 1;
            counts.held += u64::from(req.held);
            counts.task_met += u64::from(req.task_met);
        }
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
