//! The HTTP door (axum): the REST API for models and exemplars, health, readiness,
//! Prometheus metrics, the dashboard and the OpenAPI description. Like the gRPC door, each
//! handler converts, calls one [`App`] method and converts back.
//!
//! Bodies are taken as bytes and parsed here, so a malformed body is a 400 with our JSON
//! error shape (axum's `Json` extractor would answer 415/422 in its own format), and the
//! body limit answers 413.

use super::app::App;
use super::config::ArtefactPolicy;
use super::errors::ServiceError;
use super::http_learning as learning;
use super::{dashboard, metrics, openapi};
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, MatchedPath, Path, Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use std::sync::Arc;
use std::time::Instant;
use subtle::ConstantTimeEq;

/// The router of every HTTP endpoint.
pub fn router(app: Arc<App>) -> Router {
    let limit = app.config.max_http_body_bytes;
    Router::new()
        .route("/", get(dashboard_page))
        .route("/plans/{plan_id}/heatmap.png", get(heatmap_png))
        .route("/plans/{plan_id}/surface.ply", get(surface_ply))
        .route("/healthz", get(healthz))
        .route("/readyz", get(readyz))
        .route(metrics::METRICS_PATH, get(metrics_text))
        .route("/openapi.json", get(openapi_json))
        .route("/v1/models", get(list_models))
        .route("/v1/models/{class}/{task}", get(get_model))
        .route("/v1/exemplars", axum::routing::post(post_exemplar))
        .route(
            "/v1/exemplars/{id}",
            get(get_exemplar).delete(delete_exemplar),
        )
        .route("/v1/proposals", get(learning::list_proposals))
        .route(
            "/v1/proposals/{id}/approve",
            axum::routing::post(learning::approve_proposal),
        )
        .route(
            "/v1/proposals/{id}/reject",
            axum::routing::post(learning::reject_proposal),
        )
        .route("/v1/outcomes", get(learning::list_outcomes))
        .route("/v1/calibration", get(learning::calibration_summary))
        .route(
            "/v1/calibration/{class}/{task}/reliability.png",
            get(learning::reliability_png),
        )
        .route(
            "/v1/hold-calibration/{class}/reliability.png",
            get(learning::hold_reliability_png),
        )
        .layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn(observe))
        .with_state(app)
}

/// Counts and times every request under its route pattern (not the raw path, which would
/// make one time series per exemplar id).
async fn observe(request: Request, next: Next) -> Response {
    let start = Instant::now();
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map(|p| route_label(p.as_str()))
        .unwrap_or("unmatched");
    let method = request.method().clone();
    let response = next.run(request).await;
    let status = response.status().as_u16();
    metrics::http(route, status, start.elapsed());
    tracing::debug!(%method, route, status, "http request");
    response
}

/// Route patterns as static labels.
fn route_label(path: &str) -> &'static str {
    match path {
        "/" => "/",
        "/plans/{plan_id}/heatmap.png" => "/plans/{plan_id}/heatmap.png",
        "/plans/{plan_id}/surface.ply" => "/plans/{plan_id}/surface.ply",
        "/healthz" => "/healthz",
        "/readyz" => "/readyz",
        "/metrics" => "/metrics",
        "/openapi.json" => "/openapi.json",
        "/v1/models" => "/v1/models",
        "/v1/models/{class}/{task}" => "/v1/models/{class}/{task}",
        "/v1/exemplars" => "/v1/exemplars",
        "/v1/exemplars/{id}" => "/v1/exemplars/{id}",
        "/v1/proposals" => "/v1/proposals",
        "/v1/proposals/{id}/approve" => "/v1/proposals/{id}/approve",
        "/v1/proposals/{id}/reject" => "/v1/proposals/{id}/reject",
        "/v1/outcomes" => "/v1/outcomes",
        "/v1/calibration" => "/v1/calibration",
        "/v1/calibration/{class}/{task}/reliability.png" => {
            "/v1/calibration/{class}/{task}/reliability.png"
        }
        "/v1/hold-calibration/{class}/reliability.png" => {
            "/v1/hold-calibration/{class}/reliability.png"
        }
        _ => "other",
    }
}

/// Checks `Authorization: Bearer <token>` against the configured admin token in constant
/// time. With no token configured, admin calls are refused outright.
pub(crate) fn require_admin(app: &App, headers: &HeaderMap) -> Result<(), ServiceError> {
    let Some(expected) = app.config.admin_token.as_deref() else {
        return Err(ServiceError::PermissionDenied(
            "admin endpoints are disabled: the server has no admin_token configured".into(),
        ));
    };
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .ok_or_else(|| {
            ServiceError::Unauthenticated(
                "admin endpoint: send the header `Authorization: Bearer <admin token>`".into(),
            )
        })?;
    if bool::from(given.as_bytes().ct_eq(expected.as_bytes())) {
        Ok(())
    } else {
        Err(ServiceError::PermissionDenied("wrong admin token".into()))
    }
}

