//! The calibrator the service asks for every returned grasp's probability: the shipped prior
//! plus the real reported outcomes, for the three kinds of grasp a plan returns.
//!
//! - A **task grasp** of one task: the (class, task) success calibration of eq. 2's total →
//!   held and task met. Real reports of the model version that planned are added to the
//!   prior sample for sample, so reports outweigh the prior as they accumulate. A key with no
//!   sample of its own falls back to every key's samples pooled, and says so (`*`).
//! - A grasp **offered as not task-suitable** (a P3 refusal): the class's hold calibration of
//!   the stability score → held. Its event is `held` (suits: no), never `held_and_task_met`,
//!   so the client can tell the two apart. Holding depends on the hand and the object, not on
//!   the task model, so every real report of the class counts, whatever its task or version.
//! - A grasp of a **task sequence** (not simulated by the evaluation): the product of each
//!   task's calibrated probability at the score the grasp would have had for that task alone
//!   (the same P1, P2, P4, and that task's factor as P3), under the assumption that the tasks
//!   succeed independently. All tasks share the one hold, so the product counts it once per
//!   task and errs low (a robot is better served by a pessimistic figure than an optimistic
//!   one). Once the sequence itself has [`SEQUENCE_OWN_MIN`] real reports for the planning
//!   version, its own isotonic fit of those reports replaces the product: with fewer, a fit
//!   of a handful of outcomes is noisier than the product of well-sampled tasks.

use super::calibration::{CalibrationFile, CalibrationSample, HoldSample, IsotonicFit};
use std::collections::BTreeMap;

/// Real reports of a sequence from which its own calibration replaces the product.
pub const SEQUENCE_OWN_MIN: usize = 30;

/// The event a probability is of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SuccessEvent {
    /// The grasp holds and the task (every task of a sequence) is met.
    HeldAndTaskMet,
    /// The grasp holds; it is known not to suit the task (a grasp offered apart).
    Held,
}

impl SuccessEvent {
    /// The key on the wire.
    pub fn key(&self) -> &'static str {
        match self {
            SuccessEvent::HeldAndTaskMet => "held_and_task_met",
            SuccessEvent::Held => "held",
        }
    }
}

/// A grasp's calibrated probability and where it comes from.
#[derive(Debug, Clone, PartialEq)]
pub struct SuccessEstimate {
    /// In [0, 1].
    pub probability: f64,
    /// What it is the probability of.
    pub event: SuccessEvent,
    /// The key whose samples were used: `class/task`, `class/a>b` for a sequence, `class`
    /// for the hold calibration, `*` for every key pooled.
    pub key: String,
    /// `isotonic`; `product_of_tasks` for a sequence (see `parts`); `none` when there is no
    /// sample at all (then the probability is 0.5, the uninformed guess, and the provenance
    /// says that nothing stands behind it).
    pub method: &'static str,
    /// The score the calibration mapped: eq. 2's total, or the stability score for `held`.
    pub score: f64,
    /// Simulated samples behind it (summed over the parts of a product).
    pub sim_samples: u64,
    /// Real reported samples behind it (summed over the parts of a product).
    pub reported_samples: u64,
    /// The model version whose reports were used (the first task's for a sequence; 0 for
    /// the hold calibration, which takes every version's).
    pub model_version: u64,
    /// For `product_of_tasks`: each task's estimate, in the sequence's order.
    pub parts: Vec<SuccessEstimate>,
}

/// One task of a sequence as its calibration sees the grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct SequencePart {
    /// `class/task`.
    pub key: String,
    /// Version of that task's model.
    pub model_version: u64,
    /// The grasp's score for that task alone ([`task_alone_score`]).
    pub score: f64,
}

/// The total a grasp would have scored for one task of a sequence: the sequence's total with
/// its P3 (the product of the factors) replaced by that task's factor. `w3_effective` is the
/// weight P3 has in the total, `(1 − w4)·w3`.
pub fn task_alone_score(total: f64, p3: f64, factor: f64, w3_effective: f64) -> f64 {
    (total + w3_effective * (factor - p3)).clamp(0.0, 1.0)
}

/// `class/task`, the key of a success calibration (`class/a>b` for a sequence).
pub fn calibration_key(class: &str, task: &str) -> String {
    format!("{class}/{task}")
}

/// What the calibration needs of one returned grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspScore {
    /// Eq. 2's total.
    pub total: f64,
    /// Its P3 (for a sequence, the product of `factors`).
    pub p3: f64,
    /// For a sequence: each task's factor, in the sequence's order; empty otherwise.
    pub factors: Vec<f64>,
}

