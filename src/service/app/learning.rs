//! Outcomes that teach, on the service: the durable outcome store, the calibrator that gives
//! every returned grasp its success probability (a task grasp's, a sequence's, and the hold
//! probability of a grasp offered as not task-suitable), and the exemplar proposals an admin
//! decides.
//! The core lives in `crate::outcomes`; this file holds the locks and the service's errors.
//!
//! Where outcomes are stored follows the state store: with the directory store, under
//! `outcomes_dir` as before; with a fleet's database, as rows there (so every replica
//! counts and calibrates from every replica's reports, and they survive a replica's loss),
//! opened once the database is loaded. Exemplar proposals stay under each replica's
//! `outcomes_dir` either way (their approve/reject states have no table yet).

use super::App;
use crate::outcomes::{
    CalibrationFile, CalibrationSample, Calibrator, GraspScore, HoldSample, OutcomeError,
    OutcomeKey, OutcomeRecord, OutcomeStore, PlanCalibration, Proposal, ProposalStatus,
    ProposalStore, SuccessEstimate, CALIBRATION_FILE,
};
use crate::service::errors::ServiceError;
use crate::service::sessions::lock;
use crate::store::StateStore;
use crate::task_model::Exemplar;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// The outcome store, the proposals and the calibrator, behind one lock.
#[derive(Debug)]
pub struct Learning {
    /// Every stored outcome.
    pub store: OutcomeStore,
    /// Exemplar proposals.
    pub proposals: ProposalStore,
    /// Prior plus real reports.
    pub calibrator: Calibrator,
}

impl Learning {
    /// Opens the stores under `outcomes_dir` and the prior in `models_dir`, and feeds every
    /// real stored outcome to the calibrator.
    pub fn open(outcomes_dir: &Path, models_dir: &Path) -> Result<Self, OutcomeError> {
        let store = OutcomeStore::open(outcomes_dir)?;
        if store.was_reconciled() {
            tracing::info!(dir = %outcomes_dir.display(), "outcome index recounted from the records");
        }
        Self::with_store(store, outcomes_dir, models_dir)
    }

    /// [`Learning::open`] with the records in a shared state store (a fleet's database).
    pub fn open_shared(
        state: Arc<dyn StateStore>,
        outcomes_dir: &Path,
        models_dir: &Path,
    ) -> Result<Self, OutcomeError> {
        let store = OutcomeStore::open_shared(state)?;
        Self::with_store(store, outcomes_dir, models_dir)
    }

    fn with_store(
        store: OutcomeStore,
        outcomes_dir: &Path,
        models_dir: &Path,
    ) -> Result<Self, OutcomeError> {
        let proposals = ProposalStore::open(&outcomes_dir.join("proposals"))?;
        let prior = CalibrationFile::load(&models_dir.join(CALIBRATION_FILE))?;
        if prior.is_none() {
            tracing::warn!("no {CALIBRATION_FILE} in the model store: success probabilities rest on reported outcomes only");
        }
        if prior.as_ref().is_some_and(|p| p.hold_samples.is_empty()) {
            tracing::warn!("{CALIBRATION_FILE} has no hold samples (written before the hold calibration): a not-task-suitable grasp's hold probability rests on reported outcomes only");
        }
        let mut calibrator = Calibrator::new(prior);
        for r in store.records().iter().filter(|r| !r.synthetic) {
            teach(&mut calibrator, r);
        }
        Ok(Learning {
            store,
            proposals,
            calibrator,
        })
    }
}

/// The learning state once opened, or why it is not (yet: a database store's outcomes are
/// opened with its models, which may come after start).
#[derive(Debug, Default)]
pub struct LearningSlot {
    cell: std::sync::OnceLock<Mutex<Learning>>,
    error: Mutex<Option<String>>,
}

impl LearningSlot {
    /// Installs `opened`, or records why it failed; returns whether learning is open.
    pub(crate) fn install(&self, opened: Result<Learning, OutcomeError>, at: &str) -> bool {
        match opened {
            Ok(learning) => {
                crate::service::metrics::register_stored_outcomes(&learning.store);
                let _ = self.cell.set(Mutex::new(learning));
            }
            Err(err) => {
                tracing::error!(outcomes = at, error = %err, "cannot open the outcome store");
                *lock(&self.error) = Some(err.to_string());
            }
        }
        self.is_open()
    }

    /// Not open yet, and why.
    pub(crate) fn wait_for(&self, why: &str) {
        *lock(&self.error) = Some(why.to_string());
    }

