//! The one service core that gRPC and HTTP share: sessions, the model registry behind a
//! swappable `Arc`, and the calls into the pipeline. Handlers in `grpc.rs` and `http.rs`
//! only convert and call methods here.
//!
//! Every CPU-heavy step (fusion, planning, retraining) runs in `spawn_blocking`, so a slow
//! plan occupies one blocking thread and never an async worker: other sessions keep being
//! served while it runs.

use super::api::{
    check_len, echo, ClosedSession, OpenSession, OutcomeReport, OutcomeStored, SessionLimits,
    MAX_ID_LEN, MAX_NAME_LEN, MAX_NOTE_LEN,
};
use super::config::{ArtefactPolicy, ServiceConfig};
use super::errors::ServiceError;
use super::metrics;
use super::models::Models;
use super::session::{Outcome, Session};
use super::sessions::{lock, SessionTable};
use crate::fusion::FusionConfig;
use crate::outcomes::{OutcomeKey, OutcomeRecord};
use crate::pipeline::{MemoryBudget, MemoryPool, ObjectSession};
use metrics_exporter_prometheus::PrometheusHandle;
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::watch;

mod admin;
mod calibration;
mod fuse;
mod learning;
mod owners;
mod planning;

pub use calibration::HoldCalibrationView;
pub use learning::{calibration_key, Learning};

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
    /// The session that made it (its artefacts expire with it under the capability policy).
    pub session_id: String,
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
    /// The memory every session charges before it allocates.
    pub memory: Arc<MemoryPool>,
    /// The model store, once loaded (unset: not ready, see `load_error`).
    models: std::sync::OnceLock<Models>,
    load_error: Mutex<Option<String>>,
    store_online: AtomicBool,
    ready: AtomicBool,
    draining: AtomicBool,
    drain_over: watch::Sender<bool>,
    started: Instant,
    recent_plans: Mutex<VecDeque<RecentPlan>>,
    outcomes: Mutex<BTreeMap<String, OutcomeCounts>>,
    /// The durable outcomes, proposals and calibration, or why they could not be opened.
    learning: learning::LearningSlot,
    /// Where the fleet's sessions are (a database store only; see `owners`).
    registry: std::sync::OnceLock<crate::store::SessionRegistry>,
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
            config.sessions.max_sessions_per_client,
            Duration::from_secs_f64(config.sessions.idle_ttl_s),
        );
        let memory = MemoryPool::new(config.sessions.max_total_memory_bytes);
        // A store that fails to load leaves the server up but not ready: health and /readyz
        // say so, and every planning call answers UNAVAILABLE with the reason. A database
        // that is unreachable at start is tried again with backoff (see `fleet`).
        let is_database = matches!(
            config.store_spec(),
            Ok(super::config::StoreSpec::Postgres(_))
        );
        let (models, database, load_error) = match super::fleet::load_models(&config) {
            Ok((models, database)) => (Some(models), database, None),
            Err(err) => {
                tracing::error!(store = %super::fleet::store_label(&config), models_dir = %config.models_dir.display(), error = %err, "cannot load the model store");
                (None, None, Some(err.to_string()))
            }
        };
        if let Some(models) = &models {
            metrics::register_models(&models.model_versions());
        }
        // Outcomes that cannot be stored durably must not be accepted: the server stays up
        // but not ready, as with a model store that fails to load. A database store's
        // outcomes are in the database, opened with its models.
        let learning = learning::LearningSlot::default();
        let learning_ok = match (&models, is_database) {
            (Some(m), true) => learning.install(
                Learning::open_shared(m.state.clone(), &config.outcomes_dir, &config.models_dir),
                "database",
            ),
            (None, true) => {
                learning.wait_for("waiting for the database");
                false
            }
            (_, false) => learning.install(
                Learning::open(&config.outcomes_dir, &config.models_dir),
                &config.outcomes_dir.display().to_string(),
            ),
        };
        let load_error = match load_error {
            None if !learning_ok => Some(format!("outcome store: {}", learning.error())),
            e => e,
        };
        let ready = models.is_some() && learning_ok;
        let loaded = models.is_some();
        let cell = std::sync::OnceLock::new();
        if let Some(models) = models {
            let _ = cell.set(models);
        }
        let app = App {
            config,
            sessions,
            metrics,
            memory,
            models: cell,
            load_error: Mutex::new(load_error),
            store_online: AtomicBool::new(loaded || !is_database),
            ready: AtomicBool::new(ready),
            draining: AtomicBool::new(false),
            drain_over: watch::channel(false).0,
            started: Instant::now(),
            recent_plans: Mutex::new(VecDeque::new()),
            outcomes: Mutex::new(BTreeMap::new()),
            learning,
            registry: std::sync::OnceLock::new(),
        };
        let app = Arc::new(app);
        metrics::store_online(app.store_online.load(Ordering::Acquire));
        if is_database {
            super::fleet::start(&app, loaded.then_some(database));
        }
        Ok(app)
    }

    /// Installs models loaded after start (a database that was unreachable at start).
    pub(crate) fn set_models(&self, models: Models) {
        metrics::register_models(&models.model_versions());
        let state = models.state.clone();
        if self.models.set(models).is_ok() {
            // The database's outcomes are read now that it answers.
            let learning_ok = self.learning.is_open()
                || self.learning.install(
                    Learning::open_shared(
                        state,
                        &self.config.outcomes_dir,
                        &self.config.models_dir,
                    ),
                    "database",
                );
            *lock(&self.load_error) =
                (!learning_ok).then(|| format!("outcome store: {}", self.learning.error()));
            self.set_store_online(true);
            self.ready.store(learning_ok, Ordering::Release);
        }
    }

    /// Opens the database's outcomes if that failed when the models were loaded (the
    /// database went away in between): the replica turns ready once it works.
    pub(crate) fn retry_learning(&self) {
        if self.learning.is_open() {
            return;
        }
        let Ok(models) = self.models() else { return };
        let opened = Learning::open_shared(
            models.state.clone(),
            &self.config.outcomes_dir,
            &self.config.models_dir,
        );
        if self.learning.install(opened, "database") {
            *lock(&self.load_error) = None;
            self.ready.store(true, Ordering::Release);
        }
    }

    /// Why the models are not loaded yet.
    pub(crate) fn set_load_error(&self, why: String) {
        *lock(&self.load_error) = Some(why);
    }

    /// Whether the store answers (a lost database: the last models keep serving).
    pub(crate) fn set_store_online(&self, online: bool) {
        self.store_online.store(online, Ordering::Release);
        metrics::store_online(online);
    }

    /// False while the database is lost: uploads are refused with UNAVAILABLE, plans go on
    /// with the models already loaded.
    pub fn store_online(&self) -> bool {
        self.store_online.load(Ordering::Acquire)
    }

    /// True once the models are loaded and the server can plan, until it starts draining.
    pub fn is_ready(&self) -> bool {
        self.ready.load(Ordering::Acquire) && !self.is_draining()
    }

    /// True once shutdown has begun.
    pub fn is_draining(&self) -> bool {
        self.draining.load(Ordering::Acquire)
    }

    /// Shutdown has begun: readiness turns false at once; new sessions are refused.
    pub fn start_draining(&self) {
        self.draining.store(true, Ordering::Release);
    }

    /// The drain deadline has passed: open streams end with UNAVAILABLE.
    pub fn end_drain(&self) {
        self.start_draining();
        self.drain_over.send_replace(true);
    }

    /// Resolves when the drain deadline has passed (see [`App::end_drain`]).
    pub fn drain_over(&self) -> impl std::future::Future<Output = ()> + Send + 'static {
        let mut rx = self.drain_over.subscribe();
        async move {
            let _ = rx.wait_for(|over| *over).await;
        }
    }

    /// The loaded models, or UNAVAILABLE with the reason they are not.
    pub fn models(&self) -> Result<&Models, ServiceError> {
        self.models.get().ok_or_else(|| {
            ServiceError::Unavailable(format!(
                "the model store is not loaded: {}",
                lock(&self.load_error).as_deref().unwrap_or("still loading")
            ))
        })
    }

    /// Time since start.
    pub fn uptime(&self) -> Duration {
        self.started.elapsed()
    }

    /// The limits a new session gets.
    pub fn limits(&self) -> SessionLimits {
        let s = &self.config.sessions;
        SessionLimits {
            max_frames: s.max_frames_per_session,
            max_frame_pixels: s.max_frame_pixels,
            max_memory_bytes: s.max_session_memory_bytes,
            idle_ttl_s: s.idle_ttl_s,
        }
    }

    /// Opens a session.
    pub fn open_session(&self, req: OpenSession) -> Result<String, ServiceError> {
        if self.is_draining() {
            return Err(ServiceError::Unavailable(
                "the server is shutting down; open the session on another replica".into(),
            ));
        }
        check_len("object_class", &req.object_class, MAX_NAME_LEN)?;
        let models = self.models()?;
        let class = models.class(&req.object_class)?;
        let gripper = match req.gripper {
            Some(name) => {
                check_len("gripper", &name, MAX_NAME_LEN)?;
                name
            }
            None => self.config.default_gripper.clone(),
        };
        models.gripper(&gripper)?;
        let fusion = self.fusion_config(req.voxel_size_m)?;
        let limits = &self.config.sessions;
        let budget = MemoryBudget {
            max_session_bytes: limits.max_session_memory_bytes,
            max_blocks_per_frame: limits.max_blocks_per_frame,
            pool: self.memory.clone(),
        };
        let mut object = ObjectSession::new(class, req.table, fusion, budget)?;
        if !req.table_given {
            object.set_table_unknown();
        }
        let session = Session {
            object,
            world_from_base: req
                .world_from_base
                .unwrap_or_else(crate::robot::default_world_from_base),
            gripper,
            plans: Vec::new(),
            outcomes: Vec::new(),
            client: req.client.0.clone(),
        };
        let id = self.sessions.insert(&req.client.0, session)?;
        metrics::sessions_open(self.sessions.len());
        self.register_session(&id);
        Ok(id)
    }

    /// The grid settings of a session asking for `voxel_size_m`.
    fn fusion_config(&self, voxel_size_m: Option<f64>) -> Result<FusionConfig, ServiceError> {
        let mut fusion = FusionConfig::default();
        let Some(voxel) = voxel_size_m else {
            return Ok(fusion);
        };
        let floor = self.config.sessions.min_voxel_size_m;
        if !(voxel.is_finite() && voxel >= floor) {
            return Err(ServiceError::InvalidArgument(format!(
                "voxel_size_m must be at least {floor} m on this server (or 0 for the default {} m), got {voxel}",
                fusion.voxel_size_m
            )));
        }
        fusion.voxel_size_m = voxel;
        // Keep the default truncation of three voxels at any voxel size.
        fusion.truncation_m = 3.0 * voxel;
        fusion
            .validate()
            .map_err(|e| ServiceError::InvalidArgument(e.to_string()))?;
        Ok(fusion)
    }

    /// Records an outcome reported by the robot durably (see `learning`); returns how many
    /// the session holds, the record's id and the proposal's, if one was asked for.
    pub fn report_outcome(&self, req: OutcomeReport) -> Result<OutcomeStored, ServiceError> {
        if req.note.len() > MAX_NOTE_LEN {
            return Err(ServiceError::InvalidArgument(format!(
                "note is {} bytes long, the limit is {MAX_NOTE_LEN}",
                req.note.len()
            )));
        }
        check_len("plan_id", &req.plan_id, MAX_ID_LEN)?;
        let session = self.session(&req.session_id)?;
        let mut session = lock(&session);
        let plan = session.plan(&req.plan_id).cloned().ok_or_else(|| {
            ServiceError::NotFound(format!(
                "plan {} was not produced by this session",
                echo(&req.plan_id)
            ))
        })?;
        if req.grasp_rank == 0 || req.grasp_rank as usize > plan.grasps {
            return Err(ServiceError::InvalidArgument(format!(
                "grasp_rank {} is not in 1..={} for plan {:?}",
                req.grasp_rank, plan.grasps, plan.plan_id
            )));
        }
        let detail = plan
            .grasp_details
            .get(req.grasp_rank as usize - 1)
            .cloned()
            .unwrap_or_default();
        let record = OutcomeRecord {
            id: crate::outcomes::new_id(),
            key: OutcomeKey {
                class: session.object.class().name.clone(),
                task: plan.tasks.join(">"),
                model_id: plan.model_id.clone(),
                model_version: plan.model_version,
            },
            plan_id: plan.plan_id.clone(),
            grasp_rank: req.grasp_rank,
            score: detail.score,
            stability: Some(detail.stability),
            predicted_success: detail.predicted_success,
            held: req.held,
            task_met: req.task_met,
            synthetic: req.synthetic,
            note: req.note.clone(),
            reported_unix_s: crate::outcomes::unix_now_s(),
            contacts_m: detail.contacts_m,
            keypoints_m: plan.keypoints_m.clone(),
        };
        let stored_key = record.key.clone();
        let (outcome_id, proposal_id) = self.store_outcome(record, req.propose_exemplar)?;
        session.outcomes.push(Outcome {
            plan_id: plan.plan_id.clone(),
            grasp_rank: req.grasp_rank,
            held: req.held,
            task_met: req.task_met,
            note: req.note,
            synthetic: req.synthetic,
        });
        let model = format!("{}@{}", plan.model_id, plan.model_version);
        metrics::outcome(&model, req.held, req.task_met, req.synthetic);
        if let Ok(learning) = self.learning() {
            if let Some(counts) = learning.store.counts().get(&stored_key) {
                metrics::stored_outcomes(&stored_key, counts);
            }
            if let Some(ece) = learning.store.calibration_error(&stored_key) {
                metrics::calibration_error(&stored_key, ece);
            }
        }
        let mut outcomes = lock(&self.outcomes);
        let counts = outcomes.entry(model).or_default();
        if req.synthetic {
            counts.synthetic += 1;
        } else {
            counts.reported += 1;
            counts.held += u64::from(req.held);
            counts.task_met += u64::from(req.task_met);
        }
        Ok(OutcomeStored {
            outcomes_recorded: session.outcomes.len() as u32,
            outcome_id,
            proposal_id,
        })
    }

    /// The session with this id (the id's length checked first).
    pub fn session(&self, session_id: &str) -> Result<Arc<Mutex<Session>>, ServiceError> {
        check_len("session_id", session_id, MAX_ID_LEN)?;
        self.sessions
            .get(session_id)
            .map_err(|err| self.not_held_here(session_id, err))
    }

    /// Closes a session and frees it.
    pub fn close_session(&self, session_id: &str) -> Result<ClosedSession, ServiceError> {
        check_len("session_id", session_id, MAX_ID_LEN)?;
        let session = self
            .sessions
            .remove(session_id)
            .map_err(|err| self.not_held_here(session_id, err))?;
        self.unregister_session(session_id);
        metrics::sessions_open(self.sessions.len());
        self.forget_plans_of(&[session_id.to_string()]);
        let session = lock(&session);
        Ok(ClosedSession {
            frames_fused: session.object.frames_fused(),
            plans: session.plans.len() as u32,
            outcomes: session.outcomes.len() as u32,
        })
    }

    /// Removes idle sessions (called by the sweeper).
    pub fn sweep(&self) {
        let expired = self.sessions.sweep();
        if !expired.is_empty() {
            tracing::info!(expired = expired.len(), "closed idle sessions");
            metrics::sessions_expired(expired.len());
            for id in &expired {
                self.unregister_session(id);
            }
            self.forget_plans_of(&expired);
        }
        metrics::sessions_open(self.sessions.len());
    }

    /// Under the capability policy a plan's artefacts live as long as its session.
    fn forget_plans_of(&self, session_ids: &[String]) {
        if self.config.plan_artefacts == ArtefactPolicy::Capability {
            lock(&self.recent_plans).retain(|p| !session_ids.contains(&p.session_id));
        }
    }

    /// Recent plans, newest first.
    pub fn recent_plans(&self) -> Vec<RecentPlan> {
        lock(&self.recent_plans).iter().rev().cloned().collect()
    }

    /// The heatmap PNG of a recent plan (the caller has applied the artefact policy).
    pub fn plan_heatmap_png(&self, plan_id: &str) -> Result<Vec<u8>, ServiceError> {
        self.recent_plan(plan_id)?
            .heatmap_png
            .ok_or_else(|| ServiceError::NotFound(format!("plan {} has no heatmap", echo(plan_id))))
    }

    /// The scored surface PLY of a recent plan (the caller has applied the artefact policy).
    pub fn plan_surface_ply(&self, plan_id: &str) -> Result<Vec<u8>, ServiceError> {
        self.recent_plan(plan_id)?
            .surface_ply
            .ok_or_else(|| ServiceError::NotFound(format!("plan {} has no surface", echo(plan_id))))
    }

    fn recent_plan(&self, plan_id: &str) -> Result<RecentPlan, ServiceError> {
        let not_found = || {
            ServiceError::NotFound(format!(
                "plan {} is not among the {} most recent plans",
                echo(plan_id),
                self.config.recent_plans
            ))
        };
        if self.config.plan_artefacts == ArtefactPolicy::Off {
            return Err(not_found());
        }
        lock(&self.recent_plans)
            .iter()
            .find(|p| p.plan_id == plan_id)
            .cloned()
            .ok_or_else(not_found)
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
