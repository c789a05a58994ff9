//! `pipeline::plan`: the one core call that turns a perceived object into ranked grasps
//! (sec. III-D), shared by the CLI, the service and the evaluation. A plain function of
//! values: the recovered surface and keypoints, the surface's planning indexes (built once
//! per perception, see `grasp::PlanningScene`), the task model (or the baseline), the
//! gripper, the arm and the planner's settings.
//!
//! The task model enters through [`TaskScorer`], so this call does not care whether the
//! model is the class's own or borrowed (H2); `task_model::ResolvedModel` implements it, and
//! is the one adapter every caller uses.

use crate::fusion::Extraction;
use crate::geometry::Point3;
use crate::grasp::{self, ArmReach, GraspError, Gripper, PlanOutput, PlannerConfig, PlanningScene};
use crate::keypoints::{Keypoints3d, Triangulation};
use crate::pipeline::timings::{drop_counts, DropCounts, StageTimings};
use crate::task_model::TaskModelError;
use std::time::Instant;

/// Why the pipeline could not plan.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The task model needs keypoints that were not found.
    #[error("task model {model} needs keypoints {missing:?}, which were not found in the frames or given in 3-D")]
    MissingKeypoints {
        /// `class/task` of the model.
        model: String,
        /// The names that are missing.
        missing: Vec<String>,
    },
    /// The task model could not score the surface (for instance the keypoints it was given
    /// coincide, so no link frame exists).
    #[error("task model {model} failed to score the surface: {source}")]
    Scoring {
        /// `class/task` of the model.
        model: String,
        /// What went wrong.
        source: TaskModelError,
    },
    /// Neither a task model nor the baseline was asked for.
    #[error("no task model given and the baseline is not selected")]
    NoTaskModel,
    /// The planner rejected its input.
    #[error("planner: {0}")]
    Grasp(#[from] GraspError),
}

/// A task model as the planner sees it: scores T_i ∈ [0, 1] per surface point.
pub trait TaskScorer {
    /// `class/task` of the model actually used.
    fn model_id(&self) -> String;
    /// Its version.
    fn model_version(&self) -> u64;
    /// Keypoints it needs (in the object's class names).
    fn required_keypoints(&self) -> Vec<String>;
    /// T_i for every point.
    fn score_points(
        &self,
        points: &[Point3],
        keypoints: &Keypoints3d,
    ) -> Result<Vec<f64>, TaskModelError>;
}

/// Which model a plan used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelUsed {
    /// `class/task` of the model actually used.
    pub id: String,
    /// Its version.
    pub version: u64,
}

/// Everything a plan produced.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanReport {
    /// Ranked grasps, and the planner's own dropped counts and timings as string maps
    /// (with `task_scoring` added), the shape of the planner's JSON output.
    pub output: PlanOutput,
    /// Dropped candidates per reason.
    pub dropped: DropCounts,
    /// Stage timings; perception and scene indexing are filled by the caller that did them
    /// (see `pipeline::ObjectSession`).
    pub timings: StageTimings,
    /// The 3-D keypoints used.
    pub keypoints: Keypoints3d,
    /// The task model used; `None` for the baseline without a model.
    pub model: Option<ModelUsed>,
    /// True when planned as the paper's baseline.
    pub baseline: bool,
    /// T_i per surface point when a model was applied (for heatmaps).
    pub task_scores: Option<Vec<f64>>,
}

/// Plans grasps for a perceived object; `scene` indexes `extraction`'s surface and mesh.
///
/// With `config.baseline` the model is optional: when given, its scores are computed and
/// reported in `p3` (but not used), so the baseline and the task-guided plan of one capture
/// can be compared grasp by grasp.
pub fn plan(
    extraction: &Extraction,
    keypoints: &Triangulation,
    model: Option<&dyn TaskScorer>,
    scene: &PlanningScene,
    gripper: &Gripper,
    reach: &dyn ArmReach,
    config: &PlannerConfig,
) -> Result<PlanReport, PipelineError> {
    let started = Instant::now();
    let scores = match model {
        None if !config.baseline => return Err(PipelineError::NoTaskModel),
        None => None,
        Some(m) => {
            let missing: Vec<String> = m
                .required_keypoints()
                .into_iter()
                .filter(|k| !keypoints.keypoints.contains_key(k))
                .collect();
            if !missing.is_empty() {
                return Err(PipelineError::MissingKeypoints {
                    model: m.model_id(),
                    missing,
                });
            }
            let scores = m
                .score_points(&extraction.surface.points, &keypoints.keypoints)
                .map_err(|source| PipelineError::Scoring {
                    model: m.model_id(),
                    source,
                })?;
            Some(scores)
        }
    };
    let scoring_ms = started.elapsed().as_secs_f64() * 1e3;
    let mut output = grasp::plan_in_scene(
        scene,
        &extraction.surface,
        scores.as_deref(),
        gripper,
        reach,
        config,
    )?;
    output
        .timings_ms
        .insert("task_scoring".to_string(), scoring_ms);
    let timings = StageTimings {
        task_scoring_ms: scoring_ms,
        ..StageTimings::from_planner(&output)
    };
    Ok(PlanReport {
        dropped: drop_counts(&output),
        timings,
        output,
        keypoints: keypoints.keypoints.clone(),
        model: model.map(|m| ModelUsed {
            id: m.model_id(),
            version: m.model_version(),
        }),
        baseline: config.baseline,
        task_scores: scores,
    })
}

impl TaskScorer for crate::task_model::ResolvedModel {
    fn model_id(&self) -> String {
        crate::task_model::ResolvedModel::model_id(self)
    }
    fn model_version(&self) -> u64 {
        self.version()
    }
    fn required_keypoints(&self) -> Vec<String> {
        crate::task_model::ResolvedModel::required_keypoints(self)
    }
    fn score_points(
        &self,
        points: &[Point3],
        keypoints: &Keypoints3d,
    ) -> Result<Vec<f64>, TaskModelError> {
        self.score(points, keypoints)
    }
}

impl TaskScorer for crate::task_model::TaskSequence {
    fn model_id(&self) -> String {
        crate::task_model::TaskSequence::model_id(self)
    }
    fn model_version(&self) -> u64 {
        // One number cannot name several models; the first task's stands for the plan and
        // the callers report every task's model beside it.
        self.models().first().map_or(0, |m| m.version())
    }
    fn required_keypoints(&self) -> Vec<String> {
        crate::task_model::TaskSequence::required_keypoints(self)
    }
    fn score_points(
        &self,
        points: &[Point3],
        keypoints: &Keypoints3d,
    ) -> Result<Vec<f64>, TaskModelError> {
        self.score(points, keypoints)
    }
}
