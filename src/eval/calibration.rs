//! The calibrations' reliability on the simulated trials (not in the paper).
//!
//! - Success: every task-model trial that returned a grasp is one sample (eq. 2's total →
//!   held and task met) of its (class, task).
//! - Hold: every judged grasp of every model (baselines included) is one sample (stability
//!   score → held) of its class: the calibration a grasp offered as not task-suitable carries.
//!
//! Each key's samples are split in two by order, the isotonic calibration is fitted on one
//! half and judged on the other; the expected calibration error is pooled over keys with 10
//! fixed bins, and the reliability diagrams are written as PNGs. All the samples together
//! are the prior the server ships (`models/calibration.json`).
//!
//! A key's ECE over a dozen held-out predictions is mostly noise: even perfectly calibrated
//! predictions show an ECE of about `sqrt(p(1 − p)/n)` per bin. So each key's row gives its
//! held-out count and the ECE a perfectly calibrated predictor would show at the same
//! predictions and count (the mean and the 95th percentile of 1000 draws of outcomes from the
//! predictions themselves): an ECE under that percentile is no evidence of miscalibration,
//! and a row with fewer than [`FEW_HELD_OUT`] predictions is marked as too few to judge.
//! Shrinking a small key's fit toward the pooled one was measured on the shipped prior and
//! not kept: it did not lower the worst keys' held-out ECE (hammer tool use 0.49 → 0.51–0.54
//! for shrinkage weights of 5–40 pooled samples) and moved the pooled figure both ways.
//!
//! A trial whose planner returned no grasp is left out: it has no grasp to give a
//! probability to (it is counted, as `no_grasp`).

use super::protocol::Trial;
use crate::outcomes::{
    expected_calibration_error, held_out_predictions, reliability_bins, reliability_png,
    CalibrationFile, CalibrationSample, HoldSample, OutcomeError, ReliabilityBin, RELIABILITY_BINS,
};
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::path::Path;

/// Held-out predictions below which a key's ECE is marked as too few to judge.
pub const FEW_HELD_OUT: usize = 30;

/// Draws of the perfectly calibrated noise floor.
const NOISE_DRAWS: usize = 1000;

/// One key's held-out reliability.
#[derive(Debug, Clone, serde::Serialize)]
pub struct KeyReliability {
    /// Samples of the key (both halves).
    pub samples: usize,
    /// Held-out predictions judged.
    pub held_out: usize,
    /// Their expected calibration error (10 bins).
    pub ece: f64,
    /// Mean ECE of perfectly calibrated predictions with the same values and count.
    pub noise_mean: f64,
    /// Its 95th percentile: an ECE under it is no evidence of miscalibration.
    pub noise_p95: f64,
}

impl KeyReliability {
    /// The row's confidence note.
    pub fn note(&self) -> &'static str {
        if self.held_out < FEW_HELD_OUT {
            "too few to judge"
        } else if self.ece <= self.noise_p95 {
            "within noise"
        } else {
            "above noise"
        }
    }
}

/// The held-out reliability of one calibration (success or hold).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Reliability {
    /// Samples per key (all of them, both halves).
    pub samples: BTreeMap<String, usize>,
    /// Held-out predictions judged.
    pub held_out: usize,
    /// Expected calibration error of the held-out half, pooled over keys, 10 bins.
    pub ece: Option<f64>,
    /// The same per key, with its count and noise floor.
    pub per_key: BTreeMap<String, KeyReliability>,
    /// The pooled bins.
    pub bins: Vec<ReliabilityBin>,
}

/// The reliability of both calibrations on held-out simulated trials.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CalibrationReport {
    /// Task-model trials without a grasp (no sample).
    pub no_grasp: usize,
    /// Success (held and task met) per `class/task`.
    pub success: Reliability,
    /// Held per class, on the stability score.
    pub hold: Reliability,
}

/// Every task-model trial's success sample, per `class/task`, in trial order, and the count
/// of task-model trials without a grasp.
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

/// Every judged grasp's hold sample (any model, baselines included), per class, in trial
/// order.
pub fn hold_samples(trials: &[Trial]) -> BTreeMap<String, Vec<HoldSample>> {
    let mut out: BTreeMap<String, Vec<HoldSample>> = BTreeMap::new();
    for trial in trials {
        for m in &trial.models {
            if let Some(grasp) = &m.grasp {
                out.entry(trial.class.clone())
                    .or_default()
                    .push(HoldSample {
                        stability: grasp.stability,
                        held: m.stable,
                    });
            }
        }
    }
    out
}

