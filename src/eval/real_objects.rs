//! The evaluation on real scanned objects (the YCB scans of `sim::ycb`): the protocol of
//! [`super::protocol`] (four noisy views, one perception, every model planned on the same
//! scene, the best grasp judged on the true mesh) run on real shapes at random yaws, with
//! the baseline and both task models of each object's class.
//!
//! Departures from the paper, beyond those of the protocol: the paper's objects were other
//! real ones, grasped by a real Panda; here the scans are rendered and judged in simulation,
//! with the real (YCB) masses split over their materials.

use super::protocol::{tool_task, Bench, ModelKind, Trial};
use super::report::aggregate;
use super::EvalError;
use crate::sim::ycb::YcbObject;
use crate::sim::SceneSpec;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write;

/// The objects of the real-object evaluation, in table order.
pub const REAL_OBJECTS: [&str; 7] = [
    "025_mug",
    "048_hammer",
    "043_phillips_screwdriver",
    "044_flat_screwdriver",
    "032_knife",
    "031_spoon",
    "033_spatula",
];

/// The scene of trial `index` of a scanned object: a yaw uniform on the circle and a noise
/// seed, both drawn from the object's id, the index and `seed`.
pub fn real_object_spec(object: &YcbObject, index: usize, seed: u64) -> SceneSpec {
    let salt = object.id.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ salt ^ ((index as u64) << 32));
    SceneSpec {
        class: object.object.class.clone(),
        instance: object.object.instance,
        seed: rng.random(),
        yaw_rad: rng.random_range(0.0..std::f64::consts::TAU),
        scale: 1.0,
    }
}

/// The models run on a class: the baseline, then handover and the other task.
pub fn models_for(class: &str) -> (Vec<ModelKind>, Vec<&'static str>) {
    let tool = tool_task(class);
    (
        vec![
            ModelKind::Baseline,
            ModelKind::Task("handover".into()),
            ModelKind::Task(tool.into()),
        ],
        vec!["handover", tool],
    )
}

/// Runs trial `index` on a scanned object.
pub fn run_real_trial(
    bench: &Bench<'_>,
    object: &YcbObject,
    index: usize,
    seed: u64,
) -> Result<Trial, EvalError> {
    let spec = real_object_spec(object, index, seed);
    let (models, tasks) = models_for(&object.object.class);
    bench.run_trial_on(&object.object, &spec, &models, &tasks)
}

/// One row of the real-object table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealRow {
    /// YCB id.
    pub object: String,
    /// Class whose models planned.
    pub class: String,
    /// Model label (`baseline`, `handover`, ...).
    pub model: String,
    /// Trials run.
    pub trials: usize,
    /// Trials in which the planner returned a grasp.
    pub grasp_returned: usize,
    /// Trials whose grasp held.
    pub stable: usize,
    /// Stable grasps suiting each task (handover and the tool task).
    pub suits: BTreeMap<String, usize>,
    /// Trials without a grasp, by reason.
    pub no_grasp: BTreeMap<String, usize>,
    /// Judge outcomes of the grasps that did not hold.
    pub failures: BTreeMap<String, usize>,
}

impl RealRow {
    /// Share of trials that held, %.
    pub fn stable_pct(&self) -> f64 {
        pct(self.stable, self.trials)
    }

    /// Share of the stable grasps that suit `task`, %.
    pub fn suit_pct(&self, task: &str) -> f64 {
        pct(self.suits.get(task).copied().unwrap_or(0), self.stable)
    }
}

fn pct(n: usize, d: usize) -> f64 {
    if d == 0 {
        0.0
    } else {
        100.0 * n as f64 / d as f64
    }
}

/// A planner's "why nothing" message shortened to its kind: the named reason before any
/// detail, so trials with the same cause count together.
fn reason_key(message: &str) -> String {
    if let Some(rest) = message.strip_prefix("no grasp (dropped: ") {
        // The drop counts are a map; the largest count names the reason.
        let best = rest
            .trim_end_matches(')')
            .trim_matches(|c| c == '{' || c == '}')
            .split(',')
            .filter_map(|kv| {
                let (k, v) = kv.split_once(':')?;
                Some((
                    k.trim().trim_matches('"').to_string(),
                    v.trim().parse::<usize>().ok()?,
                ))
            })
            .max_by_key(|(_, v)| *v);
        return match best {
            Some((k, _)) => format!("no_grasp, mostly {k}"),
            None => "no_grasp".into(),
        };
    }
    message
        .split([':', '('])
        .next()
        .unwrap_or(message)
        .trim()
        .to_string()
}

/// One row per model from an object's trials.
pub fn rows(object: &str, class: &str, trials: &[Trial]) -> Vec<RealRow> {
    let stats = aggregate(trials);
    let mut rows = Vec::new();
    for (model, s) in stats {
        let mut no_grasp = BTreeMap::new();
        for t in trials {
            for m in t.models.iter().filter(|m| m.model == model) {
                if m.verdict.is_none() {
                    let why = m.planning_failure.as_deref().unwrap_or("no grasp");
                    *no_grasp.entry(reason_key(why)).or_insert(0) += 1;
                }
            }
        }
        let mut failures = s.failures.clone();
        failures.remove("no_grasp");
        rows.push(RealRow {
            object: object.to_string(),
            class: class.to_string(),
            model,
            trials: s.trials,
            grasp_returned: s.trials - s.no_grasp,
            stable: s.stable,
            suits: s.suits.clone(),
            no_grasp,
            failures,
        });
    }
    // baseline first, then the task models
    rows.sort_by_key(|r| (r.model != "baseline", r.model.clone()));
    rows
}

/// The table as markdown: per (object, model) the trials, grasps returned, stable %,
/// each task's share of stable grasps, and why grasps were missing or failed.
pub fn markdown(rows: &[RealRow], seconds: f64) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| object | class | model | trials | grasp returned | stable % | handover % of stable | tool task % of stable | no grasp (why) | failed (judge) |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let tool = tool_task(&r.class);
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {:.0} | {:.0} | {:.0} ({tool}) | {} | {} |",
            r.object,
            r.class,
            r.model,
            r.trials,
            r.grasp_returned,
            r.stable_pct(),
            r.suit_pct("handover"),
            r.suit_pct(tool),
            counts(&r.no_grasp),
            counts(&r.failures),
        );
    }
    let _ = writeln!(out, "\n{:.0} s.", seconds);
    out
}

fn counts(map: &BTreeMap<String, usize>) -> String {
    if map.is_empty() {
        return "—".into();
    }
    map.iter()
        .map(|(k, v)| format!("{k}: {v}"))
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reasons_are_grouped_by_their_kind() {
        assert_eq!(
            reason_key(r#"no grasp (dropped: {"friction_cone": 74, "no_contact": 12})"#),
            "no_grasp, mostly friction_cone"
        );
        assert_eq!(
            reason_key("missing keypoints: [\"tip\"]"),
            "missing keypoints"
        );
    }
}