    /// True once open.
    pub(crate) fn is_open(&self) -> bool {
        self.cell.get().is_some()
    }

    /// Why it is not open.
    pub(crate) fn error(&self) -> String {
        lock(&self.error)
            .clone()
            .unwrap_or_else(|| "not opened".into())
    }
}

/// Adds a real record to both calibrations: its success to its key's, its hold verdict (when
/// the record has the stability it was planned with) to its class's.
fn teach(calibrator: &mut Calibrator, r: &OutcomeRecord) {
    calibrator.report(
        &calibration_key(&r.key.class, &r.key.task),
        r.key.model_version,
        CalibrationSample {
            score: r.score,
            success: r.success(),
        },
    );
    if let Some(stability) = r.stability {
        calibrator.report_hold(
            &r.key.class,
            HoldSample {
                stability,
                held: r.held,
            },
        );
    }
}

/// `class/task` (or `class/a>b` for a sequence).
pub fn calibration_key(class: &str, task: &str) -> String {
    crate::outcomes::calibration_key(class, task)
}

impl App {
    pub(crate) fn learning(&self) -> Result<std::sync::MutexGuard<'_, Learning>, ServiceError> {
        match self.learning.cell.get() {
            Some(l) => Ok(lock(l)),
            None => Err(ServiceError::Unavailable(format!(
                "the outcome store is not open: {}",
                self.learning.error()
            ))),
        }
    }

    /// Counts and calibrates with an outcome another replica committed to the database
    /// (its notification, or a catch-up). Returns whether it was new here.
    pub(crate) fn take_in_outcome(&self, record: OutcomeRecord) -> Result<bool, ServiceError> {
        let mut learning = self.learning()?;
        let key = record.key.clone();
        if !learning.store.take_in(record.clone()) {
            return Ok(false);
        }
        // Synthetic outcomes are counted, never learned from, whichever replica took them.
        if !record.synthetic {
            teach(&mut learning.calibrator, &record);
        }
        if let Some(counts) = learning.store.counts().get(&key) {
            crate::service::metrics::stored_outcomes(&key, counts);
        }
        Ok(true)
    }

    /// The success probability of each returned grasp of `plan` (see
    /// `Calibrator::estimate_grasps`).
    pub fn success_estimates(
        &self,
        plan: &PlanCalibration<'_>,
        grasps: &[GraspScore],
    ) -> Result<Vec<SuccessEstimate>, ServiceError> {
        Ok(self.learning()?.calibrator.estimate_grasps(plan, grasps))
    }

    /// The probability that a grasp of `class` with this score holds (the class's hold
    /// calibration on its stability part): what a grasp offered as not task-suitable carries.
    pub fn hold_estimate(
        &self,
        class: &str,
        score: &crate::grasp::Score,
    ) -> Result<SuccessEstimate, ServiceError> {
        Ok(self
            .learning()?
            .calibrator
            .estimate_hold(class, crate::outcomes::stability_score(score)))
    }

    /// Stores an outcome durably; a real one updates the calibration, and may propose its
    /// contacts as an exemplar. Returns the record's and the proposal's ids.
    pub(crate) fn store_outcome(
        &self,
        record: OutcomeRecord,
        propose: bool,
    ) -> Result<(String, Option<String>), ServiceError> {
        if propose && (record.synthetic || !record.success()) {
            return Err(ServiceError::InvalidArgument(
                "propose_exemplar needs a real outcome (synthetic false) with held and task_met"
                    .into(),
            ));
        }
        if propose && record.key.task.contains('>') {
            return Err(ServiceError::InvalidArgument(
                "a task sequence's grasp cannot be proposed as one task's exemplar; plan the single task".into(),
            ));
        }
        let mut learning = self.learning()?;
        learning
            .store
            .append(record.clone())
            .map_err(outcome_error)?;
        if !record.synthetic {
            teach(&mut learning.calibrator, &record);
        }
        let proposal_id = if propose {
            let exemplar = Exemplar {
                id: String::new(),
                class: record.key.class.clone(),
                task: record.key.task.clone(),
                keypoints: record
                    .keypoints_m
                    .iter()
                    .map(|(k, p)| (k.clone(), crate::geometry::Point3::new(p[0], p[1], p[2])))
                    .collect(),
                grasp_points: record
                    .contacts_m
                    .iter()
                    .map(|p| crate::geometry::Point3::new(p[0], p[1], p[2]))
                    .collect(),
                surface_points: None,
            };
            let proposal = Proposal {
                id: crate::outcomes::new_id(),
                outcome_id: record.id.clone(),
                exemplar,
                score: record.score,
                status: ProposalStatus::Pending,
                proposed_unix_s: crate::outcomes::unix_now_s(),
                decided_unix_s: None,
                approved_as: None,
            };
            let id = proposal.id.clone();
            learning.proposals.add(proposal).map_err(outcome_error)?;
            Some(id)
        } else {
            None
        };
        Ok((record.id, proposal_id))
    }

    /// Every proposal.
    pub fn proposals(&self) -> Result<Vec<Proposal>, ServiceError> {
        Ok(self.learning()?.proposals.list())
    }

    /// Approves a pending proposal: its exemplar is added and the model retrained exactly as
    /// an upload is; the proposal then records the new exemplar and model version.
    pub async fn approve_proposal(self: &Arc<Self>, id: &str) -> Result<Proposal, ServiceError> {
        let exemplar = self
            .learning()?
            .proposals
            .pending(id)
            .map_err(outcome_error)?
            .exemplar
            .clone();
        let added = self.add_exemplar(exemplar).await?;
        self.learning()?
            .proposals
            .decide(
                id,
                ProposalStatus::Approved,
                Some((added.exemplar_id, added.model.version)),
            )
            .map_err(outcome_error)
    }

    /// Rejects a pending proposal (kept, never used).
    pub fn reject_proposal(&self, id: &str) -> Result<Proposal, ServiceError> {
        self.learning()?
            .proposals
            .decide(id, ProposalStatus::Rejected, None)
            .map_err(outcome_error)
    }

    /// Outcome counts per key, from the durable store.
    pub fn stored_outcome_counts(
        &self,
    ) -> Result<Vec<(OutcomeKey, crate::outcomes::OutcomeCounts)>, ServiceError> {
        Ok(self
            .learning()?
            .store
            .counts()
            .iter()
            .map(|(k, c)| (k.clone(), *c))
            .collect())
    }
}