/// What the calibration needs of a plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanCalibration<'a> {
    /// The object's class.
    pub class: &'a str,
    /// The tasks planned for, in order (one for a single task).
    pub tasks: &'a [String],
    /// The version of the model that planned (a sequence's: its first task's).
    pub model_version: u64,
    /// For a sequence: each task's model version, in order.
    pub task_versions: &'a [u64],
    /// The weight of P3 in the total, `(1 − w4)·w3`.
    pub w3_effective: f64,
}

/// The prior and the real reports, per key.
#[derive(Debug, Clone, Default)]
pub struct Calibrator {
    prior: BTreeMap<String, Vec<CalibrationSample>>,
    reported: BTreeMap<(String, u64), Vec<CalibrationSample>>,
    hold_prior: BTreeMap<String, Vec<CalibrationSample>>,
    hold_reported: BTreeMap<String, Vec<CalibrationSample>>,
}

impl Calibrator {
    /// A calibrator on the shipped prior (or none).
    pub fn new(prior: Option<CalibrationFile>) -> Self {
        let (prior, hold) = prior.map_or_else(Default::default, |f| (f.samples, f.hold_samples));
        Calibrator {
            prior,
            reported: BTreeMap::new(),
            hold_prior: hold
                .into_iter()
                .map(|(k, v)| (k, v.iter().map(HoldSample::as_calibration).collect()))
                .collect(),
            hold_reported: BTreeMap::new(),
        }
    }

    /// Adds a real outcome of `key` (`class/task`) planned by `model_version`.
    pub fn report(&mut self, key: &str, model_version: u64, sample: CalibrationSample) {
        self.reported
            .entry((key.to_string(), model_version))
            .or_default()
            .push(sample);
    }

    /// Adds a real outcome's hold verdict to `class`'s hold calibration.
    pub fn report_hold(&mut self, class: &str, sample: HoldSample) {
        if sample.stability.is_finite() {
            self.hold_reported
                .entry(class.to_string())
                .or_default()
                .push(sample.as_calibration());
        }
    }

    /// Simulated success samples per key.
    pub fn prior(&self) -> &BTreeMap<String, Vec<CalibrationSample>> {
        &self.prior
    }

    /// Real reported success samples per (key, model version).
    pub fn reported(&self) -> &BTreeMap<(String, u64), Vec<CalibrationSample>> {
        &self.reported
    }

    /// Simulated hold samples per class (`score` is the stability, `success` held).
    pub fn hold_prior(&self) -> &BTreeMap<String, Vec<CalibrationSample>> {
        &self.hold_prior
    }

    /// Real reported hold samples per class.
    pub fn hold_reported(&self) -> &BTreeMap<String, Vec<CalibrationSample>> {
        &self.hold_reported
    }

    /// The samples a success fit for `key` at `model_version` rests on: the prior's, then the
    /// reports'.
    pub fn samples(&self, key: &str, model_version: u64) -> Vec<CalibrationSample> {
        let mut samples = self.prior.get(key).cloned().unwrap_or_default();
        if let Some(r) = self.reported.get(&(key.to_string(), model_version)) {
            samples.extend_from_slice(r);
        }
        samples
    }

    /// The samples `class`'s hold fit rests on: the prior's, then the reports'.
    pub fn hold_samples(&self, class: &str) -> Vec<CalibrationSample> {
        let mut samples = self.hold_prior.get(class).cloned().unwrap_or_default();
        if let Some(r) = self.hold_reported.get(class) {
            samples.extend_from_slice(r);
        }
        samples
    }

    /// The probability that a task grasp scoring `score` for `key` (`class/task`) holds and
    /// meets the task.
    pub fn estimate(&self, key: &str, model_version: u64, score: f64) -> SuccessEstimate {
        let reported = self
            .reported
            .get(&(key.to_string(), model_version))
            .map_or(&[][..], |v| v.as_slice());
        let (used_key, prior): (String, Vec<CalibrationSample>) = match self.prior.get(key) {
            Some(p) => (key.to_string(), p.clone()),
            None if !reported.is_empty() => (key.to_string(), Vec::new()),
            None => (
                "*".to_string(),
                self.prior.values().flatten().copied().collect(),
            ),
        };
        fitted(
            used_key,
            SuccessEvent::HeldAndTaskMet,
            &prior,
            reported,
            model_version,
            score,
        )
    }

