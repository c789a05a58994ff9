//! `keygrasp plan`'s probabilities: the service's calibrator on the prior shipped in the
//! models directory (`calibration.json`). The CLI sees no reported outcomes, so every
//! provenance says `reported_samples: 0`; a server with the same models and reports gives
//! the same figure plus what its reports add.

use anyhow::Context;
use keygrasp::grasp::PlannerConfig;
use keygrasp::outcomes::{
    stability_score, CalibrationFile, Calibrator, GraspScore, PlanCalibration, SuccessEstimate,
    CALIBRATION_FILE,
};
use keygrasp::pipeline::plan::PlanReport;
use keygrasp::task_model::TaskFactor;
use std::path::Path;

/// Each returned grasp's probability and the grasp offered apart's hold probability.
pub struct PlanProbabilities {
    /// Per returned grasp, in rank order.
    pub grasps: Vec<SuccessEstimate>,
    /// The grasp offered as not task-suitable: the probability that it holds.
    pub not_task_suitable: Option<SuccessEstimate>,
}

/// What the plan's grasps are calibrated with.
pub struct PlanContext<'a> {
    /// The models directory (its `calibration.json`).
    pub models: &'a Path,
    /// The object's class.
    pub class: &'a str,
    /// The tasks, in order.
    pub tasks: &'a [String],
    /// For a sequence: each task's model version.
    pub task_versions: &'a [u64],
    /// For a sequence: each grasp's per-task factors.
    pub factors: &'a [Vec<TaskFactor>],
    /// The planner's settings (P3's weight in the total).
    pub config: &'a PlannerConfig,
}

/// The probabilities of `report`'s grasps.
pub fn probabilities(
    ctx: &PlanContext<'_>,
    report: &PlanReport,
) -> anyhow::Result<PlanProbabilities> {
    let path = ctx.models.join(CALIBRATION_FILE);
    let prior = CalibrationFile::load(&path)
        .with_context(|| format!("reading the calibration prior {}", path.display()))?;
    let calibrator = Calibrator::new(prior);
    let model_version = match (&report.model, report.baseline) {
        (Some(m), false) => m.version,
        _ => 0,
    };
    let grasps: Vec<GraspScore> = report
        .output
        .grasps
        .iter()
        .enumerate()
        .map(|(i, g)| GraspScore {
            total: g.score.total,
            p3: g.score.p3,
            factors: ctx
                .factors
                .get(i)
                .map_or_else(Vec::new, |f| f.iter().map(|f| f.factor).collect()),
        })
        .collect();
    let plan = PlanCalibration {
        class: ctx.class,
        tasks: ctx.tasks,
        model_version,
        task_versions: ctx.task_versions,
        w3_effective: (1.0 - ctx.config.p4_weight) * ctx.config.weights[2],
    };
    Ok(PlanProbabilities {
        grasps: calibrator.estimate_grasps(&plan, &grasps),
        not_task_suitable: report
            .output
            .not_task_suitable
            .as_ref()
            .map(|g| calibrator.estimate_hold(ctx.class, stability_score(&g.score))),
    })
}

/// One probability's JSON: `success_probability` and its `calibration` provenance.
pub fn provenance_json(e: &SuccessEstimate) -> serde_json::Value {
    serde_json::json!({
        "key": e.key,
        "probability": e.probability,
        "method": e.method,
        "outcome": e.event.key(),
        "calibrated_score": e.score,
        "sim_samples": e.sim_samples,
        "reported_samples": e.reported_samples,
        "model_version": e.model_version,
        "parts": e.parts.iter().map(provenance_json).collect::<Vec<_>>(),
    })
}

/// Adds `success_probability` and `calibration` to every grasp object of the plan's JSON
/// (and to `not_task_suitable`, whose probability is of holding only).
pub fn add_to_json(value: &mut serde_json::Value, p: &PlanProbabilities) {
    let put = |grasp: &mut serde_json::Value, e: &SuccessEstimate| {
        if let Some(object) = grasp.as_object_mut() {
            object.insert("success_probability".into(), e.probability.into());
            object.insert("calibration".into(), provenance_json(e));
        }
    };
    if let Some(list) = value.get_mut("grasps").and_then(|g| g.as_array_mut()) {
        for (grasp, e) in list.iter_mut().zip(&p.grasps) {
            put(grasp, e);
        }
    }
    if let (Some(grasp), Some(e)) = (value.get_mut("not_task_suitable"), &p.not_task_suitable) {
        put(grasp, e);
    }
}

/// One line for people.
pub fn line(e: &SuccessEstimate) -> String {
    let parts: Vec<String> = e
        .parts
        .iter()
        .map(|p| format!("{} {:.3}", p.key, p.probability))
        .collect();
    format!(
        "P({}) {:.3} from {} ({}, {} simulated, prior only){}",
        e.event.key(),
        e.probability,
        e.key,
        e.method,
        e.sim_samples,
        if parts.is_empty() {
            String::new()
        } else {
            format!(" = {}", parts.join(" × "))
        }
    )
}
