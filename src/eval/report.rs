//! Table I / Fig. 5 / H3 figures from trials, with the paper's numbers beside ours, and the
//! "where we fall short" list computed from the numbers against issue 5's targets.

pub use super::agreement::{judge_agreement, JudgeAgreement};
use super::protocol::{tool_task, Trial};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write;

/// The paper's Table I: (class, [baseline stab, ho, tu, handover stab, ho, tu, tool stab, ho, tu]) in %.
pub const PAPER_TABLE_I: [(&str, [f64; 9]); 5] = [
    (
        "brush",
        [56.7, 52.9, 35.3, 83.3, 100.0, 0.0, 90.0, 0.0, 100.0],
    ),
    ("cup", [80.0, 83.3, 12.5, 80.0, 95.8, 4.2, 76.7, 0.0, 82.6]),
    (
        "dustpan",
        [86.7, 100.0, 0.0, 96.7, 100.0, 0.0, 96.7, 0.0, 100.0],
    ),
    (
        "screwdriver",
        [83.3, 12.0, 72.0, 80.0, 91.7, 0.0, 83.3, 0.0, 96.0],
    ),
    (
        "spoon",
        [70.0, 52.4, 47.6, 90.0, 88.9, 11.1, 90.0, 0.0, 100.0],
    ),
];

/// Stability and task shares of one model over some trials.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ModelStats {
    /// Trials run.
    pub trials: usize,
    /// Trials whose grasp held.
    pub stable: usize,
    /// Trials where the planner returned nothing.
    pub no_grasp: usize,
    /// Trials whose grasp the quasi-static judge says holds (equal to `stable` when the
    /// physics engine did not run).
    pub quasi_static_stable: usize,
    /// Trials whose grasp the physics engine judged.
    pub engine_judged: usize,
    /// Stable grasps suiting each task.
    pub suits: BTreeMap<String, usize>,
    /// Failures by judge outcome (and `no_grasp`).
    pub failures: BTreeMap<String, usize>,
}

impl ModelStats {
    /// Share of trials that held, %.
    pub fn stability_pct(&self) -> f64 {
        pct(self.stable, self.trials)
    }
    /// Share of stable grasps suiting `task`, %.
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

/// Per-model statistics over trials (model label → stats).
pub fn aggregate<'a>(trials: impl IntoIterator<Item = &'a Trial>) -> BTreeMap<String, ModelStats> {
    let mut out: BTreeMap<String, ModelStats> = BTreeMap::new();
    for t in trials {
        for m in &t.models {
            let s = out.entry(m.model.clone()).or_default();
            s.trials += 1;
            s.quasi_static_stable += usize::from(m.verdict.as_ref().is_some_and(|v| v.holds()));
            s.engine_judged += usize::from(m.physics.is_some());
            if m.stable {
                s.stable += 1;
                for (task, ok) in &m.suits {
                    *s.suits.entry(task.clone()).or_default() += usize::from(*ok);
                }
            } else {
                let key = match (&m.physics, &m.verdict) {
                    (Some(p), _) => p.outcome.key().to_string(),
                    (None, None) => {
                        s.no_grasp += 1;
                        "no_grasp".to_string()
                    }
                    (None, Some(v)) => v.outcome.key().to_string(),
                };
                *s.failures.entry(key).or_default() += 1;
            }
        }
    }
    out
}

/// The whole evaluation's results.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Trials per class and model asked for.
    pub trials_per_model: usize,
    /// Seed.
    pub seed: u64,
    /// Wall time of the run, seconds.
    pub seconds: f64,
    /// Table I: class → model → stats.
    pub table: BTreeMap<String, BTreeMap<String, ModelStats>>,
    /// Fig. 5: model → stats (hammer).
    pub hammer: BTreeMap<String, ModelStats>,
    /// H3: (class/task, "scale"|"yaw_deg", value) → stats of the task model.
    pub sweep: Vec<SweepRow>,
    /// The two judges compared grasp by grasp over Table I and Fig. 5, when the engine ran.
    pub judges: Option<JudgeAgreement>,
    /// Every trial, for inspection.
    pub trials: Vec<Trial>,
}

/// One point of the H3 sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepRow {
    /// Class.
    pub class: String,
    /// Task model.
    pub task: String,
    /// `scale` or `yaw_deg`.
    pub variable: String,
    /// Its value.
    pub value: f64,
    /// The task model's stats there.
    pub stats: ModelStats,
}