    /// The probability of each returned grasp of `plan`: a task grasp's success calibration,
    /// or for a sequence the product of its tasks', each at the total the grasp would have had
    /// for that task alone (see the module's header).
    pub fn estimate_grasps(
        &self,
        plan: &PlanCalibration<'_>,
        grasps: &[GraspScore],
    ) -> Vec<SuccessEstimate> {
        let key = calibration_key(plan.class, &plan.tasks.join(">"));
        grasps
            .iter()
            .map(|g| {
                if plan.tasks.len() < 2 {
                    return self.estimate(&key, plan.model_version, g.total);
                }
                let parts: Vec<SequencePart> = plan
                    .tasks
                    .iter()
                    .enumerate()
                    .map(|(j, task)| SequencePart {
                        key: calibration_key(plan.class, task),
                        model_version: plan
                            .task_versions
                            .get(j)
                            .copied()
                            .unwrap_or(plan.model_version),
                        // Without a factor (never for a planned sequence), the total itself.
                        score: task_alone_score(
                            g.total,
                            g.p3,
                            g.factors.get(j).copied().unwrap_or(g.p3),
                            plan.w3_effective,
                        ),
                    })
                    .collect();
                self.estimate_sequence(&key, plan.model_version, g.total, &parts)
            })
            .collect()
    }

    /// The probability that a grasp of `class` with this stability score holds: what a grasp
    /// offered as not task-suitable carries. A class without a sample of its own takes every
    /// class's, and says so (`*`).
    pub fn estimate_hold(&self, class: &str, stability: f64) -> SuccessEstimate {
        let reported = self.hold_reported.get(class).map_or(&[][..], Vec::as_slice);
        let (key, prior, reported): (String, Vec<CalibrationSample>, Vec<CalibrationSample>) =
            match self.hold_prior.get(class) {
                Some(p) => (class.to_string(), p.clone(), reported.to_vec()),
                None if !reported.is_empty() => (class.to_string(), Vec::new(), reported.to_vec()),
                None => (
                    "*".to_string(),
                    self.hold_prior.values().flatten().copied().collect(),
                    self.hold_reported.values().flatten().copied().collect(),
                ),
            };
        fitted(key, SuccessEvent::Held, &prior, &reported, 0, stability)
    }

    /// The probability that a grasp of a sequence (`key` = `class/a>b`, planned by
    /// `model_version`, the first task's) scoring `score` holds and meets every task, from
    /// its `parts` (one per task, in order): see the module's header.
    pub fn estimate_sequence(
        &self,
        key: &str,
        model_version: u64,
        score: f64,
        parts: &[SequencePart],
    ) -> SuccessEstimate {
        let own = self
            .reported
            .get(&(key.to_string(), model_version))
            .map_or(&[][..], |v| v.as_slice());
        if own.len() >= SEQUENCE_OWN_MIN {
            return fitted(
                key.to_string(),
                SuccessEvent::HeldAndTaskMet,
                &[],
                own,
                model_version,
                score,
            );
        }
        let parts: Vec<SuccessEstimate> = parts
            .iter()
            .map(|p| self.estimate(&p.key, p.model_version, p.score))
            .collect();
        SuccessEstimate {
            probability: parts
                .iter()
                .map(|p| p.probability)
                .product::<f64>()
                .clamp(0.0, 1.0),
            event: SuccessEvent::HeldAndTaskMet,
            key: key.to_string(),
            method: "product_of_tasks",
            score,
            sim_samples: parts.iter().map(|p| p.sim_samples).sum(),
            reported_samples: parts.iter().map(|p| p.reported_samples).sum(),
            model_version,
            parts,
        }
    }
}

fn fitted(
    key: String,
    event: SuccessEvent,
    prior: &[CalibrationSample],
    reported: &[CalibrationSample],
    model_version: u64,
    score: f64,
) -> SuccessEstimate {
    let mut samples = prior.to_vec();
    samples.extend_from_slice(reported);
    let (probability, method, sim, rep) = match IsotonicFit::fit(&samples) {
        Some(fit) => (
            fit.predict(score),
            "isotonic",
            prior.len() as u64,
            reported.len() as u64,
        ),
        None => (0.5, "none", 0, 0),
    };
    SuccessEstimate {
        probability,
        event,
        key,
        method,
        score,
        sim_samples: sim,
        reported_samples: rep,
        model_version,
        parts: Vec::new(),
    }
}

#[cfg(test)]
mod tests;
