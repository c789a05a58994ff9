//! Exemplar proposals: a real outcome that held and met its task may propose the grasp's
//! contacts as a new exemplar of its (class, task). Proposals wait, one JSON file each under
//! `proposals/` (written atomically), until an admin approves or rejects them; nothing
//! changes a model before approval, and approval goes through the same path as an upload.

use super::{read_json_dir, write_json, OutcomeError};
use crate::task_model::Exemplar;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Where a proposal stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProposalStatus {
    /// Waiting for an admin.
    Pending,
    /// Approved: the exemplar was added and the model retrained.
    Approved,
    /// Rejected: kept for the record, never used.
    Rejected,
}

impl ProposalStatus {
    /// The word on the wire.
    pub fn key(&self) -> &'static str {
        match self {
            ProposalStatus::Pending => "pending",
            ProposalStatus::Approved => "approved",
            ProposalStatus::Rejected => "rejected",
        }
    }
}

/// One proposal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Proposal {
    /// Random id (32 hex digits).
    pub id: String,
    /// The outcome it came from.
    pub outcome_id: String,
    /// The exemplar it would add (contacts as grasp points, the plan's keypoints).
    pub exemplar: Exemplar,
    /// The grasp's score when planned.
    pub score: f64,
    /// Where it stands.
    pub status: ProposalStatus,
    /// When proposed, seconds since the Unix epoch.
    pub proposed_unix_s: f64,
    /// When decided, if it was.
    pub decided_unix_s: Option<f64>,
    /// The exemplar id and model version the approval produced.
    pub approved_as: Option<(String, u64)>,
}

/// Every proposal, in memory and on disk.
#[derive(Debug)]
pub struct ProposalStore {
    dir: PathBuf,
    proposals: BTreeMap<String, Proposal>,
}

impl ProposalStore {
    /// Opens (or creates) the store of proposals under `dir`.
    pub fn open(dir: &Path) -> Result<Self, OutcomeError> {
        let list: Vec<Proposal> = read_json_dir(dir)?;
        Ok(ProposalStore {
            dir: dir.to_path_buf(),
            proposals: list.into_iter().map(|p| (p.id.clone(), p)).collect(),
        })
    }

    fn path(&self, id: &str) -> PathBuf {
        self.dir.join(format!("{id}.json"))
    }

    /// Stores a new pending proposal.
    pub fn add(&mut self, proposal: Proposal) -> Result<(), OutcomeError> {
        crate::store::validate_name(&proposal.id)?;
        write_json(&self.path(&proposal.id), &proposal)?;
        self.proposals.insert(proposal.id.clone(), proposal);
        Ok(())
    }

    /// Every proposal, by id.
    pub fn list(&self) -> Vec<Proposal> {
        self.proposals.values().cloned().collect()
    }

    /// One pending proposal, or why it cannot be decided.
    pub fn pending(&self, id: &str) -> Result<&Proposal, OutcomeError> {
        let p = self
            .proposals
            .get(id)
            .ok_or_else(|| OutcomeError::NotFound(id.to_string()))?;
        if p.status != ProposalStatus::Pending {
            return Err(OutcomeError::NotPending {
                id: id.to_string(),
                status: p.status.key().to_string(),
            });
        }
        Ok(p)
    }

    /// Records a decision durably.
    pub fn decide(
        &mut self,
        id: &str,
        status: ProposalStatus,
        approved_as: Option<(String, u64)>,
    ) -> Result<Proposal, OutcomeError> {
        let mut p = self.pending(id)?.clone();
        p.status = status;
        p.decided_unix_s = Some(super::unix_now_s());
        p.approved_as = approved_as;
        write_json(&self.path(id), &p)?;
        self.proposals.insert(id.to_string(), p.clone());
        Ok(p)
    }
}
