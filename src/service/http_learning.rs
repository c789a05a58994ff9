//! The REST side of outcomes that teach: exemplar proposals (list, approve, reject, with the
//! admin token), stored outcome counts, the calibrations behind every grasp's probability
//! (success per model, hold per class) and their reliability diagrams. Like the rest of `http`, each handler converts and calls one `App` method.

use super::app::App;
use super::errors::ServiceError;
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use axum::Json;
use std::sync::Arc;

fn proposal_json(p: &crate::outcomes::Proposal) -> serde_json::Value {
    serde_json::json!({
        "id": p.id,
        "outcome_id": p.outcome_id,
        "status": p.status.key(),
        "class": p.exemplar.class,
        "task": p.exemplar.task,
        "score": p.score,
        "grasp_points": p.exemplar.grasp_points.iter().map(|q| [q.x, q.y, q.z]).collect::<Vec<_>>(),
        "keypoints": p.exemplar.keypoints.iter().map(|(k, q)| (k.clone(), [q.x, q.y, q.z])).collect::<std::collections::BTreeMap<_, _>>(),
        "proposed_unix_s": p.proposed_unix_s,
        "decided_unix_s": p.decided_unix_s,
        "exemplar_id": p.approved_as.as_ref().map(|a| a.0.clone()),
        "model_version": p.approved_as.as_ref().map(|a| a.1),
    })
}

/// `GET /v1/proposals` (admin).
pub async fn list_proposals(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
) -> Result<Json<serde_json::Value>, ServiceError> {
    super::http::require_admin(&app, &headers)?;
    let list: Vec<serde_json::Value> = app.proposals()?.iter().map(proposal_json).collect();
    Ok(Json(serde_json::json!({ "proposals": list })))
}

/// `POST /v1/proposals/{id}/approve` (admin): adds the exemplar and retrains.
pub async fn approve_proposal(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    Path(id): Path<String>,
) -> Result<Json<serde_json::Value>, ServiceError> {
    super::http::require_admin(&app, &headers)?;
    crate::service::api::check_len("proposal id", &id, crate::service::api::MAX_ID_LEN)?;
    let p = app.approve_proposal(&id).await?;
    Ok(Json(proposal_json(&p)))
}

/// `POST /v1/proposals/{id}/reject` (admin).
pub async fn reject_proposal(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    Path(id): Path<String>,
) -> Result<Json<serde_json::Value>, ServiceError> {
    super::http::require_admin(&app, &headers)?;
    crate::service::api::check_len("proposal id", &id, crate::service::api::MAX_ID_LEN)?;
    let p = app.reject_proposal(&id)?;
    Ok(Json(proposal_json(&p)))
}

/// `GET /v1/outcomes`: stored outcome counts per (class, task, model version).
pub async fn list_outcomes(
    State(app): State<Arc<App>>,
) -> Result<Json<serde_json::Value>, ServiceError> {
    let rows: Vec<serde_json::Value> = app
        .stored_outcome_counts()?
        .iter()
        .map(|(k, c)| {
            serde_json::json!({
                "class": k.class,
                "task": k.task,
                "model_id": k.model_id,
                "model_version": k.model_version,
                "reported": c.reported,
                "held": c.held,
                "task_met": c.task_met,
                "success": c.success,
                "synthetic": c.synthetic,
            })
        })
        .collect();
    Ok(Json(serde_json::json!({ "outcomes": rows })))
}

/// `GET /v1/calibration/{class}/{task}/reliability.png`.
pub async fn reliability_png(
    State(app): State<Arc<App>>,
    Path((class, task)): Path<(String, String)>,
) -> Result<Response, ServiceError> {
    let png = app.reliability_png(&class, &task)?;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

/// `GET /v1/hold-calibration/{class}/reliability.png`.
pub async fn hold_reliability_png(
    State(app): State<Arc<App>>,
    Path(class): Path<String>,
) -> Result<Response, ServiceError> {
    let png = app.hold_reliability_png(&class)?;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

/// `GET /v1/calibration`: what stands behind every grasp's probability.
pub async fn calibration_summary(
    State(app): State<Arc<App>>,
) -> Result<Json<serde_json::Value>, ServiceError> {
    let success: Vec<serde_json::Value> = app
        .calibration_views()?
        .iter()
        .map(|v| {
            serde_json::json!({
                "key": v.key,
                "outcome": crate::outcomes::SuccessEvent::HeldAndTaskMet.key(),
                "model_version": v.model_version,
                "sim_samples": v.sim_samples,
                "reported_samples": v.reported_samples,
                "held_out_ece": v.held_out_ece,
            })
        })
        .collect();
    let hold: Vec<serde_json::Value> = app
        .hold_calibration_views()?
        .iter()
        .map(|v| {
            serde_json::json!({
                "class": v.class,
                "outcome": crate::outcomes::SuccessEvent::Held.key(),
                "sim_samples": v.sim_samples,
                "reported_samples": v.reported_samples,
                "held_out_ece": v.held_out_ece,
            })
        })
        .collect();
    Ok(Json(serde_json::json!({
        "success": success,
        "hold": hold,
        "sequence": {
            "method": "product_of_tasks",
            "own_calibration_from_reports": crate::outcomes::SEQUENCE_OWN_MIN,
        },
    })))
}