fn cell(ours: f64, paper: f64) -> String {
    format!("{ours:.1} ({paper:.1})")
}

impl Report {
    /// The markdown report: Table I with the paper's numbers in brackets, Fig. 5, H3, and
    /// the shortfalls against issue 5's targets.
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        let _ = writeln!(
            md,
            "# keygrasp evaluation (simulated Table I, Fig. 5, H3)\n"
        );
        let _ = writeln!(
            md,
            "{} trials per class and model (instances 1–3, random yaw, four noisy 640×360 views), seed {}, {:.0} s. Cells: ours (paper), %. Handover / tool-use columns are shares of the *stable* grasps; a trial with no grasp counts as unstable.\n",
            self.trials_per_model, self.seed, self.seconds
        );
        if self
            .trials
            .iter()
            .flat_map(|t| &t.models)
            .any(|m| m.physics.is_some())
        {
            let _ = writeln!(
                md,
                "Stability is the physics engine's verdict (rapier3d: close at the gripper's force, lift 10 cm, hold 10 s); the quasi-static judge's is compared with it below.\n"
            );
        }
        let _ = writeln!(md, "## Table I\n");
        let _ = writeln!(md, "| Class | Base stab | Base HO | Base TU | HO stab | HO HO | HO TU | TU stab | TU HO | TU TU |");
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
        for (class, paper) in PAPER_TABLE_I {
            let Some(models) = self.table.get(class) else {
                continue;
            };
            let tool = tool_task(class);
            let mut row = format!("| {class} ");
            for (k, model) in ["baseline", "handover", tool].iter().enumerate() {
                let s = models.get(*model).cloned().unwrap_or_default();
                let _ = write!(
                    row,
                    "| {} | {} | {} ",
                    cell(s.stability_pct(), paper[3 * k]),
                    cell(s.suit_pct("handover"), paper[3 * k + 1]),
                    cell(s.suit_pct(tool), paper[3 * k + 2])
                );
            }
            let _ = writeln!(md, "{row}|");
        }
        let _ = writeln!(
            md,
            "\nBaseline + P4 (the paper's baseline with our mass-aware P4, not in the paper), %:\n"
        );
        let _ = writeln!(md, "| Class | Base+P4 stab | Base+P4 HO | Base+P4 TU |");
        let _ = writeln!(md, "|---|---|---|---|");
        for (class, models) in &self.table {
            if let Some(s) = models.get("baseline_p4") {
                let tool = tool_task(class);
                let _ = writeln!(
                    md,
                    "| {class} | {:.1} | {:.1} | {:.1} |",
                    s.stability_pct(),
                    s.suit_pct("handover"),
                    s.suit_pct(tool)
                );
            }
        }
        let _ = writeln!(md, "\nFailures (judge outcome → trials):\n");
        for (class, models) in &self.table {
            for (model, s) in models {
                let _ = writeln!(md, "- {class} / {model}: {:?}", s.failures);
            }
        }
        if let Some(agreement) = &self.judges {
            md.push_str(&agreement.markdown());
            let _ = writeln!(
                md,
                "\nStability by judge, % (engine / quasi-static):\n\n| class | model | engine | quasi-static |\n|---|---|---|---|"
            );
            for (class, models) in &self.table {
                for (model, s) in models {
                    let _ = writeln!(
                        md,
                        "| {class} | {model} | {:.1} | {:.1} |",
                        s.stability_pct(),
                        pct(s.quasi_static_stable, s.trials)
                    );
                }
            }
        }
        let _ = writeln!(md, "\n## Fig. 5: hammer, stability only\n");
        let _ = writeln!(
            md,
            "| Model | Trials | Stability % | Failures |\n|---|---|---|---|"
        );
        for (model, s) in &self.hammer {
            let _ = writeln!(
                md,
                "| {model} | {} | {:.1} | {:?} |",
                s.trials,
                s.stability_pct(),
                s.failures
            );
        }
        let _ = writeln!(
            md,
            "\n## H3: task suitability of the task model against scale and yaw\n"
        );
        let _ = writeln!(md, "| Class / task | Variable | Value | Trials | Stability % | Suitable % of stable |\n|---|---|---|---|---|---|");
        for r in &self.sweep {
            let _ = writeln!(
                md,
                "| {}/{} | {} | {:.2} | {} | {:.1} | {:.1} |",
                r.class,
                r.task,
                r.variable,
                r.value,
                r.stats.trials,
                r.stats.stability_pct(),
                r.stats.suit_pct(&r.task)
            );
        }
        let _ = writeln!(md, "\n## Where we fall short\n");
        let shortfalls = self.shortfalls();
        if shortfalls.is_empty() {
            let _ = writeln!(md, "Every target of issue 5 is met.");
        }
        for s in shortfalls {
            let _ = writeln!(md, "- {s}");
        }
        md
    }

    /// The targets of issue 5 that the numbers miss.
    pub fn shortfalls(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (class, models) in &self.table {
            let base = models.get("baseline").cloned().unwrap_or_default();
            for task in ["handover", tool_task(class)] {
                let Some(s) = models.get(task) else {
                    out.push(format!("{class}/{task}: not run"));
                    continue;
                };
                if s.suit_pct(task) < 95.0 {
                    out.push(format!(
                        "{class}/{task}: task suitability {:.1} % of {} stable grasps (target ≥ 95 %)",
                        s.suit_pct(task), s.stable
                    ));
                }
                if s.stability_pct() < base.stability_pct() - 5.0 {
                    out.push(format!(
                        "{class}/{task}: stability {:.1} % vs baseline {:.1} % (target: at most 5 points below)",
                        s.stability_pct(), base.stability_pct()
                    ));
                }
            }
        }
        let pattern = |class: &str, better: &str, worse: &str| -> Option<String> {
            let b = self.table.get(class)?.get("baseline")?;
            (b.suit_pct(better) <= b.suit_pct(worse)).then(|| {
                format!(
                    "baseline on {class}: {better} {:.1} % is not above {worse} {:.1} % (paper's pattern)",
                    b.suit_pct(better), b.suit_pct(worse)
                )
            })
        };
        out.extend(pattern("cup", "handover", "pour"));
        out.extend(pattern("screwdriver", "tool_use", "handover"));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::protocol::ModelTrial;

    fn trial(class: &str, model: &str, stable: bool, suits: &[(&str, bool)]) -> Trial {
        Trial {
            class: class.into(),
            instance: 1,
            yaw_rad: 0.0,
            scale: 1.0,
            seed: 0,
            missing_keypoints: vec![],
            models: vec![ModelTrial {
                model: model.into(),
                model_id: None,
                planning_failure: (!stable).then(|| "no grasp".to_string()),
                estimated_mass_kg: None,
                grasp: None,
                verdict: None,
                stable,
                physics: None,
                physics_ms: None,
                suits: suits.iter().map(|(t, s)| (t.to_string(), *s)).collect(),
                suit_reasons: BTreeMap::new(),
            }],
        }
    }

    #[test]
    fn shares_are_of_stable_grasps_and_no_grasp_is_a_failure() {
        let trials = vec![
            trial("cup", "pour", true, &[("pour", true), ("handover", false)]),
            trial("cup", "pour", true, &[("pour", false), ("handover", true)]),
            trial("cup", "pour", false, &[]),
            trial("cup", "pour", false, &[]),
        ];
        let stats = aggregate(&trials);
        let s = &stats["pour"];
        assert_eq!((s.trials, s.stable, s.no_grasp), (4, 2, 2));
        assert_eq!(s.stability_pct(), 50.0);
        assert_eq!(s.suit_pct("pour"), 50.0);
        assert_eq!(s.failures["no_grasp"], 2);
        let mut table = BTreeMap::new();
        let mut models = stats.clone();
        models.insert(
            "baseline".into(),
            aggregate(&[trial("cup", "baseline", true, &[("handover", true)])])["baseline"].clone(),
        );
        table.insert("cup".to_string(), models);
        let report = Report {
            trials_per_model: 4,
            seed: 0,
            seconds: 1.0,
            table,
            hammer: BTreeMap::new(),
            sweep: vec![],
            judges: None,
            trials: vec![],
        };
        let short = report.shortfalls();
        assert!(
            short
                .iter()
                .any(|s| s.starts_with("cup/pour: task suitability 50.0 %")),
            "{short:?}"
        );
        assert!(
            short
                .iter()
                .any(|s| s.starts_with("cup/pour: stability 50.0 % vs baseline 100.0 %")),
            "{short:?}"
        );
        assert!(
            short.iter().any(|s| s == "cup/handover: not run"),
            "{short:?}"
        );
        assert!(report
            .markdown()
            .contains("| cup | 100.0 (80.0) | 100.0 (83.3)"));
    }
}
