//! Calibrated success probability: isotonic regression (pool-adjacent-violators) of success
//! (held and task met) on the grasp's score, per (class, task).
//!
//! The prior is the simulated evaluation's trials (`keygrasp eval --calibration-out`), shipped
//! as [`CALIBRATION_FILE`] in the model store; real reported outcomes of the model version
//! that planned are added to it sample for sample, so reports outweigh the prior as they
//! accumulate. A sequence, which the evaluation does not simulate, takes its first task's
//! prior. A key with no sample of its own falls back to every key's samples pooled, and says so
//! in the provenance.

use super::OutcomeError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The prior's file name in the model store.
pub const CALIBRATION_FILE: &str = "calibration.json";

const FORMAT: &str = "keygrasp-calibration/1";

/// One trial: the returned grasp's score and whether it held and met the task.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSample {
    /// Eq. 2 total, in [0, 1].
    pub score: f64,
    /// Held and task met.
    pub success: bool,
}

/// A monotone step fit: block mean scores and their success rates, both non-decreasing;
/// between blocks the probability is interpolated linearly, outside them held constant.
#[derive(Debug, Clone, PartialEq)]
pub struct IsotonicFit {
    knots: Vec<(f64, f64)>,
    samples: usize,
}

impl IsotonicFit {
    /// Pool-adjacent-violators on `samples`, each of weight 1. `None` when empty.
    pub fn fit(samples: &[CalibrationSample]) -> Option<Self> {
        let mut sorted: Vec<CalibrationSample> = samples
            .iter()
            .copied()
            .filter(|s| s.score.is_finite())
            .collect();
        if sorted.is_empty() {
            return None;
        }
        sorted.sort_by(|a, b| a.score.total_cmp(&b.score));
        // Blocks of (sum of scores, sum of successes, weight).
        let mut blocks: Vec<(f64, f64, f64)> = Vec::new();
        for s in &sorted {
            let y = f64::from(u8::from(s.success));
            // Equal scores are one observation point: pool them before ordering.
            match blocks.last_mut() {
                Some(last) if (last.0 / last.2 - s.score).abs() < 1e-12 => {
                    last.0 += s.score;
                    last.1 += y;
                    last.2 += 1.0;
                }
                _ => blocks.push((s.score, y, 1.0)),
            }
            while blocks.len() > 1 {
                let n = blocks.len();
                let (_, y1, w1) = blocks[n - 2];
                let (_, y2, w2) = blocks[n - 1];
                if y1 / w1 <= y2 / w2 {
                    break;
                }
                let last = blocks.pop().unwrap_or_default();
                let prev = blocks.last_mut();
                if let Some(prev) = prev {
                    prev.0 += last.0;
                    prev.1 += last.1;
                    prev.2 += last.2;
                }
            }
        }
        let knots = blocks.iter().map(|&(x, y, w)| (x / w, y / w)).collect();
        Some(IsotonicFit {
            knots,
            samples: sorted.len(),
        })
    }

    /// The probability of success at `score`, in [0, 1] and non-decreasing in `score`.
    pub fn predict(&self, score: f64) -> f64 {
        let k = &self.knots;
        let p = match k.iter().position(|&(x, _)| x >= score) {
            _ if !score.is_finite() => k[0].1,
            None => k[k.len() - 1].1,
            Some(0) => k[0].1,
            Some(i) => {
                let (x0, y0) = k[i - 1];
                let (x1, y1) = k[i];
                if x1 - x0 <= f64::EPSILON {
                    y1
                } else {
                    y0 + (y1 - y0) * (score - x0) / (x1 - x0)
                }
            }
        };
        p.clamp(0.0, 1.0)
    }

    /// Samples behind the fit.
    pub fn samples(&self) -> usize {
        self.samples
    }
}