/// The service status of an outcome error.
pub fn outcome_error(err: OutcomeError) -> ServiceError {
    match err {
        OutcomeError::Store(e) => e.into(),
        OutcomeError::Invalid(m) => ServiceError::InvalidArgument(m),
        e @ OutcomeError::NotFound(_) => ServiceError::NotFound(e.to_string()),
        e @ OutcomeError::NotPending { .. } => ServiceError::FailedPrecondition(e.to_string()),
    }
}

/// One (class, task)'s calibration as the dashboard shows it.
#[derive(Debug, Clone)]
pub struct CalibrationView {
    /// `class/task`.
    pub key: String,
    /// The model version whose reports count.
    pub model_version: u64,
    /// Simulated samples.
    pub sim_samples: usize,
    /// Real reported samples of that version.
    pub reported_samples: usize,
    /// Held-out ECE (10 bins) of its samples split in two, if there are enough.
    pub held_out_ece: Option<f64>,
}

impl App {
    /// Every loaded (class, task)'s calibration.
    pub fn calibration_views(&self) -> Result<Vec<CalibrationView>, ServiceError> {
        let rows = self.models()?.rows();
        let learning = self.learning()?;
        Ok(rows
            .iter()
            .map(|row| {
                let key = calibration_key(&row.class, &row.task);
                let samples = learning.calibrator.samples(&key, row.version);
                let prior = learning.calibrator.prior().get(&key).map_or(0, Vec::len);
                let held = held_out(&key, samples);
                CalibrationView {
                    model_version: row.version,
                    sim_samples: prior,
                    reported_samples: learning
                        .calibrator
                        .reported()
                        .get(&(key.clone(), row.version))
                        .map_or(0, Vec::len),
                    held_out_ece: crate::outcomes::expected_calibration_error(
                        &held,
                        crate::outcomes::RELIABILITY_BINS,
                    ),
                    key,
                }
            })
            .collect())
    }

    /// The reliability diagram (PNG) of one (class, task)'s calibration on the current model
    /// version: its prior and reported samples split in two, fitted on one half, judged on
    /// the other.
    pub fn reliability_png(&self, class: &str, task: &str) -> Result<Vec<u8>, ServiceError> {
        let row = self.model(class, task)?;
        let key = calibration_key(&row.class, &row.task);
        let samples = self.learning()?.calibrator.samples(&key, row.version);
        if samples.len() < 2 {
            return Err(ServiceError::NotFound(format!(
                "{key} has {} calibration samples: too few for a reliability diagram",
                samples.len()
            )));
        }
        let bins = crate::outcomes::reliability_bins(
            &held_out(&key, samples),
            crate::outcomes::RELIABILITY_BINS,
        );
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
