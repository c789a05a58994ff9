//! The two judges side by side: over every grasp that both the quasi-static judge
//! ([`super::judge`]) and the physics engine ([`super::physics`]) judged, a confusion matrix
//! of held / not held, the agreement, the outcome pairs where they disagree, and what the
//! engine cost per grasp.

use super::protocol::Trial;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write;

/// Largest number of disagreeing grasps listed one by one in the report.
const LISTED: usize = 40;

/// One grasp the judges disagree on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Disagreement {
    /// Class.
    pub class: String,
    /// Instance.
    pub instance: u32,
    /// Scene seed.
    pub seed: u64,
    /// Model label.
    pub model: String,
    /// The quasi-static judge's reason.
    pub quasi_static: String,
    /// The engine's reason.
    pub engine: String,
}

/// The quasi-static judge against the physics engine.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct JudgeAgreement {
    /// Grasps both judged.
    pub grasps: usize,
    /// Both say held.
    pub both_held: usize,
    /// The quasi-static judge says held, the engine does not.
    pub only_quasi_static_held: usize,
    /// The engine says held, the quasi-static judge does not.
    pub only_engine_held: usize,
    /// Neither says held.
    pub neither_held: usize,
    /// Disagreements by "quasi-static outcome → engine outcome".
    pub disagreement_pairs: BTreeMap<String, usize>,
    /// Per "class/model": [both held, only quasi-static, only engine, neither].
    pub per_model: BTreeMap<String, [usize; 4]>,
    /// Disagreeing grasps.
    pub disagreements: Vec<Disagreement>,
    /// Wall time of each engine trial, milliseconds.
    pub engine_ms: Vec<f64>,
}

impl JudgeAgreement {
    /// Share of grasps where both judges agree, %.
    pub fn agreement_pct(&self) -> f64 {
        if self.grasps == 0 {
            0.0
        } else {
            100.0 * (self.both_held + self.neither_held) as f64 / self.grasps as f64
        }
    }

    /// (mean, median, max) wall time of an engine trial, milliseconds.
    pub fn engine_ms_summary(&self) -> (f64, f64, f64) {
        if self.engine_ms.is_empty() {
            return (0.0, 0.0, 0.0);
        }
        let mut sorted = self.engine_ms.clone();
        sorted.sort_by(f64::total_cmp);
        let mean = sorted.iter().sum::<f64>() / sorted.len() as f64;
        (mean, sorted[sorted.len() / 2], sorted[sorted.len() - 1])
    }

    /// The report's section.
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        let _ = writeln!(md, "\n## Judges: quasi-static against the physics engine\n");
        let _ = writeln!(
            md,
            "{} grasps judged by both. Agreement **{:.1} %**.\n",
            self.grasps,
            self.agreement_pct()
        );
        let _ = writeln!(md, "| | engine: held | engine: not held |\n|---|---|---|");
        let _ = writeln!(
            md,
            "| quasi-static: holds | {} | {} |\n| quasi-static: fails | {} | {} |",
            self.both_held, self.only_quasi_static_held, self.only_engine_held, self.neither_held
        );
        let (mean, median, max) = self.engine_ms_summary();
        let _ = writeln!(
            md,
            "\nEngine cost per grasp (wall time on a busy machine, parallel trials): mean {mean:.0} ms, median {median:.0} ms, max {max:.0} ms.\n"
        );
        if !self.disagreement_pairs.is_empty() {
            let _ = writeln!(
                md,
                "Disagreements (quasi-static outcome → engine outcome):\n"
            );
            for (pair, n) in &self.disagreement_pairs {
                let _ = writeln!(md, "- {pair}: {n}");
            }
            let _ = writeln!(
                md,
                "\n| class/model | both held | only quasi-static | only engine | neither |\n|---|---|---|---|---|"
            );
            for (key, [a, b, c, d]) in &self.per_model {
                let _ = writeln!(md, "| {key} | {a} | {b} | {c} | {d} |");
            }
            let _ = writeln!(md, "\nFirst disagreeing grasps:\n");
            for d in self.disagreements.iter().take(LISTED) {
                let _ = writeln!(
                    md,
                    "- {} {} seed {} / {}: quasi-static \"{}\"; engine \"{}\"",
                    d.class, d.instance, d.seed, d.model, d.quasi_static, d.engine
                );
            }
        }
        md
    }
}

/// The agreement over every grasp both judges saw; `None` if the engine judged none.
pub fn judge_agreement<'a>(trials: impl IntoIterator<Item = &'a Trial>) -> Option<JudgeAgreement> {
    let mut a = JudgeAgreement::default();
    for t in trials {
        for m in &t.models {
            let (Some(qs), Some(engine)) = (&m.verdict, &m.physics) else {
                continue;
            };
            a.grasps += 1;
            a.engine_ms.extend(m.physics_ms);
            let cell = match (qs.holds(), engine.held()) {
                (true, true) => 0,
                (true, false) => 1,
                (false, true) => 2,
                (false, false) => 3,
            };
            *[
                &mut a.both_held,
                &mut a.only_quasi_static_held,
                &mut a.only_engine_held,
                &mut a.neither_held,
            ][cell] += 1;
            a.per_model
                .entry(format!("{}/{}", t.class, m.model))
                .or_default()[cell] += 1;
            if cell == 1 || cell == 2 {
                *a.disagreement_pairs
                    .entry(format!("{} → {}", qs.outcome.key(), engine.outcome.key()))
                    .or_default() += 1;
                a.disagreements.push(Disagreement {
                    class: t.class.clone(),
                    instance: t.instance,
                    seed: t.seed,
                    model: m.model.clone(),
                    quasi_static: qs.reason.clone(),
                    engine: engine.reason.clone(),
                });
            }
        }
    }
    (a.grasps > 0).then_some(a)
}
