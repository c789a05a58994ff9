//! The gRPC door: `keygrasp.v1.GraspPlanner`. Each method converts the request, calls one
//! [`App`] method and converts back; errors become statuses in `errors.rs`, and every call
//! is counted and timed under its RPC name.

use super::app::App;
use super::errors::ServiceError;
use super::metrics;
use super::proto::v1 as pb;
use super::proto::v1::grasp_planner_server::GraspPlanner;
use futures::StreamExt;
use std::sync::Arc;
use std::time::Instant;
use tonic::{Request, Response, Status, Streaming};

/// The service implementation, a handle on the shared [`App`].
#[derive(Clone)]
pub struct GrpcService {
    app: Arc<App>,
}

impl GrpcService {
    /// Wraps the shared state.
    pub fn new(app: Arc<App>) -> Self {
        GrpcService { app }
    }
}

/// Counts and times one RPC and turns its error into a status.
fn finish<T>(
    rpc: &'static str,
    start: Instant,
    result: Result<T, ServiceError>,
) -> Result<Response<T>, Status> {
    let code = match &result {
        Ok(_) => tonic::Code::Ok,
        Err(err) => err.grpc_code(),
    };
    metrics::rpc(rpc, code, start.elapsed());
    match result {
        Ok(value) => Ok(Response::new(value)),
        Err(err) => {
            tracing::info!(rpc, code = ?code, error = %err, "request failed");
            Err(err.into())
        }
    }
}

#[tonic::async_trait]
impl GraspPlanner for GrpcService {
    #[tracing::instrument(skip_all, fields(rpc = "OpenSession"))]
    async fn open_session(
        &self,
        request: Request<pb::OpenSessionRequest>,
    ) -> Result<Response<pb::OpenSessionResponse>, Status> {
        let start = Instant::now();
        let req = request.into_inner();
        let result = self.app.open_session(&req).map(|session_id| {
            tracing::info!(
                session_id,
                object_class = req.object_class,
                "session opened"
            );
            pb::OpenSessionResponse {
                session_id,
                limits: Some(self.app.limits()),
            }
        });
        finish("OpenSession", start, result)
    }

    #[tracing::instrument(skip_all, fields(rpc = "StreamFrames"))]
    async fn stream_frames(
        &self,
        request: Request<Streaming<pb::StreamFramesRequest>>,
    ) -> Result<Response<pb::StreamFramesResponse>, Status> {
        let start = Instant::now();
        let mut stream = request.into_inner();
        let mut session_id: Option<String> = None;
        let mut summary = pb::StreamFramesResponse::default();
        let result = loop {
            let message = match stream.next().await {
                None => break Ok(summary),
                Some(Err(status)) => {
                    // The transport failed (client gone, message too large): report it as is.
                    metrics::rpc("StreamFrames", status.code(), start.elapsed());
                    return Err(status);
                }
                Some(Ok(message)) => message,
            };
            match &session_id {
                None => session_id = Some(message.session_id.clone()),
                Some(id) if *id != message.session_id => {
                    break Err(ServiceError::InvalidArgument(format!(
                        "every message of a stream must name the same session: got {:?} after {:?}",
                        message.session_id, id
                    )));
                }
                Some(_) => {}
            }
            let Some(frame) = message.frame else {
                break Err(ServiceError::InvalidArgument(
                    "a StreamFramesRequest has no frame".into(),
                ));
            };
            match self.app.fuse_frame(&message.session_id, frame).await {
                Ok(stats) => {
                    summary.frames_accepted += 1;
                    summary.frames_total = stats.frames_total;
                    summary.pixels_used += stats.pixels_used;
                    summary.pixels_dropped += stats.pixels_dropped;
                    summary.blocks_allocated += stats.blocks_allocated;
                    summary.block_count = stats.block_count;
                    summary.memory_bytes = stats.memory_bytes;
                }
                Err(err) => break Err(err),
            }
        };
        finish("StreamFrames", start, result)
    }

    #[tracing::instrument(skip_all, fields(rpc = "PlanGrasp"))]
    async fn plan_grasp(
        &self,
        request: Request<pb::PlanGraspRequest>,
    ) -> Result<Response<pb::PlanGraspResponse>, Status> {
        let start = Instant::now();
        let deadline = super::deadline::from_metadata(request.metadata());
        let req = request.into_inner();
        let result = match deadline {
            None => self.app.plan(req).await,
            Some(budget) => match tokio::time::timeout(budget, self.app.plan(req)).await {
                Ok(result) => result,
                Err(_) => Err(ServiceError::DeadlineExceeded(format!(
                    "planning did not finish within the client's deadline ({} ms)",
                    budget.as_millis()
                ))),
            },
        };
        finish("PlanGrasp", start, result)
    }

    #[tracing::instrument(skip_all, fields(rpc = "ReportOutcome"))]
    async fn report_outcome(
        &self,
        request: Request<pb::ReportOutcomeRequest>,
    ) -> Result<Response<pb::ReportOutcomeResponse>, Status> {
        let start = Instant::now();
        let req = request.into_inner();
        // The session may be busy planning: wait for its lock on a blocking thread.
        let app = self.app.clone();
        let result = tokio::task::spawn_blocking(move || app.report_outcome(&req))
            .await
            .map_err(ServiceError::from_join)
            .and_then(|r| r)
            .map(|outcomes_recorded| pb::ReportOutcomeResponse { outcomes_recorded });
        finish("ReportOutcome", start, result)
    }

    #[tracing::instrument(skip_all, fields(rpc = "CloseSession"))]
    async fn close_session(
        &self,
        request: Request<pb::CloseSessionRequest>,
    ) -> Result<Response<pb::CloseSessionResponse>, Status> {
        let start = Instant::now();
        let session_id = request.into_inner().session_id;
        // The session may be busy planning: wait for its lock on a blocking thread.
        let app = self.app.clone();
        let result = tokio::task::spawn_blocking(move || app.close_session(&session_id))
            .await
            .map_err(ServiceError::from_join)
            .and_then(|r| r);
        finish("CloseSession", start, result)
    }

    #[tracing::instrument(skip_all, fields(rpc = "ListModels"))]
    async fn list_models(
        &self,
        _request: Request<pb::ListModelsRequest>,
    ) -> Result<Response<pb::ListModelsResponse>, Status> {
        let start = Instant::now();
        let result = self
            .app
            .list_models()
            .map(|models| pb::ListModelsResponse { models });
        finish("ListModels", start, result)
    }
}
