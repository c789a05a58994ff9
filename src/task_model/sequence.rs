//! Task sequences: an ordered list of tasks done with one grasp (a tool used, then handed
//! over). Eq. 5 already reads `P3 = ∏_j T_j` over several constraints; here each task's model
//! is one constraint, so a surface point's score is the product of the tasks' `T`.
//!
//! The planner takes one score per surface point and evaluates it at the contacts (the
//! geometric mean over the fingers, see `grasp`). The geometric mean of a product is the
//! product of the geometric means, so feeding it `∏_j T_j` gives exactly
//! `P3 = ∏_j P3_j`, each `P3_j` being that task's factor at the contacts: no change to the
//! planner is needed, and [`TaskSequence::factors`] recovers each task's factor per grasp.
//!
//! Not in the paper (it names sequences as future work): the conflict test. When no grasp
//! meets every task, the caller is told which pair cannot be met together rather than given
//! a grasp that silently meets one. A pair (a, b) provably conflicts when no surface point
//! has `T_a · T_b` at the P3 floor: the geometric mean over the contacts never exceeds the
//! best single point, and adding tasks only lowers the product.
//!
//! The order is kept for reporting (and names the sequence in outcome keys); the product
//! itself does not depend on it.

use super::{ResolvedModel, TaskModelError};
use crate::geometry::Point3;
use crate::keypoints::Keypoints3d;
use std::sync::Mutex;

/// Separator of a sequence's tasks in its name (`tool_use>handover`).
pub const SEQUENCE_SEPARATOR: char = '>';

/// Most tasks one sequence may hold.
pub const MAX_SEQUENCE_LEN: usize = 8;

/// The tasks of one plan, in order, each with its resolved model.
#[derive(Debug)]
pub struct TaskSequence {
    models: Vec<ResolvedModel>,
    /// Each task's `T` per surface point from the last [`TaskSequence::score`], so a plan's
    /// factors and conflicts use the very scores the planner saw.
    last_scores: Mutex<Vec<Vec<f64>>>,
}

/// One task's factor of a grasp's P3.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskFactor {
    /// The task.
    pub task: String,
    /// `P3_j`: the geometric mean of the task's `T` at the contacts, in [0, 1].
    pub factor: f64,
}

/// Two tasks of a sequence that no grasp meets together.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskConflict {
    /// The first task of the pair, in the sequence's order.
    pub task_a: String,
    /// The second.
    pub task_b: String,
    /// The best `T_a · T_b` at any surface point.
    pub best_joint_t: f64,
    /// The best `T_a` and `T_b` alone at any surface point.
    pub best_t: [f64; 2],
    /// True when the pair provably cannot reach the floor (`best_joint_t` below it); false
    /// when it is only the least compatible pair of a sequence the planner refused.
    pub proven: bool,
}

impl TaskConflict {
    /// A sentence for people.
    pub fn message(&self, p3_floor: f64) -> String {
        let verdict = if self.proven {
            format!(
                "tasks {:?} and {:?} conflict: no surface point suits both (best T_{a}·T_{b} = {:.3}, below the floor {p3_floor:.2}, while each alone reaches {:.3} and {:.3})",
                self.task_a,
                self.task_b,
                self.best_joint_t,
                self.best_t[0],
                self.best_t[1],
                a = self.task_a,
                b = self.task_b,
            )
        } else {
            format!(
                "no grasp meets every task; the least compatible pair is {:?} and {:?} (best T_{a}·T_{b} = {:.3} at one point, each alone {:.3} and {:.3})",
                self.task_a,
                self.task_b,
                self.best_joint_t,
                self.best_t[0],
                self.best_t[1],
                a = self.task_a,
                b = self.task_b,
            )
        };
        format!("{verdict}; no grasp is returned that meets only some of them")
    }
}

impl TaskSequence {
    /// A sequence of resolved models, one per task in order. Refuses an empty list, a
    /// repeated task, models of different classes, or more than [`MAX_SEQUENCE_LEN`] tasks.
    pub fn new(models: Vec<ResolvedModel>) -> Result<Self, TaskModelError> {
        if models.is_empty() || models.len() > MAX_SEQUENCE_LEN {
            return Err(TaskModelError::Sequence(format!(
                "a task sequence holds 1 to {MAX_SEQUENCE_LEN} tasks, got {}",
                models.len()
            )));
        }
        for (i, m) in models.iter().enumerate() {
            if models[..i].iter().any(|o| o.task == m.task) {
                return Err(TaskModelError::Sequence(format!(
                    "task {:?} appears twice in the sequence",
                    m.task
                )));
            }
            if m.class != models[0].class {
                return Err(TaskModelError::Sequence(format!(
                    "a sequence is for one object: {:?} and {:?}",
                    models[0].class, m.class
                )));
            }
        }
        Ok(TaskSequence {
            models,
            last_scores: Mutex::new(Vec::new()),
        })
    }