/// The held-out reliability of `samples` per key.
pub fn reliability(samples: &BTreeMap<String, Vec<CalibrationSample>>) -> Reliability {
    let held = held_out_predictions(samples);
    let pooled: Vec<(f64, bool)> = held.iter().map(|(_, p, s)| (*p, *s)).collect();
    let mut per_key: BTreeMap<String, Vec<(f64, bool)>> = BTreeMap::new();
    for (k, p, s) in &held {
        per_key.entry(k.clone()).or_default().push((*p, *s));
    }
    Reliability {
        samples: samples.iter().map(|(k, v)| (k.clone(), v.len())).collect(),
        held_out: pooled.len(),
        ece: expected_calibration_error(&pooled, RELIABILITY_BINS),
        per_key: per_key
            .iter()
            .filter_map(|(k, v)| {
                let ece = expected_calibration_error(v, RELIABILITY_BINS)?;
                let (noise_mean, noise_p95) = noise_floor(v, k);
                Some((
                    k.clone(),
                    KeyReliability {
                        samples: samples.get(k).map_or(0, Vec::len),
                        held_out: v.len(),
                        ece,
                        noise_mean,
                        noise_p95,
                    },
                ))
            })
            .collect(),
        bins: reliability_bins(&pooled, RELIABILITY_BINS),
    }
}

/// The ECE perfectly calibrated predictions would show: outcomes drawn from the predictions
/// themselves, [`NOISE_DRAWS`] times (seeded by the key, so the report is reproducible).
fn noise_floor(predictions: &[(f64, bool)], key: &str) -> (f64, f64) {
    let seed = key
        .bytes()
        .fold(0u64, |h, b| h.wrapping_mul(131).wrapping_add(u64::from(b)));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut eces: Vec<f64> = (0..NOISE_DRAWS)
        .filter_map(|_| {
            let drawn: Vec<(f64, bool)> = predictions
                .iter()
                .map(|&(p, _)| (p, rng.random::<f64>() < p))
                .collect();
            expected_calibration_error(&drawn, RELIABILITY_BINS)
        })
        .collect();
    if eces.is_empty() {
        return (0.0, 0.0);
    }
    eces.sort_by(f64::total_cmp);
    let mean = eces.iter().sum::<f64>() / eces.len() as f64;
    let p95 = eces[((eces.len() as f64 * 0.95) as usize).min(eces.len() - 1)];
    (mean, p95)
}

/// The held-out reliability of `trials`.
pub fn report(trials: &[Trial]) -> CalibrationReport {
    let (success, no_grasp) = samples(trials);
    let hold: BTreeMap<String, Vec<CalibrationSample>> = hold_samples(trials)
        .into_iter()
        .map(|(k, v)| (k, v.iter().map(HoldSample::as_calibration).collect()))
        .collect();
    CalibrationReport {
        no_grasp,
        success: reliability(&success),
        hold: reliability(&hold),
    }
}

impl Reliability {
    fn markdown(&self, md: &mut String, what: &str, key: &str) {
        match self.ece {
            Some(e) => md.push_str(&format!(
                "{what}: expected calibration error on the held-out half, pooled, 10 fixed bins: **{e:.3}** over {} predictions ({} samples).\n\n",
                self.held_out,
                self.samples.values().sum::<usize>()
            )),
            None => md.push_str(&format!("{what}: no held-out prediction.\n\n")),
        }
        md.push_str(&format!(
            "| {key} | samples | held out | ECE | perfectly calibrated: mean · 95 % | note |\n|---|---:|---:|---:|---:|---|\n"
        ));
        for (k, n) in &self.samples {
            match self.per_key.get(k) {
                Some(r) => md.push_str(&format!(
                    "| {k} | {n} | {} | {:.3} | {:.3} · {:.3} | {} |\n",
                    r.held_out,
                    r.ece,
                    r.noise_mean,
                    r.noise_p95,
                    r.note()
                )),
                None => md.push_str(&format!("| {k} | {n} | 0 | – | – | no fit |\n")),
            }
        }
        md.push_str("\n| bin | n | mean predicted | observed rate |\n|---|---:|---:|---:|\n");
        for b in &self.bins {
            md.push_str(&format!(
                "| {:.1}–{:.1} | {} | {:.3} | {:.3} |\n",
                b.lo, b.hi, b.count, b.mean_predicted, b.success_rate
            ));
        }
        md.push('\n');
    }
}

