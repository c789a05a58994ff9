//! The durable outcome store: `records/<id>.json` per outcome and `index.json` with the counts
//! per (class, task, model version). Each file is replaced atomically (`store::write_atomic`):
//! a crash leaves the old file or the new one. The record is written before the index, so a
//! crash between the two leaves an index behind its records, which [`OutcomeStore::open`]
//! recounts from the records and rewrites: the records are the truth, the index a summary
//! for people and dashboards.
//!
//! With a shared state store (a fleet's database, [`OutcomeStore::open_shared`]) the records
//! are rows there instead, written durably (committed) before they are counted, so every
//! replica reads them and they outlive the replica that took them; the counts are kept in
//! memory only, and [`OutcomeStore::take_in`] adds the records other replicas commit.

use super::{read_json_dir, write_json, OutcomeError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What outcomes are counted under: the class, the task (a sequence's tasks joined by `>`)
/// and the version of the model that planned the grasp.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct OutcomeKey {
    /// Object class.
    pub class: String,
    /// Task, or sequence name.
    pub task: String,
    /// `"<class>/<task>"` of the model that scored (after borrowing), `+`-joined for a
    /// sequence.
    pub model_id: String,
    /// Its version (the first task's for a sequence).
    pub model_version: u64,
}

impl OutcomeKey {
    /// `class/task@version`, the label on metrics and the dashboard.
    pub fn label(&self) -> String {
        format!("{}/{}@{}", self.class, self.task, self.model_version)
    }
}

/// One executed grasp's outcome, as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutcomeRecord {
    /// Random id (32 hex digits), the file's name.
    pub id: String,
    /// What it is counted under.
    pub key: OutcomeKey,
    /// The plan it came from.
    pub plan_id: String,
    /// Rank of the executed grasp.
    pub grasp_rank: u32,
    /// The grasp's score (eq. 2 total) when planned: the success calibration's input.
    pub score: f64,
    /// Its stability part (`outcomes::stability_score`) when planned: the hold calibration's
    /// input. Absent from records stored before the hold calibration (they do not teach it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stability: Option<f64>,
    /// The success probability the server gave the grasp when it planned it.
    pub predicted_success: f64,
    /// The object stayed in the hand.
    pub held: bool,
    /// The task could be done.
    pub task_met: bool,
    /// Made up by a tool, not executed by a robot: counted, never learned from.
    pub synthetic: bool,
    /// The operator's note.
    pub note: String,
    /// When it was reported, seconds since the Unix epoch.
    pub reported_unix_s: f64,
    /// The grasp's contacts, world frame, metres (what a proposal would store).
    pub contacts_m: Vec<[f64; 3]>,
    /// The keypoints the plan used, world frame, metres.
    pub keypoints_m: BTreeMap<String, [f64; 3]>,
}

impl OutcomeRecord {
    /// The record as a state store keeps it (pretty JSON, as the directory writes it).
    pub fn to_doc(&self) -> Result<crate::store::OutcomeDoc, OutcomeError> {
        let mut text = serde_json::to_vec_pretty(self)
            .map_err(|e| OutcomeError::Invalid(format!("outcome {}: {e}", self.id)))?;
        text.push(b'\n');
        Ok(crate::store::OutcomeDoc {
            id: self.id.clone(),
            reported_unix_s: self.reported_unix_s,
            text,
        })
    }

    /// A record read back from a state store.
    pub fn from_doc(doc: &crate::store::OutcomeDoc) -> Result<Self, OutcomeError> {
        serde_json::from_slice(&doc.text)
            .map_err(|e| OutcomeError::Invalid(format!("stored outcome {}: {e}", doc.id)))
    }

    /// Held and task met: the event whose probability is calibrated.
    pub fn success(&self) -> bool {
        self.held && self.task_met
    }
}

/// Counts of one key.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutcomeCounts {
    /// Real outcomes (synthetic excluded).
    pub reported: u64,
    /// Of which held.
    pub held: u64,
    /// Of which the task was met.
    pub task_met: u64,
    /// Of which both (a success).
    pub success: u64,
    /// Synthetic outcomes, counted apart.
    pub synthetic: u64,
}

