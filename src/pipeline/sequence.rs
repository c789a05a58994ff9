//! Planning for a task sequence on a session (eq. 5 over several tasks, see
//! `task_model::sequence`): the sequence scores the surface with `∏_j T_j`, a pair of tasks
//! that no surface point suits together is refused before any candidate is tried, and every
//! returned grasp carries each task's factor of its P3.

use super::plan::{ModelUsed, PipelineError, PlanReport, TaskScorer};
use super::session::{ObjectSession, PlanRequest, SessionError, SessionPlan};
use super::timings::{drop_counts, StageTimings};
use crate::grasp::{PlanOutput, Refusal, RefusalReason};
use crate::task_model::{TaskConflict, TaskFactor, TaskSequence};

/// A sequence's plan: the plan itself, each task's factor per grasp, and the conflict when
/// no grasp meets every task.
#[derive(Debug, Clone)]
pub struct SequencePlan {
    /// The plan (its refusal names the conflicting pair when there is no grasp).
    pub plan: SessionPlan,
    /// Per returned grasp, in rank order: each task's factor, in the sequence's order.
    pub factors: Vec<Vec<TaskFactor>>,
    /// The same for the grasp offered apart as not task-suitable, if any.
    pub not_task_suitable_factors: Option<Vec<TaskFactor>>,
    /// Set when no grasp meets every task: the pair that conflicts (or is least compatible).
    pub conflict: Option<TaskConflict>,
}

/// Plans for `sequence` on `session`; `request.model` is ignored (the sequence scores).
pub fn plan_sequence(
    session: &mut ObjectSession,
    sequence: &TaskSequence,
    request: &PlanRequest<'_>,
) -> Result<SequencePlan, SessionError> {
    let floor = request.config.p3_floor;
    let perception = session.perception(request.config.seed)?;
    let missing: Vec<String> = sequence
        .required_keypoints()
        .into_iter()
        .filter(|k| !perception.keypoints.keypoints.contains_key(k))
        .collect();
    if !missing.is_empty() {
        return Err(PipelineError::MissingKeypoints {
            model: sequence.model_id(),
            missing,
        }
        .into());
    }
    let points = &perception.extraction.surface.points;
    let product = sequence
        .score(points, &perception.keypoints.keypoints)
        .map_err(|source| PipelineError::Scoring {
            model: sequence.model_id(),
            source,
        })?;
    let model = Some(ModelUsed {
        id: sequence.model_id(),
        version: TaskScorer::model_version(sequence),
    });
    if let Some(conflict) = sequence.conflict(floor).filter(|c| c.proven) {
        // Provably no grasp: say which pair, without trying a candidate.
        let output = PlanOutput {
            refusal: Some(Refusal {
                reason: RefusalReason::P3BelowFloor,
                message: conflict.message(floor),
            }),
            ..PlanOutput::default()
        };
        let report = PlanReport {
            dropped: drop_counts(&output),
            timings: StageTimings::default(),
            output,
            keypoints: perception.keypoints.keypoints.clone(),
            model,
            baseline: false,
            task_scores: Some(product),
        };
        return Ok(SequencePlan {
            plan: SessionPlan { report, perception },
            factors: Vec::new(),
            not_task_suitable_factors: None,
            conflict: Some(conflict),
        });
    }
    let request = PlanRequest {
        model: Some(sequence),
        gripper: request.gripper,
        reach: request.reach,
        config: request.config.clone(),
    };
    let mut plan = session.plan(&request)?;
    let points = &plan.perception.extraction.surface.points;
    let contacts =
        |g: &crate::grasp::Grasp| -> Vec<_> { g.contacts.iter().map(|c| c.point).collect() };
    let factors = plan
        .report
        .output
        .grasps
        .iter()
        .map(|g| sequence.factors(points, &contacts(g)))
        .collect();
    let not_task_suitable_factors = plan
        .report
        .output
        .not_task_suitable
        .as_ref()
        .map(|g| sequence.factors(points, &contacts(g)));
    let conflict = if plan.report.output.grasps.is_empty() && sequence.models().len() > 1 {
        sequence.conflict(floor)
    } else {
        None
    };
    if let (Some(c), Some(refusal)) = (&conflict, plan.report.output.refusal.as_mut()) {
        refusal.message = format!("{}; {}", c.message(floor), refusal.message);
    }
    Ok(SequencePlan {
        plan,
        factors,
        not_task_suitable_factors,
        conflict,
    })
}
