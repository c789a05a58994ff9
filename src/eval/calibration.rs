//! The success calibration's reliability on the simulated trials (not in the paper): every
//! task-model trial that returned a grasp is one sample (score → held and task met) of its
//! (class, task). Each key's samples are split in two by order, the isotonic calibration is
//! fitted on one half and judged on the other; the expected calibration error is pooled over
//! every model with 10 fixed bins, and the reliability diagram is written as a PNG. All the
//! samples together are the prior the server ships (`models/calibration.json`).
//!
//! A trial whose planner returned no grasp is left out: it has no grasp to give a
//! probability to (it is counted, as `no_grasp`).

use super::protocol::Trial;
use crate::outcomes::{
    expected_calibration_error, held_out_predictions, reliability_bins, reliability_png,
    CalibrationFile, CalibrationSample, OutcomeError, ReliabilityBin, RELIABILITY_BINS,
};
use std::collections::BTreeMap;
use std::path::Path;

/// The reliability of the calibration on held-out simulated trials.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CalibrationReport {
    /// Samples per `class/task` (all of them, both halves).
    pub samples: BTreeMap<String, usize>,
    /// Task-model trials without a grasp (no sample).
    pub no_grasp: usize,
    /// Held-out predictions judged.
    pub held_out: usize,
    /// Expected calibration error of the held-out half, pooled over models, 10 bins.
    pub ece: Option<f64>,
    /// The same per model.
    pub ece_per_model: BTreeMap<String, f64>,
    /// The pooled bins.
    pub bins: Vec<ReliabilityBin>,
}

/// Every task-model trial's sample, per `class/task`, in trial order.
pub fn samples(trials: &[Trial]) -> (BTreeMap<String, Vec<CalibrationSample>>, usize) {
    let mut out: BTreeMap<String, Vec<CalibrationSample>> = BTreeMap::new();
    let mut no_grasp = 0;
    for trial in trials {
        for m in &trial.models {
            // A task model's label is its task; the baselines have no model id.
            let task = &m.model;
            if m.model_id.is_none() {
                continue;
            }
            let Some(grasp) = &m.grasp else {
                no_grasp += 1;
                continue;
            };
            let success = m.stable && m.suits.get(task).copied().unwrap_or(false);
            out.entry(format!("{}/{task}", trial.class))
                .or_default()
                .push(CalibrationSample {
                    score: grasp.score,
                    success,
                });
        }
    }
    (out, no_grasp)
}

/// The held-out reliability of `trials`.
pub fn report(trials: &[Trial]) -> CalibrationReport {
    let (samples, no_grasp) = samples(trials);
    let held = held_out_predictions(&samples);
    let pooled: Vec<(f64, bool)> = held.iter().map(|(_, p, s)| (*p, *s)).collect();
    let mut per_model: BTreeMap<String, Vec<(f64, bool)>> = BTreeMap::new();
    for (k, p, s) in &held {
        per_model.entry(k.clone()).or_default().push((*p, *s));
    }
    CalibrationReport {
        samples: samples.iter().map(|(k, v)| (k.clone(), v.len())).collect(),
        no_grasp,
        held_out: pooled.len(),
        ece: expected_calibration_error(&pooled, RELIABILITY_BINS),
        ece_per_model: per_model
            .iter()
            .filter_map(|(k, v)| {
                expected_calibration_error(v, RELIABILITY_BINS).map(|e| (k.clone(), e))
            })
            .collect(),
        bins: reliability_bins(&pooled, RELIABILITY_BINS),
    }
}

impl CalibrationReport {
    /// The report as Markdown.
    pub fn markdown(&self) -> String {
        let mut md = String::from("# Success calibration (held-out half)\n\n");
        md.push_str(&format!(
            "Held-out predictions: {} (samples: {}; task-model trials without a grasp: {}).\n\n",
            self.held_out,
            self.samples.values().sum::<usize>(),
            self.no_grasp
        ));
        match self.ece {
            Some(e) => md.push_str(&format!(
                "Expected calibration error, pooled over models, 10 fixed bins: **{e:.3}**\n\n"
            )),
            None => md.push_str("Expected calibration error: no held-out prediction.\n\n"),
        }
        md.push_str("| model | samples | held-out ECE |\n|---|---:|---:|\n");
        for (k, n) in &self.samples {
            let e = self
                .ece_per_model
                .get(k)
                .map_or("–".to_string(), |e| format!("{e:.3}"));
            md.push_str(&format!("| {k} | {n} | {e} |\n"));
        }
        md.push_str("\n| bin | n | mean predicted | success rate |\n|---|---:|---:|---:|\n");
        for b in &self.bins {
            md.push_str(&format!(
                "| {:.1}–{:.1} | {} | {:.3} | {:.3} |\n",
                b.lo, b.hi, b.count, b.mean_predicted, b.success_rate
            ));
        }
        md
    }
}

/// Writes `calibration.md`, `calibration.json` and `reliability.png` under `out`, and, with
/// `prior_out`, the prior fitted on every sample (the file the server ships).
pub fn write(
    trials: &[Trial],
    out: &Path,
    prior_out: Option<&Path>,
    generated_by: &str,
) -> Result<CalibrationReport, OutcomeError> {
    let report = report(trials);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| crate::store::StoreError::Io {
            path,
            action: "write",
            source,
        }
    };
    let md = out.join("calibration.md");
    std::fs::write(&md, report.markdown()).map_err(io(&md))?;
    let json = out.join("calibration.json");
    let body = serde_json::to_vec_pretty(&report)
        .map_err(|e| OutcomeError::Invalid(format!("cannot serialise the report: {e}")))?;
    std::fs::write(&json, body).map_err(io(&json))?;
    let png = out.join("reliability.png");
    std::fs::write(&png, reliability_png(&report.bins, 400)?).map_err(io(&png))?;
    if let Some(path) = prior_out {
        CalibrationFile::new(generated_by.to_string(), samples(trials).0).save(path)?;
    }
    Ok(report)
}
