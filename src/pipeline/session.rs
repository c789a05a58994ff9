//! [`ObjectSession`]: one object being observed and planned for — the pSDF grid (eq. 1)
//! under a memory budget, the keypoint observations of every view, and the last perception
//! with its planning scene, reused by later plans until another frame is fused.
//!
//! The service holds one per client session, the CLI's `plan` one per capture, the
//! evaluation one per trial; all three call the same `integrate`, `perceive` and `plan`.
//! Depth buffers are not kept: once a frame is fused the grid holds what they said, and
//! triangulation only needs each view's camera and 2-D detections ([`KeypointView`]).

use super::memory::MemoryBudget;
use super::perceive::{perceive_with_beside, PerceiveError, PerceiveOptions, Perception};
use super::plan::{plan, PipelineError, PlanReport, TaskScorer};
use crate::camera::{Frame, Silhouette};
use crate::completion::{FreeSpace, SeenFree};
use crate::fusion::{ExtractConfig, FusionConfig, FusionError, PsdfGrid};
use crate::geometry::MeshError;
use crate::geometry::Plane;
use crate::grasp::{ArmReach, ClosingMesh, GraspError, Gripper, PlannerConfig, PlanningScene};
use crate::keypoints::{ClassDef, KeypointView, Keypoints3d};
use crate::segment::{segment_frame, SegmentConfig, SegmentError};
use std::sync::Arc;
use std::time::Instant;

/// Why a session refused or failed a call.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// One frame would allocate more blocks than a frame may.
    #[error("the frame would allocate more than {limit} voxel blocks (a frame may allocate at most {limit}): is the depth or the field of view implausible?")]
    FrameTooLarge {
        /// Blocks a frame may allocate.
        limit: usize,
    },
    /// The session would pass its memory limit.
    #[error("fusing this frame needs up to {needed} bytes, the session holds {held} of its {limit}; plan, or open a new session")]
    SessionMemory {
        /// Upper bound of the frame's new memory.
        needed: u64,
        /// What the session holds.
        held: u64,
        /// Its limit.
        limit: u64,
    },
    /// Every session together would pass the process's limit.
    #[error("fusing this frame needs up to {needed} bytes, sessions hold {used} of the server's {limit}; retry later")]
    PoolMemory {
        /// Upper bound of the frame's new memory.
        needed: u64,
        /// What all sessions hold.
        used: u64,
        /// The process's limit.
        limit: u64,
    },
    /// The frame could not be fused (bad frame or configuration).
    #[error("fusion: {0}")]
    Fusion(#[from] FusionError),
    /// Perception failed (no frames, or no surface).
    #[error("{0}")]
    Perceive(#[from] PerceiveError),
    /// The recovered surface cannot be indexed for planning.
    #[error("planning scene: {0}")]
    Scene(#[from] GraspError),
    /// Planning failed.
    #[error("{0}")]
    Plan(#[from] PipelineError),
    /// A frame without a mask could not be segmented.
    #[error("frame without a mask: {0}")]
    Segment(#[from] SegmentError),
}

/// What segmentation did with a frame that came without a mask.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSegmentation {
    /// The frame's index in the session (0-based).
    pub frame_index: u32,
    /// The chosen cluster (clusters are numbered largest first).
    pub cluster: usize,
    /// Clusters found above the table.
    pub cluster_count: usize,
    /// Pixels of the chosen cluster.
    pub pixel_count: usize,
    /// Why it was chosen.
    pub reason: String,
    /// The fitted table plane, world frame.
    pub table: Plane,
    /// Its inliers' root mean square distance, metres.
    pub table_rms_m: f64,
    /// True when the fitted plane became the session's table (the client gave none).
    pub table_adopted: bool,
}

/// One view to fuse: the frame, and the keypoints the client already knows in 3-D.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Depth, mask, camera and 2-D detections.
    pub frame: Frame,
    /// Keypoints given directly in the world frame (the latest value of a name wins).
    pub keypoints_3d: Keypoints3d,
}

/// What fusing one frame did, and the session's totals after it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntegrateReport {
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
    /// Memory of the session (grid, observations, cached perception).
    pub memory_bytes: u64,
}

/// A perception and the planning scene built on it.
#[derive(Clone)]
pub struct PerceivedScene {
    /// Surface and keypoints.
    pub perception: Arc<Perception>,
    /// The surface indexed for the planner against the session's table.
    pub scene: Arc<PlanningScene>,
    /// Extraction and triangulation time, ms (0 when reused).
    pub perceive_ms: f64,
    /// Scene indexing time, ms (0 when reused).
    pub scene_ms: f64,
    /// True when it came from the session's cache.
    pub reused: bool,
}

/// What a plan needs besides the session: the model, the hand, the arm, the settings.
pub struct PlanRequest<'a> {
    /// The task model; `None` only with `config.baseline`.
    pub model: Option<&'a dyn TaskScorer>,
    /// The hand.
    pub gripper: &'a Gripper,
    /// The arm.
    pub reach: &'a dyn ArmReach,
    /// Planner settings; `config.seed` also seeds the surface sampling of the extraction.
    pub config: PlannerConfig,
}

