//! What a plan cost and what it dropped, as types: the stage timings of one plan and the
//! candidates the planner dropped, keyed by [`DropReason`].
//!
//! The planner reports its own stages as a string map (`grasp::PlanOutput::timings_ms`,
//! whose "total" already covers its other stages); [`StageTimings`] reads it once, so the
//! whole plan's time is a sum over disjoint stages and never counts one twice.

use crate::grasp::{DropReason, PlanOutput};
use std::collections::BTreeMap;

/// Candidates dropped by the planner, per reason.
pub type DropCounts = BTreeMap<DropReason, usize>;

/// The planner's drop counts as [`DropCounts`]; a key this crate does not know (a newer
/// planner) is an error in the planner, not a count to lose silently, so it panics in
/// debug builds and is skipped in release.
pub fn drop_counts(output: &PlanOutput) -> DropCounts {
    let mut counts = DropCounts::new();
    for (key, &n) in &output.dropped {
        match DropReason::from_key(key) {
            Some(reason) => *counts.entry(reason).or_default() += n,
            None => debug_assert!(
                false,
                "the planner dropped candidates for unknown reason {key:?}"
            ),
        }
    }
    counts
}

/// Wall time of each stage of one plan, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageTimings {
    /// Surface extraction and keypoint triangulation (0 when a cached perception was used).
    pub perceive_ms: f64,
    /// True when the perception (and its planning scene) came from the session's cache.
    pub perception_reused: bool,
    /// Indexing the surface and mesh for the planner (0 when reused).
    pub scene_ms: f64,
    /// Scoring T_i on every surface point with the task model.
    pub task_scoring_ms: f64,
    /// Drawing the candidate points.
    pub sampling_ms: f64,
    /// Closing, checking and scoring every candidate.
    pub candidates_ms: f64,
    /// Local optimisation of the best candidate.
    pub optimisation_ms: f64,
    /// The planner's whole call (covers sampling, candidates and optimisation).
    pub planner_ms: f64,
}

impl StageTimings {
    /// The planner's stages read from its output; perception and scoring stay 0.
    pub fn from_planner(output: &PlanOutput) -> Self {
        let stage = |key: &str| output.timings_ms.get(key).copied().unwrap_or(0.0);
        StageTimings {
            sampling_ms: stage("sampling"),
            candidates_ms: stage("candidates"),
            optimisation_ms: stage("optimisation"),
            planner_ms: stage("total"),
            ..StageTimings::default()
        }
    }

    /// The whole plan: perception, scene indexing, scoring and the planner, each once.
    pub fn total_ms(&self) -> f64 {
        self.perceive_ms + self.scene_ms + self.task_scoring_ms + self.planner_ms
    }

    /// `(stage, ms)` pairs for the wire and the metrics. The perception stage is named
    /// `perceive_reused` when it came from the cache; `total` is [`StageTimings::total_ms`].
    pub fn stages(&self) -> [(&'static str, f64); 8] {
        let perceive = if self.perception_reused {
            "perceive_reused"
        } else {
            "perceive"
        };
        [
            (perceive, self.perceive_ms),
            ("scene", self.scene_ms),
            ("task_scoring", self.task_scoring_ms),
            ("sampling", self.sampling_ms),
            ("candidates", self.candidates_ms),
            ("optimisation", self.optimisation_ms),
            ("planner", self.planner_ms),
            ("total", self.total_ms()),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_total_counts_each_stage_once() {
        let mut output = PlanOutput::default();
        for (k, v) in [
            ("sampling", 1.0),
            ("candidates", 6.0),
            ("optimisation", 2.0),
            ("total", 9.5),
        ] {
            output.timings_ms.insert(k.to_string(), v);
        }
        let mut t = StageTimings::from_planner(&output);
        t.perceive_ms = 20.0;
        t.scene_ms = 4.0;
        t.task_scoring_ms = 0.5;
        assert_eq!(t.total_ms(), 34.0);
        let stages = t.stages();
        assert_eq!(stages[7], ("total", 34.0));
        // Summing every stage but "total" and the planner's own parts overcounts nothing.
        let disjoint: f64 = stages
            .iter()
            .filter(|(k, _)| ["perceive", "scene", "task_scoring", "planner"].contains(k))
            .map(|(_, v)| v)
            .sum();
        assert_eq!(disjoint, t.total_ms());
    }

    #[test]
    fn drop_counts_are_keyed_by_reason() {
        let mut output = PlanOutput::default();
        output.dropped.insert("too_wide".into(), 3);
        output.dropped.insert("unreachable".into(), 2);
        let counts = drop_counts(&output);
        assert_eq!(counts[&DropReason::TooWide], 3);
        assert_eq!(counts[&DropReason::Unreachable], 2);
        assert_eq!(counts.len(), 2);
        for reason in DropReason::ALL {
            assert_eq!(DropReason::from_key(reason.key()), Some(reason));
        }
    }
}