async fn healthz() -> &'static str {
    "ok\n"
}

async fn readyz(State(app): State<Arc<App>>) -> Response {
    if app.is_ready() {
        (StatusCode::OK, "ready\n").into_response()
    } else if app.is_draining() {
        ServiceError::Unavailable("the server is shutting down".into()).into_response()
    } else {
        ServiceError::Unavailable("models are not loaded yet".into()).into_response()
    }
}

/// Applies the plan-artefact policy to a request for one plan's artefacts (or the plan
/// list): the token policy wants the admin token, the capability policy only the id.
fn may_read_artefacts(app: &App, headers: &HeaderMap) -> Result<(), ServiceError> {
    match app.config.plan_artefacts {
        ArtefactPolicy::Token => require_admin(app, headers),
        ArtefactPolicy::Off | ArtefactPolicy::Capability => Ok(()),
    }
}

async fn metrics_text(State(app): State<Arc<App>>) -> Response {
    app.metrics.run_upkeep();
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        app.metrics.render(),
    )
        .into_response()
}

async fn openapi_json() -> Json<serde_json::Value> {
    Json(openapi::document())
}

async fn dashboard_page(State(app): State<Arc<App>>, headers: HeaderMap) -> Html<String> {
    // The plan list links artefacts: under the token policy only an admin sees it; under
    // the capability policy nobody does (the ids are the capabilities).
    let show_plans = match app.config.plan_artefacts {
        ArtefactPolicy::Token => require_admin(&app, &headers).is_ok(),
        ArtefactPolicy::Off | ArtefactPolicy::Capability => false,
    };
    Html(dashboard::render(&app, show_plans))
}

async fn heatmap_png(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    Path(plan_id): Path<String>,
) -> Result<Response, ServiceError> {
    may_read_artefacts(&app, &headers)?;
    let png = app.plan_heatmap_png(&plan_id)?;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

async fn surface_ply(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    Path(plan_id): Path<String>,
) -> Result<Response, ServiceError> {
    may_read_artefacts(&app, &headers)?;
    let ply = app.plan_surface_ply(&plan_id)?;
    Ok(([(header::CONTENT_TYPE, "application/octet-stream")], ply).into_response())
}

async fn list_models(State(app): State<Arc<App>>) -> Result<Json<serde_json::Value>, ServiceError> {
    let rows = app.list_models()?;
    Ok(Json(serde_json::json!({ "models": rows })))
}

async fn get_model(
    State(app): State<Arc<App>>,
    Path((class, task)): Path<(String, String)>,
) -> Result<Json<serde_json::Value>, ServiceError> {
    let row = app.model(&class, &task)?;
    to_json(&row).map(Json)
}

/// A value as a JSON body; failing to serialise our own type is our bug.
fn to_json<T: serde::Serialize>(value: &T) -> Result<serde_json::Value, ServiceError> {
    serde_json::to_value(value).map_err(|e| ServiceError::Internal(e.to_string()))
}

/// Parses a JSON body; any syntax or schema error is the client's (400).
fn parse_json<T: serde::de::DeserializeOwned>(body: &Bytes) -> Result<T, ServiceError> {
    serde_json::from_slice(body)
        .map_err(|e| ServiceError::InvalidArgument(format!("malformed JSON body: {e}")))
}

async fn post_exemplar(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    body: Result<Bytes, axum::extract::rejection::BytesRejection>,
) -> Result<Response, ServiceError> {
    require_admin(&app, &headers)?;
    let body = body.map_err(body_error)?;
    let exemplar: crate::task_model::Exemplar = parse_json(&body)?;
    let added = app.add_exemplar(exemplar).await?;
    let created = serde_json::json!({
        "id": added.exemplar_id,
        "model_id": added.model.id(),
        "version": added.model.version,
        "exemplar_ids": added.model.exemplar_ids,
    });
    Ok((StatusCode::CREATED, Json(created)).into_response())
}

async fn get_exemplar(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> Result<Json<serde_json::Value>, ServiceError> {
    to_json(&app.exemplar(&id)?).map(Json)
}

async fn delete_exemplar(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    Path(id): Path<String>,
) -> Result<Json<serde_json::Value>, ServiceError> {
    require_admin(&app, &headers)?;
    let model = app.delete_exemplar(&id).await?;
    Ok(Json(serde_json::json!({
        "deleted": id,
        "model_id": model.id(),
        "version": model.version,
    })))
}

/// A body that could not be read: too large (413) or broken.
fn body_error(rejection: axum::extract::rejection::BytesRejection) -> ServiceError {
    if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
        ServiceError::PayloadTooLarge(format!("request body too large: {}", rejection.body_text()))
    } else {
        ServiceError::InvalidArgument(format!(
            "cannot read the request body: {}",
            rejection.body_text()
        ))
    }
}