    /// The tasks, in order.
    pub fn tasks(&self) -> Vec<String> {
        self.models.iter().map(|m| m.task.clone()).collect()
    }

    /// The resolved models, in the tasks' order.
    pub fn models(&self) -> &[ResolvedModel] {
        &self.models
    }

    /// The sequence's name: the tasks joined by [`SEQUENCE_SEPARATOR`].
    pub fn name(&self) -> String {
        self.tasks().join(&SEQUENCE_SEPARATOR.to_string())
    }

    /// `"<model>@<version>"` of every task's model, joined by `+`.
    pub fn model_id(&self) -> String {
        self.models
            .iter()
            .map(|m| m.model_id())
            .collect::<Vec<_>>()
            .join("+")
    }

    /// Keypoints any of the models needs, each once.
    pub fn required_keypoints(&self) -> Vec<String> {
        let mut names: Vec<String> = self
            .models
            .iter()
            .flat_map(|m| m.required_keypoints())
            .collect();
        names.sort();
        names.dedup();
        names
    }

    /// `∏_j T_j` per surface point (eq. 5 over the tasks); each task's own scores are kept
    /// for [`TaskSequence::factors`] and [`TaskSequence::conflict`].
    pub fn score(
        &self,
        surface_points: &[Point3],
        keypoints: &Keypoints3d,
    ) -> Result<Vec<f64>, TaskModelError> {
        let per_task = self
            .models
            .iter()
            .map(|m| m.score(surface_points, keypoints))
            .collect::<Result<Vec<_>, _>>()?;
        let product = (0..surface_points.len())
            .map(|i| per_task.iter().map(|s| s[i]).product())
            .collect();
        *self.lock() = per_task;
        Ok(product)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<Vec<f64>>> {
        self.last_scores
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Each task's factor of a grasp with these contacts, in the tasks' order: the
    /// geometric mean of the task's `T` at the surface point nearest each contact, as the
    /// planner looks it up. `surface_points` must be the surface of the last
    /// [`TaskSequence::score`]; empty before it.
    pub fn factors(&self, surface_points: &[Point3], contacts: &[Point3]) -> Vec<TaskFactor> {
        let nearest: Vec<usize> = contacts
            .iter()
            .filter_map(|c| {
                surface_points
                    .iter()
                    .enumerate()
                    .map(|(i, p)| (i, (p - c).norm_squared()))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(i, _)| i)
            })
            .collect();
        let scores = self.lock();
        self.models
            .iter()
            .zip(scores.iter())
            .map(|(m, s)| TaskFactor {
                task: m.task.clone(),
                factor: geometric_mean(nearest.iter().filter_map(|&i| s.get(i).copied())),
            })
            .collect()
    }

    /// The pair of tasks least able to be met together on the last scored surface: proven
    /// to conflict when its best joint `T` is below `p3_floor`. `None` for a single task or
    /// before the first [`TaskSequence::score`].
    pub fn conflict(&self, p3_floor: f64) -> Option<TaskConflict> {
        let scores = self.lock();
        let best = |s: &[f64]| s.iter().copied().fold(0.0, f64::max);
        let mut worst: Option<TaskConflict> = None;
        for a in 0..scores.len() {
            for b in a + 1..scores.len() {
                let joint = scores[a]
                    .iter()
                    .zip(&scores[b])
                    .map(|(ta, tb)| ta * tb)
                    .fold(0.0, f64::max);
                if worst.as_ref().is_none_or(|w| joint < w.best_joint_t) {
                    worst = Some(TaskConflict {
                        task_a: self.models[a].task.clone(),
                        task_b: self.models[b].task.clone(),
                        best_joint_t: joint,
                        best_t: [best(&scores[a]), best(&scores[b])],
                        proven: joint < p3_floor,
                    });
                }
            }
        }
        worst
    }
}

fn geometric_mean(values: impl Iterator<Item = f64>) -> f64 {
    let (mut log_sum, mut n) = (0.0, 0usize);
    for v in values {
        if !(v.is_finite() && v > 0.0) {
            return 0.0;
        }
        log_sum += v.min(1.0).ln();
        n += 1;
    }
    if n == 0 {
        0.0
    } else {
        (log_sum / n as f64).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometric_mean_of_products_is_product_of_geometric_means() {
        let a = [0.9, 0.4];
        let b = [0.5, 0.8];
        let joint = geometric_mean(a.iter().zip(&b).map(|(x, y)| x * y));
        let split = geometric_mean(a.into_iter()) * geometric_mean(b.into_iter());
        assert!((joint - split).abs() < 1e-12, "{joint} vs {split}");
        assert_eq!(geometric_mean([0.5, 0.0].into_iter()), 0.0);
        assert_eq!(geometric_mean(std::iter::empty()), 0.0);
    }
}