impl CalibrationReport {
    /// The report as Markdown.
    pub fn markdown(&self) -> String {
        let mut md = String::from("# Calibrations (held-out half)\n\n");
        md.push_str(&format!(
            "Each key's samples are split by order (even fit, odd judged). A key's ECE over few predictions is mostly noise: the column beside it is the ECE that perfectly calibrated predictions of the same values would show (mean and 95th percentile of {NOISE_DRAWS} draws); \"within noise\" means no evidence of miscalibration, \"above noise\" that the calibration is off by more than chance explains (a fit of 1.0 above a held-out failure is), \"too few to judge\" fewer than {FEW_HELD_OUT} held-out predictions. Task-model trials without a grasp (no sample): {}.\n\n",
            self.no_grasp
        ));
        md.push_str("## Success (held and task met), per class/task, on eq. 2's total\n\n");
        self.success
            .markdown(&mut md, "Success calibration", "class/task");
        md.push_str("## Hold (held, any task), per class, on the stability score (P1, P2, P4)\n\n");
        md.push_str("The probability a grasp offered as not task-suitable carries. Its samples are every judged grasp of every model, baselines included.\n\n");
        self.hold.markdown(&mut md, "Hold calibration", "class");
        md
    }

    /// Two lines for the terminal: both pooled ECEs, their counts, and the keys too few to
    /// judge.
    pub fn summary(&self) -> String {
        let line = |what: &str, r: &Reliability| {
            let few: Vec<String> = r
                .per_key
                .iter()
                .filter(|(_, k)| k.held_out < FEW_HELD_OUT)
                .map(|(name, k)| format!("{name} ({})", k.held_out))
                .collect();
            format!(
                "{what}: held-out ECE {} over {} predictions (10 fixed bins, pooled){}",
                r.ece.map_or("n/a".to_string(), |e| format!("{e:.3}")),
                r.held_out,
                if few.is_empty() {
                    String::new()
                } else {
                    format!("; too few to judge alone: {}", few.join(", "))
                }
            )
        };
        format!(
            "{}\n{}",
            line(
                "success calibration (held and task met, per class/task)",
                &self.success
            ),
            line("hold calibration (held, per class)", &self.hold)
        )
    }
}

/// Writes `calibration.md`, `calibration.json`, `reliability.png` (success) and
/// `reliability_hold.png` under `out`, and, with `prior_out`, the prior fitted on every
/// sample (the file the server ships).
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
    std::fs::write(&png, reliability_png(&report.success.bins, 400)?).map_err(io(&png))?;
    let png = out.join("reliability_hold.png");
    std::fs::write(&png, reliability_png(&report.hold.bins, 400)?).map_err(io(&png))?;
    if let Some(path) = prior_out {
        CalibrationFile::new(
            generated_by.to_string(),
            samples(trials).0,
            hold_samples(trials),
        )
        .save(path)?;
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` samples at one score, successes at `tenths` / 10, the same in both halves.
    fn key_samples(n: usize, tenths: usize) -> Vec<CalibrationSample> {
        (0..n)
            .map(|i| CalibrationSample {
                score: 0.5,
                success: (i / 2) % 10 < tenths,
            })
            .collect()
    }

    #[test]
    fn a_small_key_is_marked_and_a_calibrated_large_one_is_within_noise() {
        let mut samples = BTreeMap::new();
        samples.insert("big/task".to_string(), key_samples(400, 7));
        samples.insert("small/task".to_string(), key_samples(20, 5));
        let r = reliability(&samples);
        assert_eq!(r.held_out, 210);
        let big = &r.per_key["big/task"];
        assert_eq!((big.samples, big.held_out), (400, 200));
        assert!(
            big.noise_mean > 0.0 && big.noise_p95 >= big.noise_mean,
            "{big:?}"
        );
        assert!(big.noise_p95 < 0.1, "{big:?}");
        assert_eq!(big.note(), "within noise", "{big:?}");
        let small = &r.per_key["small/task"];
        assert_eq!(small.held_out, 10);
        assert_eq!(small.note(), "too few to judge");
        // Ten predictions: the floor is far above the large key's.
        assert!(small.noise_mean > 2.0 * big.noise_mean, "{small:?} {big:?}");
        // A fit that says 0.7 where every held-out sample fails is miscalibrated.
        let mut wrong = BTreeMap::new();
        wrong.insert(
            "bad/task".to_string(),
            (0..200)
                .map(|i| CalibrationSample {
                    score: 0.5,
                    success: i % 2 == 0 && i % 20 != 0,
                })
                .collect(),
        );
        let r = reliability(&wrong);
        assert_eq!(r.per_key["bad/task"].note(), "above noise");
        let md = CalibrationReport {
            no_grasp: 0,
            success: r.clone(),
            hold: r,
        }
        .markdown();
        assert!(md.contains("| bad/task | 200 | 100 |") && md.contains("above noise"));
    }
}