/// A plan and the perception it was made on.
#[derive(Debug, Clone)]
pub struct SessionPlan {
    /// Grasps, keypoints, model, drop counts and stage timings (perception included).
    pub report: PlanReport,
    /// The perception planned on (for heatmaps and surfaces).
    pub perception: Arc<Perception>,
}

/// The last perception, and its planning scene once one was built.
struct Cached {
    frames_fused: u32,
    seed: u64,
    perception: Arc<Perception>,
    perceive_ms: f64,
    scene: Option<Arc<PlanningScene>>,
    /// The observed mesh indexed against the table while the surface was completed, until
    /// the scene takes it.
    closing: Option<Result<ClosingMesh, MeshError>>,
}

/// One object's fused observations and the state of planning on them.
pub struct ObjectSession {
    class: Arc<ClassDef>,
    table: Plane,
    /// How the table is known: given by the caller, fitted from a frame, or neither yet.
    table_source: TableSource,
    segment: SegmentConfig,
    last_segmentation: Option<FrameSegmentation>,
    grid: PsdfGrid,
    budget: MemoryBudget,
    charged_bytes: u64,
    views: Vec<KeypointView>,
    given_keypoints_3d: Keypoints3d,
    frames_fused: u32,
    cache: Option<Cached>,
}

impl std::fmt::Debug for ObjectSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObjectSession")
            .field("class", &self.class.name)
            .field("frames_fused", &self.frames_fused)
            .field("memory_bytes", &self.memory_bytes())
            .finish()
    }
}

impl ObjectSession {
    /// An empty session for one object of `class` standing on `table`.
    pub fn new(
        class: Arc<ClassDef>,
        table: Plane,
        fusion: FusionConfig,
        budget: MemoryBudget,
    ) -> Result<ObjectSession, SessionError> {
        let grid = PsdfGrid::new(fusion)?;
        let mut session = ObjectSession {
            class,
            table,
            table_source: TableSource::Given,
            segment: SegmentConfig::default(),
            last_segmentation: None,
            grid,
            budget,
            charged_bytes: 0,
            views: Vec::new(),
            given_keypoints_3d: Keypoints3d::new(),
            frames_fused: 0,
            cache: None,
        };
        session.settle_charge();
        Ok(session)
    }

    /// The caller gave no table: the table plane fitted to the first frame segmented without
    /// a mask becomes the session's (until then the table is the one given to `new`).
    pub fn set_table_unknown(&mut self) {
        self.table_source = TableSource::Unknown;
    }

