//! Honest refusals (not in the paper): when a plan returns no grasp, which criterion refused
//! and why, in words a robot operator can act on.

use super::DropReason;
use super::{Grasp, PlannerConfig, Refusal, RefusalReason};
use std::collections::BTreeMap;

/// Why nothing is returned: P3 below the floor when grasps were found, P4 when it dropped
/// candidates that had passed every earlier check, else no candidate at all.
pub(crate) fn refusal(
    dropped: &BTreeMap<String, usize>,
    best_below_floor: Option<&Grasp>,
    config: &PlannerConfig,
    task_plan: bool,
) -> Refusal {
    let what = if task_plan {
        "task-suitable grasp"
    } else {
        "grasp"
    };
    let counts = dropped
        .iter()
        .map(|(k, v)| format!("{k}: {v}"))
        .collect::<Vec<_>>()
        .join(", ");
    if let Some(best) = best_below_floor {
        return Refusal {
            reason: RefusalReason::P3BelowFloor,
            message: format!(
                "no {what} found: the best grasp has P3 = {:.3}, below the floor {:.2} (dropped: {counts})",
                best.score.p3, config.p3_floor
            ),
        };
    }
    let cannot_hold = dropped
        .get(DropReason::CannotHold.key())
        .copied()
        .unwrap_or(0);
    if cannot_hold > 0 {
        Refusal {
            reason: RefusalReason::P4CannotHold,
            message: format!(
                "no {what} found: at {cannot_hold} candidates inside the friction cone the pads cannot hold the object's weight (P4 = 0) (dropped: {counts})"
            ),
        }
    } else {
        Refusal {
            reason: RefusalReason::NoCandidate,
            message: format!("no {what} found: every candidate failed a check (dropped: {counts})"),
        }
    }
}