/// Expected calibration error over `bins` equal-width bins of the predicted probability:
/// `Σ_b (n_b / n) |mean success_b − mean prediction_b|`. `None` without predictions.
pub fn expected_calibration_error(predictions: &[(f64, bool)], bins: usize) -> Option<f64> {
    if predictions.is_empty() || bins == 0 {
        return None;
    }
    let mut sums = vec![(0.0f64, 0.0f64, 0usize); bins];
    for &(p, success) in predictions {
        let b = ((p.clamp(0.0, 1.0) * bins as f64) as usize).min(bins - 1);
        sums[b].0 += p;
        sums[b].1 += f64::from(u8::from(success));
        sums[b].2 += 1;
    }
    let n = predictions.len() as f64;
    Some(
        sums.iter()
            .filter(|s| s.2 > 0)
            .map(|&(p, y, c)| (c as f64 / n) * (y / c as f64 - p / c as f64).abs())
            .sum(),
    )
}

/// The shipped prior: simulated trials per `"<class>/<task>"`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// `keygrasp-calibration/1`.
    pub format: String,
    /// The command that wrote it.
    pub generated_by: String,
    /// Samples per key.
    pub samples: BTreeMap<String, Vec<CalibrationSample>>,
}

impl CalibrationFile {
    /// A file of these samples.
    pub fn new(generated_by: String, samples: BTreeMap<String, Vec<CalibrationSample>>) -> Self {
        CalibrationFile {
            format: FORMAT.into(),
            generated_by,
            samples,
        }
    }

    /// Reads the prior; a missing file is `Ok(None)`.
    pub fn load(path: &Path) -> Result<Option<Self>, OutcomeError> {
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(crate::store::StoreError::Io {
                    path: path.to_path_buf(),
                    action: "read",
                    source,
                }
                .into())
            }
        };
        let file: CalibrationFile = serde_json::from_slice(&bytes)
            .map_err(|e| OutcomeError::Invalid(format!("{}: {e}", path.display())))?;
        if file.format != FORMAT {
            return Err(OutcomeError::Invalid(format!(
                "{}: format {:?}, expected {FORMAT:?}",
                path.display(),
                file.format
            )));
        }
        if let Some((key, s)) = file.samples.iter().find_map(|(k, v)| {
            v.iter()
                .find(|s| !(s.score.is_finite() && (0.0..=1.0).contains(&s.score)))
                .map(|s| (k, s))
        }) {
            return Err(OutcomeError::Invalid(format!(
                "{}: {key} has a score {} outside [0, 1]",
                path.display(),
                s.score
            )));
        }
        Ok(Some(file))
    }

    /// Writes it atomically.
    pub fn save(&self, path: &Path) -> Result<(), OutcomeError> {
        super::write_json(path, self)
    }
}

/// A grasp's calibrated success probability and where it comes from.
#[derive(Debug, Clone, PartialEq)]
pub struct SuccessEstimate {
    /// In [0, 1].
    pub probability: f64,
    /// The key whose samples were used (`*` for every key pooled).
    pub key: String,
    /// `isotonic`, or `none` when there is no sample at all (then the probability is 0.5,
    /// the uninformed guess, and the provenance says that nothing stands behind it).
    pub method: &'static str,
    /// Simulated samples behind it.
    pub sim_samples: u64,
    /// Real reported samples behind it.
    pub reported_samples: u64,
    /// The model version whose reports were used.
    pub model_version: u64,
}

/// The prior and the real reports, per key.
#[derive(Debug, Clone, Default)]
pub struct Calibrator {
    prior: BTreeMap<String, Vec<CalibrationSample>>,
    reported: BTreeMap<(String, u64), Vec<CalibrationSample>>,
}

impl Calibrator {
    /// A calibrator on the shipped prior (or none).
    pub fn new(prior: Option<CalibrationFile>) -> Self {
        Calibrator {
            prior: prior.map(|f| f.samples).unwrap_or_default(),
            reported: BTreeMap::new(),
        }
    }

    /// Adds a real outcome of `key` (`class/task`) planned by `model_version`.
    pub fn report(&mut self, key: &str, model_version: u64, sample: CalibrationSample) {
        self.reported
            .entry((key.to_string(), model_version))
            .or_default()
            .push(sample);
    }

    /// Simulated samples per key.
    pub fn prior(&self) -> &BTreeMap<String, Vec<CalibrationSample>> {
        &self.prior
    }

    /// Real reported samples per (key, model version).
    pub fn reported(&self) -> &BTreeMap<(String, u64), Vec<CalibrationSample>> {
        &self.reported
    }

