//! Outcomes that teach (not in the paper): execution feedback made durable, turned into a
//! calibrated success probability, and, with an admin's approval, into new exemplars.
//!
//! - [`store`]: every reported outcome as one JSON file, written with the model store's
//!   atomic discipline (temporary file, fsync, rename, directory fsync), and an index of
//!   counts per (class, task, model version) that is reconciled with the files at start.
//! - [`calibration`]: isotonic regression of outcome (held and task met) on the grasp score,
//!   per (class, task), and of held on the stability score, per class, fitted on the
//!   simulated evaluation's trials (the prior shipped in `models/calibration.json`);
//!   [`calibrator`] adds real reported outcomes and gives every returned grasp its
//!   probability: task grasps, sequences (the product of their tasks) and the grasp offered
//!   as not task-suitable (held only). Synthetic outcomes are counted and never learned from.
//! - [`reliability`]: the held-out reliability of a calibration, its expected calibration
//!   error and its diagram.
//! - [`proposals`]: a real success may propose its contacts as an exemplar; an admin
//!   approves (which retrains as an upload does) or rejects it.
//!
//! The paper plans open loop; the score of eq. 2 is a ranking, not a probability. Isotonic
//! regression is chosen over Platt scaling because it assumes only that success does not
//! fall as the score rises, which is what the planner's ranking promises.

pub mod calibration;
pub mod calibrator;
pub mod proposals;
pub mod reliability;
pub mod store;

pub use calibration::{
    expected_calibration_error, stability_score, CalibrationFile, CalibrationSample, HoldSample,
    IsotonicFit, CALIBRATION_FILE,
};
pub use calibrator::{
    calibration_key, task_alone_score, Calibrator, GraspScore, PlanCalibration, SequencePart,
    SuccessEstimate, SuccessEvent, SEQUENCE_OWN_MIN,
};
pub use proposals::{Proposal, ProposalStatus, ProposalStore};
pub use reliability::{
    held_out_predictions, reliability_bins, reliability_png, ReliabilityBin, RELIABILITY_BINS,
};
pub use store::{OutcomeCounts, OutcomeKey, OutcomeRecord, OutcomeStore};

use crate::store::StoreError;

/// Why an outcome, calibration or proposal operation failed.
#[derive(Debug, thiserror::Error)]
pub enum OutcomeError {
    /// Reading or writing a file failed.
    #[error("outcome store: {0}")]
    Store(#[from] StoreError),
    /// The content is not acceptable (a bad score, an empty key, a malformed file).
    #[error("{0}")]
    Invalid(String),
    /// No such proposal.
    #[error("no proposal with id {0:?}")]
    NotFound(String),
    /// The proposal is not pending (already approved or rejected).
    #[error("proposal {id:?} is already {status}")]
    NotPending {
        /// The proposal.
        id: String,
        /// Its status.
        status: String,
    },
}

/// 128 random bits as hex: ids of outcome records and proposals.
pub fn new_id() -> String {
    format!("{:032x}", rand::random::<u128>())
}

/// Seconds since the Unix epoch (0 if the clock is before it).
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Reads every `*.json` file of `dir` (hidden files, such as a writer's temporaries, are
/// skipped), parsed as `T`; a missing directory is empty.
pub(crate) fn read_json_dir<T: serde::de::DeserializeOwned>(
    dir: &std::path::Path,
) -> Result<Vec<T>, OutcomeError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => {
            return Err(StoreError::Io {
                path: dir.to_path_buf(),
                action: "list",
                source,
            }
            .into())
        }
    };
    let mut paths: Vec<_> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && !p
                    .file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with('.'))
        })
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|path| {
            let bytes = std::fs::read(path).map_err(|source| StoreError::Io {
                path: path.clone(),
                action: "read",
                source,
            })?;
            serde_json::from_slice(&bytes).map_err(|e| {
                OutcomeError::Invalid(format!("{}: not a valid record: {e}", path.display()))
            })
        })
        .collect()
}

/// Serialises `value` and writes it atomically to `path`, creating its directory.
pub(crate) fn write_json<T: serde::Serialize>(
    path: &std::path::Path,
    value: &T,
) -> Result<(), OutcomeError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| StoreError::Io {
            path: dir.to_path_buf(),
            action: "create directory",
            source,
        })?;
    }
    let bytes = serde_json::to_vec_pretty(value).map_err(|e| StoreError::Serialise {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    crate::store::write_atomic(path, &bytes)?;
    Ok(())
}
