//! The hold calibration as the dashboard and `GET /v1/calibration` show it: per class, the
//! simulated and reported samples behind it and its held-out reliability (the success
//! calibration's views are in `learning`).

use super::learning::outcome_error;
use super::App;
use crate::outcomes::{expected_calibration_error, CalibrationSample, RELIABILITY_BINS};
use crate::service::errors::ServiceError;
use std::collections::BTreeSet;

/// One class's hold calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct HoldCalibrationView {
    /// The class.
    pub class: String,
    /// Simulated samples (every judged grasp of the evaluation).
    pub sim_samples: usize,
    /// Real reported samples (every task and model version).
    pub reported_samples: usize,
    /// Held-out ECE (10 bins) of its samples split in two, if there are enough.
    pub held_out_ece: Option<f64>,
}

impl App {
    /// The hold calibration of every class with a model or a hold sample.
    pub fn hold_calibration_views(&self) -> Result<Vec<HoldCalibrationView>, ServiceError> {
        let rows = self.models()?.rows();
        let learning = self.learning()?;
        let c = &learning.calibrator;
        let classes: BTreeSet<String> = rows
            .iter()
            .map(|r| r.class.clone())
            .chain(c.hold_prior().keys().cloned())
            .chain(c.hold_reported().keys().cloned())
            .collect();
        Ok(classes
            .into_iter()
            .map(|class| HoldCalibrationView {
                sim_samples: c.hold_prior().get(&class).map_or(0, Vec::len),
                reported_samples: c.hold_reported().get(&class).map_or(0, Vec::len),
                held_out_ece: expected_calibration_error(
                    &held_out(&class, c.hold_samples(&class)),
                    RELIABILITY_BINS,
                ),
                class,
            })
            .collect())
    }

    /// The reliability diagram (PNG) of one class's hold calibration: its prior and reported
    /// samples split in two, fitted on one half, judged on the other.
    pub fn hold_reliability_png(&self, class: &str) -> Result<Vec<u8>, ServiceError> {
        crate::service::api::check_len("class", class, crate::service::api::MAX_NAME_LEN)?;
        let samples = self.learning()?.calibrator.hold_samples(class);
        if samples.len() < 2 {
            return Err(ServiceError::NotFound(format!(
                "class {} has {} hold calibration samples: too few for a reliability diagram",
                crate::service::api::echo(class),
                samples.len()
            )));
        }
        let bins = crate::outcomes::reliability_bins(&held_out(class, samples), RELIABILITY_BINS);
        crate::outcomes::reliability_png(&bins, 320).map_err(outcome_error)
    }
}

fn held_out(key: &str, samples: Vec<CalibrationSample>) -> Vec<(f64, bool)> {
    let mut map = std::collections::BTreeMap::new();
    map.insert(key.to_string(), samples);
    crate::outcomes::held_out_predictions(&map)
        .into_iter()
        .map(|(_, p, s)| (p, s))
        .collect()
}
