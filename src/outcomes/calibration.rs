//! Calibrated probabilities: isotonic regression (pool-adjacent-violators) of an outcome on a
//! score, the expected calibration error, and the file that ships the simulated prior.
//!
//! Two calibrations share the machinery (the calibrator that applies them is
//! [`super::calibrator`]):
//! - the **success** calibration, per (class, task): eq. 2's total → held *and* task met;
//! - the **hold** calibration, per class: the planner's stability score (P1, P2, P4 weighed as
//!   the baseline with P4 weighs them, [`stability_score`]) → held, whatever the task. It is
//!   what a grasp the planner offers as *not task-suitable* honestly carries: the chance that
//!   it holds, with suits known to be no.
//!
//! The prior is the simulated evaluation's trials (`keygrasp eval --calibration-out`), shipped
//! as [`CALIBRATION_FILE`] in the model store. A file written before the hold calibration has
//! no `hold_samples` and still loads (the hold probability then rests on reports alone).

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

/// One trial for the hold calibration: the grasp's stability score and whether it held.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HoldSample {
    /// [`stability_score`] of the grasp, in [0, 1].
    pub stability: f64,
    /// The object stayed in the hand (the judge's verdict, or the robot's report).
    pub held: bool,
}

impl HoldSample {
    /// As the fit takes it (the outcome is `held`).
    pub fn as_calibration(&self) -> CalibrationSample {
        CalibrationSample {
            score: self.stability,
            success: self.held,
        }
    }
}

/// The stability part of a grasp's score: P1, P2 and P4 weighed as the planner's baseline
/// with P4 weighs them (eq. 2 without P3: w1 and w2 renormalised, P4 at its weight), with the
/// planner's **default** weights whatever weights a request chose, so that the hold
/// calibration's input means one thing for every grasp it was fitted on and applied to.
pub fn stability_score(score: &crate::grasp::Score) -> f64 {
    let [w1, w2, _] = crate::grasp::DEFAULT_WEIGHTS;
    let w4 = crate::grasp::DEFAULT_P4_WEIGHT;
    let s = (1.0 - w4) * (w1 * score.p1 + w2 * score.p2) / (w1 + w2) + w4 * score.p4;
    if s.is_finite() {
        s.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The shipped prior: simulated trials per `"<class>/<task>"` (success) and per class (hold).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// `keygrasp-calibration/1`.
    pub format: String,
    /// The command that wrote it.
    pub generated_by: String,
    /// What the sections hold, for people reading the file.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub about: String,
    /// Success samples per `class/task`: `score` is eq. 2's total, `success` held and task met.
    pub samples: BTreeMap<String, Vec<CalibrationSample>>,
    /// Hold samples per class (every judged grasp of every model, baselines included).
    /// Absent from files written before the hold calibration.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub hold_samples: BTreeMap<String, Vec<HoldSample>>,
}

/// What [`CalibrationFile::about`] says.
pub const CALIBRATION_ABOUT: &str = "samples: per class/task, one per task-model trial that returned a grasp: score = the grasp's eq. 2 total, success = held and task met (the success calibration). hold_samples: per class, one per judged grasp of every model (baselines included): stability = P1, P2, P4 weighed as the baseline with P4 (default weights), held = the judge's verdict (the hold calibration, for grasps offered as not task-suitable). Each calibration is an isotonic fit of these; reported real outcomes are added at run time.";

impl CalibrationFile {
    /// A file of these samples.
    pub fn new(
        generated_by: String,
        samples: BTreeMap<String, Vec<CalibrationSample>>,
        hold_samples: BTreeMap<String, Vec<HoldSample>>,
    ) -> Self {
        CalibrationFile {
            format: FORMAT.into(),
            generated_by,
            about: CALIBRATION_ABOUT.into(),
            samples,
            hold_samples,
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
        if let Some((key, s)) = file.hold_samples.iter().find_map(|(k, v)| {
            v.iter()
                .find(|s| !(s.stability.is_finite() && (0.0..=1.0).contains(&s.stability)))
                .map(|s| (k, s))
        }) {
            return Err(OutcomeError::Invalid(format!(
                "{}: hold samples of {key} have a stability {} outside [0, 1]",
                path.display(),
                s.stability
            )));
        }
        Ok(Some(file))
    }

    /// Writes it atomically.
    pub fn save(&self, path: &Path) -> Result<(), OutcomeError> {
        super::write_json(path, self)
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
    fn a_file_without_hold_samples_loads_and_a_new_one_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let old = dir.path().join("old.json");
        std::fs::write(
            &old,
            r#"{"format": "keygrasp-calibration/1", "generated_by": "keygrasp eval",
                "samples": {"cup/pour": [{"score": 0.7, "success": true}]}}"#,
        )
        .unwrap();
        let file = CalibrationFile::load(&old).unwrap().unwrap();
        assert_eq!(file.samples["cup/pour"].len(), 1);
        assert!(file.hold_samples.is_empty() && file.about.is_empty());

        let mut hold = BTreeMap::new();
        hold.insert(
            "cup".to_string(),
            vec![HoldSample {
                stability: 0.8,
                held: true,
            }],
        );
        let new = CalibrationFile::new("keygrasp eval".into(), file.samples.clone(), hold);
        let path = dir.path().join("new.json");
        new.save(&path).unwrap();
        assert_eq!(CalibrationFile::load(&path).unwrap().unwrap(), new);

        // A stability outside [0, 1] is refused with the key named.
        let bad = dir.path().join("bad.json");
        std::fs::write(
            &bad,
            r#"{"format": "keygrasp-calibration/1", "generated_by": "x", "samples": {},
                "hold_samples": {"cup": [{"stability": 1.5, "held": true}]}}"#,
        )
        .unwrap();
        let err = CalibrationFile::load(&bad).unwrap_err().to_string();
        assert!(err.contains("cup") && err.contains("1.5"), "{err}");
    }

    #[test]
    fn stability_weighs_p1_p2_p4_and_ignores_p3() {
        let score = |p1, p2, p3, p4| crate::grasp::Score {
            total: 0.0,
            p1,
            p2,
            p3,
            p4,
        };
        assert_eq!(stability_score(&score(1.0, 1.0, 0.0, 1.0)), 1.0);
        assert_eq!(stability_score(&score(0.0, 0.0, 1.0, 0.0)), 0.0);
        assert_eq!(
            stability_score(&score(0.6, 0.5, 0.1, 0.7)),
            stability_score(&score(0.6, 0.5, 0.9, 0.7))
        );
        // Defaults 0.25 / 0.15 (renormalised 0.625 / 0.375) under 1 − 0.2, P4 at 0.2.
        let s = stability_score(&score(0.8, 0.4, 0.0, 0.5));
        assert!(
            (s - (0.8 * (0.625 * 0.8 + 0.375 * 0.4) + 0.2 * 0.5)).abs() < 1e-12,
            "{s}"
        );
        assert_eq!(stability_score(&score(f64::NAN, 0.0, 0.0, 0.0)), 0.0);
    }
}