impl OutcomeCounts {
    fn add(&mut self, r: &OutcomeRecord) {
        if r.synthetic {
            self.synthetic += 1;
        } else {
            self.reported += 1;
            self.held += u64::from(r.held);
            self.task_met += u64::from(r.task_met);
            self.success += u64::from(r.success());
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Index {
    format: String,
    counts: Vec<(OutcomeKey, OutcomeCounts)>,
}

const INDEX_FORMAT: &str = "keygrasp-outcomes/1";

/// Every stored outcome, in memory and on disk.
#[derive(Debug)]
pub struct OutcomeStore {
    dir: PathBuf,
    records: Vec<OutcomeRecord>,
    counts: BTreeMap<OutcomeKey, OutcomeCounts>,
    reconciled: bool,
    /// The fleet's store the records go to, instead of `dir`.
    shared: Option<std::sync::Arc<dyn crate::store::StateStore>>,
}

impl OutcomeStore {
    /// Opens (or creates) the store under `dir`: reads every record, recounts, and rewrites
    /// the index if it disagrees with the records.
    pub fn open(dir: &Path) -> Result<Self, OutcomeError> {
        let mut records: Vec<OutcomeRecord> = read_json_dir(&dir.join("records"))?;
        records.sort_by(|a, b| a.reported_unix_s.total_cmp(&b.reported_unix_s));
        let mut counts: BTreeMap<OutcomeKey, OutcomeCounts> = BTreeMap::new();
        for r in &records {
            counts.entry(r.key.clone()).or_default().add(r);
        }
        let index_path = dir.join("index.json");
        let on_disk: Option<Index> = std::fs::read(&index_path)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok());
        let index = Index {
            format: INDEX_FORMAT.into(),
            counts: counts.iter().map(|(k, c)| (k.clone(), *c)).collect(),
        };
        let reconciled = on_disk.as_ref() != Some(&index);
        if reconciled {
            write_json(&index_path, &index)?;
        }
        Ok(OutcomeStore {
            dir: dir.to_path_buf(),
            records,
            counts,
            reconciled,
            shared: None,
        })
    }

    /// Opens the records a shared state store holds (a fleet's database): appends go there.
    pub fn open_shared(
        state: std::sync::Arc<dyn crate::store::StateStore>,
    ) -> Result<Self, OutcomeError> {
        let mut records = state
            .outcomes()?
            .iter()
            .map(OutcomeRecord::from_doc)
            .collect::<Result<Vec<_>, _>>()?;
        records.sort_by(|a, b| a.reported_unix_s.total_cmp(&b.reported_unix_s));
        let mut counts: BTreeMap<OutcomeKey, OutcomeCounts> = BTreeMap::new();
        for r in &records {
            counts.entry(r.key.clone()).or_default().add(r);
        }
        Ok(OutcomeStore {
            dir: PathBuf::from(state.location()),
            records,
            counts,
            reconciled: false,
            shared: Some(state),
        })
    }

    /// Counts a record another replica committed to the shared store; false if it is
    /// already here (our own, or announced twice).
    pub fn take_in(&mut self, record: OutcomeRecord) -> bool {
        if self.get(&record.id).is_some() {
            return false;
        }
        self.counts
            .entry(record.key.clone())
            .or_default()
            .add(&record);
        self.records.push(record);
        true
    }

    /// True when [`OutcomeStore::open`] found the index out of step with the records (or
    /// missing) and rewrote it.
    pub fn was_reconciled(&self) -> bool {
        self.reconciled
    }

    /// The store's directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Stores an outcome durably (record, then index) and counts it.
    pub fn append(&mut self, record: OutcomeRecord) -> Result<(), OutcomeError> {
        if !(record.score.is_finite() && (0.0..=1.0).contains(&record.score)) {
            return Err(OutcomeError::Invalid(format!(
                "outcome score {} is not in [0, 1]",
                record.score
            )));
        }
        crate::store::validate_name(&record.id)?;
        if let Some(state) = &self.shared {
            // Committed before it is counted: an outcome acknowledged is in the database.
            state.append_outcome(&record.to_doc()?)?;
            self.counts
                .entry(record.key.clone())
                .or_default()
                .add(&record);
            self.records.push(record);
            return Ok(());
        }
        write_json(
            &self.dir.join("records").join(format!("{}.json", record.id)),
            &record,
        )?;
        let mut counts = self.counts.clone();
        counts.entry(record.key.clone()).or_default().add(&record);
        let index = Index {
            format: INDEX_FORMAT.into(),
            counts: counts.iter().map(|(k, c)| (k.clone(), *c)).collect(),
        };
        // The record is durable; an index write that fails is recounted at the next start.
        if let Err(err) = write_json(&self.dir.join("index.json"), &index) {
            tracing::warn!(error = %err, "outcome index not rewritten; it is recounted at start");
        }
        self.counts = counts;
        self.records.push(record);
        Ok(())
    }

    /// Counts per key.
    pub fn counts(&self) -> &BTreeMap<OutcomeKey, OutcomeCounts> {
        &self.counts
    }

    /// Every record, oldest first.
    pub fn records(&self) -> &[OutcomeRecord] {
        &self.records
    }

    /// Expected calibration error (10 bins) of the probabilities given, against the real
    /// outcomes of `key`; `None` without real outcomes.
    pub fn calibration_error(&self, key: &OutcomeKey) -> Option<f64> {
        let pairs: Vec<(f64, bool)> = self
            .records
            .iter()
            .filter(|r| !r.synthetic && &r.key == key)
            .map(|r| (r.predicted_success, r.success()))
            .collect();
        super::expected_calibration_error(&pairs, 10)
    }

    /// The record with this id.
    pub fn get(&self, id: &str) -> Option<&OutcomeRecord> {
        self.records.iter().find(|r| r.id == id)
    }
}