    /// Where the session's table came from: `"given"`, `"fitted"` or `"default"` (none given,
    /// none fitted yet).
    pub fn table_source(&self) -> &'static str {
        match self.table_source {
            TableSource::Given => "given",
            TableSource::Fitted => "fitted",
            TableSource::Unknown => "default",
        }
    }

    /// What segmentation did with the last fused frame; `None` when it had a mask.
    pub fn last_segmentation(&self) -> Option<&FrameSegmentation> {
        self.last_segmentation.as_ref()
    }

    /// Fuses one frame (eq. 1), after checking that the blocks it would allocate fit the
    /// frame's, the session's and the pool's limits: a refused frame allocates nothing. A
    /// frame without a mask is segmented first (`segment`): without that, the table and
    /// everything else in view would be fused into the object.
    pub fn integrate(&mut self, observation: Observation) -> Result<IntegrateReport, SessionError> {
        let Observation {
            mut frame,
            keypoints_3d,
        } = observation;
        frame.validate().map_err(FusionError::from)?;
        self.last_segmentation = None;
        let segmentation = match frame.mask {
            Some(_) => None,
            None => {
                let s = segment_frame(&frame, &self.segment)?;
                let adopt = self.table_source == TableSource::Unknown;
                let report = FrameSegmentation {
                    frame_index: self.frames_fused,
                    cluster: s.chosen,
                    cluster_count: s.clusters.len(),
                    pixel_count: s.pixel_count(),
                    reason: s.reason.clone(),
                    table: s.table,
                    table_rms_m: s.table_in_camera.rms_m,
                    table_adopted: adopt,
                };
                frame.mask = Some(s.mask);
                Some(report)
            }
        };
        let limit = self.budget.max_blocks_per_frame;
        let blocks = self.grid.new_blocks_bound(&frame, limit);
        if blocks > limit {
            return Err(SessionError::FrameTooLarge { limit });
        }
        let view = KeypointView::of_frame(&frame);
        let needed = (blocks * self.grid.bytes_per_new_block() + view.memory_bytes()) as u64
            + keypoints_3d.len() as u64 * 64;
        let held = self.memory_bytes() as u64;
        let limit_bytes = self.budget.max_session_bytes;
        if held.saturating_add(needed) > limit_bytes {
            return Err(SessionError::SessionMemory {
                needed,
                held,
                limit: limit_bytes,
            });
        }
        let pool = &self.budget.pool;
        pool.try_charge(needed)
            .map_err(|used| SessionError::PoolMemory {
                needed,
                used,
                limit: pool.limit_bytes(),
            })?;
        self.charged_bytes += needed;
        let stats = self.grid.integrate(&frame);
        let stats = match stats {
            Ok(stats) => stats,
            Err(err) => {
                self.settle_charge();
                return Err(err.into());
            }
        };
        if let Some(report) = segmentation {
            if report.table_adopted {
                self.table = report.table;
                self.table_source = TableSource::Fitted;
                self.cache = None;
            }
            self.last_segmentation = Some(report);
        }
        self.frames_fused += 1;
        self.views.push(view);
        self.given_keypoints_3d.extend(keypoints_3d);
        self.settle_charge();
        Ok(IntegrateReport {
            frames_total: self.frames_fused,
            pixels_used: stats.pixels_used as u64,
            pixels_dropped: stats.pixels_dropped as u64,
            blocks_allocated: stats.blocks_allocated as u64,
            block_count: self.grid.block_count() as u64,
            memory_bytes: self.memory_bytes() as u64,
        })
    }

    /// The surface and keypoints: the cached ones when nothing was fused since they were
    /// extracted with this `seed`, else fresh ones (which replace the cache).
    pub fn perception(&mut self, seed: u64) -> Result<Arc<Perception>, SessionError> {
        Ok(self.cached(seed)?.perception.clone())
    }

    /// The perception and the planning scene on it, both cached (see
    /// [`ObjectSession::perception`]); the timings are 0 for what was reused.
    pub fn perceive(&mut self, seed: u64) -> Result<PerceivedScene, SessionError> {
        let fresh = !self.is_cached(seed);
        let table = self.table;
        let class = self.class.clone();
        let silhouettes: Vec<Silhouette> = self
            .views
            .iter()
            .filter_map(|v| v.silhouette.clone())
            .collect();
        let cached = self.cached(seed)?;
        let perceive_ms = if fresh { cached.perceive_ms } else { 0.0 };
        let (scene, scene_ms) = match &cached.scene {
            Some(scene) => (scene.clone(), 0.0),
            None => {
                let started = Instant::now();
                let perception = &cached.perception;
                // The scene carries the fused grid's space map and the completed mesh
                // (`PlanningScene::set_space`): with `close_against_unknown` the fingers close
                // on observed and completed surface against unknown space; by default, on the
                // observed mesh and its table walls. The mass is weighed on the observed mesh
                // completed down to the table.
                let extraction = &perception.extraction;
                let mut scene = match cached.closing.take() {
                    Some(closing) => {
                        PlanningScene::with_closing(&extraction.surface, closing, &table)?
                    }
                    None => PlanningScene::new(&extraction.surface, &extraction.mesh, &table)?,
                };
                scene.set_space(
                    &extraction.surface,
                    extraction.space.clone(),
                    perception.completion.as_ref().map(|c| &c.mesh),
                )?;
                // An open vessel of revolution (a cup) also gets rim pinches (`grasp::Rim`).
                let axis = perception
                    .completion
                    .as_ref()
                    .and_then(|c| c.applied.iter().find_map(|a| a.axis));
                if let Some((axis, radius_m)) = axis.and_then(|a| a.fitted_radius_m.map(|r| (a, r)))
                {
                    scene.set_revolution_axis(
                        &extraction.surface,
                        &axis.point,
                        &axis.direction,
                        radius_m,
                    )?;
                }
                // What the cameras saw through, in front of the object (the grid's free
                // space) and beside it (the views' silhouettes), holds no mass.
                let silhouettes: Vec<&Silhouette> = silhouettes.iter().collect();
                let seen_free = SeenFree {
                    space: &perception.extraction.space,
                    silhouettes: &silhouettes,
                };
                scene.carve_free_space(|p| seen_free.is_observed_free(p));
                scene.set_class_densities(&class, &perception.keypoints.keypoints);
                let scene = Arc::new(scene);
                cached.scene = Some(scene.clone());
                (scene, ms_since(started))
            }
        };
        let perceived = PerceivedScene {
            perception: cached.perception.clone(),
            scene,
            perceive_ms,
            scene_ms,
            reused: !fresh && scene_ms == 0.0,
        };
        self.settle_charge();
        Ok(perceived)
    }

    fn is_cached(&self, seed: u64) -> bool {
        self.cache
            .as_ref()
            .is_some_and(|c| c.frames_fused == self.frames_fused && c.seed == seed)
    }

    /// The cache, refreshed first unless it holds this state and `seed`.
    fn cached(&mut self, seed: u64) -> Result<&mut Cached, SessionError> {
        if !self.is_cached(seed) {
            let started = Instant::now();
            let extract = ExtractConfig {
                seed,
                ..ExtractConfig::default()
            };
            let options = PerceiveOptions {
                table: self.table,
                ..PerceiveOptions::default()
            };
            // The planning scene's largest index, the observed mesh's BVH and table walls,
            // needs only the extraction: it is built beside the completion.
            let table = self.table;
            let (perception, closing) = perceive_with_beside(
                &self.grid,
                &self.views,
                &self.class,
                &self.given_keypoints_3d,
                &extract,
                &options,
                |extraction| ClosingMesh::new(&extraction.mesh, &table),
            )?;
            self.cache = Some(Cached {
                frames_fused: self.frames_fused,
                seed,
                perception: Arc::new(perception),
                perceive_ms: ms_since(started),
                scene: None,
                closing: Some(closing),
            });
            self.settle_charge();
        }
        // Filled just above; the error only keeps this free of a panic path.
        self.cache
            .as_mut()
            .ok_or(SessionError::Perceive(PerceiveError::NoFrames))
    }

    /// Plans grasps on the session's perception (computed or reused, see
    /// [`ObjectSession::perceive`]).
    pub fn plan(&mut self, request: &PlanRequest<'_>) -> Result<SessionPlan, SessionError> {
        let perceived = self.perceive(request.config.seed)?;
        let mut report = plan(
            &perceived.perception.extraction,
            &perceived.perception.keypoints,
            request.model,
            &perceived.scene,
            request.gripper,
            request.reach,
            &request.config,
        )?;
        report.timings.perceive_ms = perceived.perceive_ms;
        report.timings.scene_ms = perceived.scene_ms;
        report.timings.perception_reused = perceived.reused;
        Ok(SessionPlan {
            report,
            perception: perceived.perception,
        })
    }

    /// The object's class.
    pub fn class(&self) -> &Arc<ClassDef> {
        &self.class
    }

    /// The support plane.
    pub fn table(&self) -> &Plane {
        &self.table
    }

    /// Frames fused so far.
    pub fn frames_fused(&self) -> u32 {
        self.frames_fused
    }

    /// Blocks in the grid.
    pub fn block_count(&self) -> usize {
        self.grid.block_count()
    }

    /// Bytes held: the grid, the observations and the cached perception.
    pub fn memory_bytes(&self) -> usize {
        let views: usize = self.views.iter().map(KeypointView::memory_bytes).sum();
        let cache = self.cache.as_ref().map_or(0, |c| {
            let e = &c.perception.extraction;
            e.mesh.vertices.len() * (24 + 8)
                + e.mesh.triangles.len() * 12
                + e.surface.len() * 72
                + c.scene.as_ref().map_or(0, |s| s.memory_bytes())
                + match &c.closing {
                    // As the scene counts it: vertices, triangles and ~2 BVH nodes each.
                    Some(Ok(closing)) => closing
                        .parts()
                        .map(|(m, _)| m.vertices().len() * 24 + m.indices().len() * 140)
                        .sum(),
                    _ => 0,
                }
        });
        self.grid.memory_bytes() + views + self.given_keypoints_3d.len() * 64 + cache
    }

    /// Makes the pool's charge for this session equal what it holds now.
    fn settle_charge(&mut self) {
        let held = self.memory_bytes() as u64;
        let pool = &self.budget.pool;
        if held > self.charged_bytes {
            pool.charge(held - self.charged_bytes);
        } else {
            pool.release(self.charged_bytes - held);
        }
        self.charged_bytes = held;
    }
}

impl Drop for ObjectSession {
    fn drop(&mut self) {
        self.budget.pool.release(self.charged_bytes);
    }
}

/// Where a session's table came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TableSource {
    Given,
    Fitted,
    Unknown,
}

fn ms_since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}