    /// The samples a fit for `key` at `model_version` rests on: the prior's, then the
    /// reports'.
    pub fn samples(&self, key: &str, model_version: u64) -> Vec<CalibrationSample> {
        let mut samples = self.prior.get(key).cloned().unwrap_or_default();
        if let Some(r) = self.reported.get(&(key.to_string(), model_version)) {
            samples.extend_from_slice(r);
        }
        samples
    }

    /// The success probability of a grasp scoring `score` for `key` (`class/task`, or
    /// `class/a>b` for a sequence, whose prior is `prior_key`, its first task's).
    pub fn estimate(
        &self,
        key: &str,
        prior_key: &str,
        model_version: u64,
        score: f64,
    ) -> SuccessEstimate {
        let reported = self
            .reported
            .get(&(key.to_string(), model_version))
            .map_or(&[][..], |v| v.as_slice());
        let (used_key, prior): (String, Vec<CalibrationSample>) = match self.prior.get(prior_key) {
            Some(p) => (key.to_string(), p.clone()),
            None if !reported.is_empty() => (key.to_string(), Vec::new()),
            None => (
                "*".to_string(),
                self.prior.values().flatten().copied().collect(),
            ),
        };
        let mut samples = prior.clone();
        samples.extend_from_slice(reported);
        match IsotonicFit::fit(&samples) {
            Some(fit) => SuccessEstimate {
                probability: fit.predict(score),
                key: used_key,
                method: "isotonic",
                sim_samples: prior.len() as u64,
                reported_samples: reported.len() as u64,
                model_version,
            },
            None => SuccessEstimate {
                probability: 0.5,
                key: used_key,
                method: "none",
                sim_samples: 0,
                reported_samples: 0,
                model_version,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(score: f64, success: bool) -> CalibrationSample {
        CalibrationSample { score, success }
    }

    #[test]
    fn isotonic_pools_violators_and_is_monotone() {
        let fit =
            IsotonicFit::fit(&[s(0.1, false), s(0.2, true), s(0.3, false), s(0.9, true)]).unwrap();
        // 0.2 (1) and 0.3 (0) violate and pool to 0.5 at score 0.25.
        assert!((fit.predict(0.25) - 0.5).abs() < 1e-12);
        assert_eq!(fit.predict(0.0), 0.0);
        assert_eq!(fit.predict(1.0), 1.0);
        let mut last = 0.0;
        for i in 0..=100 {
            let p = fit.predict(i as f64 / 100.0);
            assert!((0.0..=1.0).contains(&p) && p >= last - 1e-12, "{i}: {p}");
            last = p;
        }
    }

    #[test]
    fn ece_of_perfect_and_wrong_predictions() {
        let perfect = [(0.05, false), (0.05, false), (0.95, true), (0.95, true)];
        assert!(expected_calibration_error(&perfect, 10).unwrap() < 0.051);
        let wrong = [(0.95, false), (0.95, false)];
        assert!((expected_calibration_error(&wrong, 10).unwrap() - 0.95).abs() < 1e-12);
        assert!(expected_calibration_error(&[], 10).is_none());
    }

    #[test]
    fn reports_move_the_estimate_and_count_apart() {
        let mut prior = BTreeMap::new();
        prior.insert("cup/pour".to_string(), vec![s(0.5, false), s(0.6, true)]);
        let mut c = Calibrator::new(Some(CalibrationFile::new("test".into(), prior)));
        let before = c.estimate("cup/pour", "cup/pour", 1, 0.55);
        assert_eq!((before.sim_samples, before.reported_samples), (2, 0));
        for _ in 0..8 {
            c.report("cup/pour", 1, s(0.5, true));
        }
        let after = c.estimate("cup/pour", "cup/pour", 1, 0.5);
        assert_eq!(after.reported_samples, 8);
        assert!(after.probability > 0.8, "{after:?}");
        // Another version's reports do not count.
        assert_eq!(
            c.estimate("cup/pour", "cup/pour", 2, 0.5).reported_samples,
            0
        );
        // A key without a prior of its own takes every key's, and says so.
        assert_eq!(c.estimate("mug/pour", "mug/pour", 1, 0.5).key, "*");
    }
}
