//! The gRPC door: `keygrasp.v1.GraspPlanner`. Each method converts the request
//! (`convert`), calls one [`App`] method and converts back; errors become statuses in
//! `errors.rs`, and every call is counted and timed under its RPC name.

use super::api::{echo, ClientId};
use super::app::App;
use super::config::ClientKeySource;
use super::errors::ServiceError;
use super::proto::v1 as pb;
use super::proto::v1::grasp_planner_server::GraspPlanner;
use super::{convert, metrics};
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

    /// Who sent `request`, as the configured [`ClientKeySource`] says.
    fn client_of<T>(&self, request: &Request<T>) -> ClientId {
        let limits = &self.app.config.sessions;
        let peer = request.remote_addr().map(|a| a.ip());
        let peer_key = || peer.map_or_else(|| "unknown-peer".to_string(), |ip| ip.to_string());
        let header = |name: &str| {
            request
                .metadata()
                .get(name)
                .and_then(|v| v.to_str().ok())
                .map(str::trim)
                .filter(|v| !v.is_empty())
                .map(|v| super::errors::bounded(v, 256))
        };
        let key = match &limits.client_key {
            ClientKeySource::Peer => peer_key(),
            ClientKeySource::Metadata(name) => header(name)
                .map(|v| format!("{name}={v}"))
                .unwrap_or_else(peer_key),
            ClientKeySource::Forwarded(name) => {
                let trusted = peer.is_some_and(|ip| limits.trusted_proxies.contains(&ip));
                let forwarded = header(name)
                    .and_then(|v| v.split(',').next().map(|first| first.trim().to_string()));
                match forwarded {
                    Some(addr) if trusted => addr,
                    _ => peer_key(),
                }
            }
        };
        ClientId(key)
    }

    /// Fuses every frame of a stream; the stream holds its session for its whole life, so
    /// the idle TTL never expires a session whose stream is open.
    async fn fuse_stream(
        &self,
        stream: &mut Streaming<pb::StreamFramesRequest>,
    ) -> Result<pb::StreamFramesResponse, Result<ServiceError, Status>> {
        let mut held: Option<(String, Arc<std::sync::Mutex<super::session::Session>>)> = None;
        let mut summary = pb::StreamFramesResponse::default();
        while let Some(message) = stream.next().await {
            // The transport failed (client gone, message too large or malformed).
            let message = message.map_err(|status| Err(decode_status(status)))?;
            let session = match &held {
                None => {
                    let session = self.app.session(&message.session_id).map_err(Ok)?;
                    held = Some((message.session_id.clone(), session.clone()));
                    session
                }
                Some((id, _)) if *id != message.session_id => {
                    return Err(Ok(ServiceError::InvalidArgument(format!(
                        "every message of a stream must name the same session: got {} after {}",
                        echo(&message.session_id),
                        echo(id)
                    ))));
                }
                // Marks the session used; it cannot have expired while held.
                Some((id, _)) => self.app.session(id).map_err(Ok)?,
            };
            let Some(frame) = message.frame else {
                return Err(Ok(ServiceError::InvalidArgument(
                    "a StreamFramesRequest has no frame".into(),
                )));
            };
            let max_pixels = self.app.config.sessions.max_frame_pixels;
            convert::check_frame_size(&frame, max_pixels).map_err(Ok)?;
            let observation =
                tokio::task::spawn_blocking(move || convert::observation_from_pb(&frame))
                    .await
                    .map_err(|e| Ok(ServiceError::from_join(e)))?
                    .map_err(Ok)?;
            let (report, segmentation) = self
                .app
                .fuse_frame(session, observation)
                .await
                .map_err(Ok)?;
            convert::add_integrate_report(&mut summary, &report);
            if let Some(s) = &segmentation {
                summary.segmentations.push(convert::segmentation_to_pb(s));
            }
        }
        Ok(summary)
    }
}

/// tonic answers a message it cannot decode with INTERNAL; it is the client's malformed
/// message, so INVALID_ARGUMENT.
pub fn decode_status(status: Status) -> Status {
    if status.code() == tonic::Code::Internal
        && status
            .message()
            .starts_with("failed to decode Protobuf message")
    {
        Status::invalid_argument(status.message().to_string())
    } else {
        status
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
            let status = Status::from(err);
            tracing::info!(rpc, code = ?code, error = %super::errors::bounded(status.message(), 512), "request failed");
            Err(status)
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
        let client = self.client_of(&request);
        let req = request.into_inner();
        let result = convert::open_session_from_pb(&req, client)
            .and_then(|open| self.app.open_session(open))
            .map(|session_id| {
                tracing::info!(
                    session_id,
                    object_class = %echo(&req.object_class),
                    "session opened"
                );
                pb::OpenSessionResponse {
                    session_id,
                    limits: Some(convert::limits_to_pb(&self.app.limits())),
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
        let drained = self.app.drain_over();
        let result = tokio::select! {
            result = self.fuse_stream(&mut stream) => result,
            () = drained => Err(Ok(ServiceError::Unavailable(
                "the server is shutting down and its drain deadline has passed; reopen the session on another replica".into(),
            ))),
        };
        match result {
            Ok(summary) => finish("StreamFrames", start, Ok(summary)),
            Err(Ok(err)) => finish("StreamFrames", start, Err(err)),
            Err(Err(status)) => {
                metrics::rpc("StreamFrames", status.code(), start.elapsed());
                Err(status)
            }
        }
    }

    #[tracing::instrument(skip_all, fields(rpc = "PlanGrasp"))]
    async fn plan_grasp(
        &self,
        request: Request<pb::PlanGraspRequest>,
    ) -> Result<Response<pb::PlanGraspResponse>, Status> {
        let start = Instant::now();
        let deadline = super::deadline::from_metadata(request.metadata());
        let req = match convert::plan_request_from_pb(request.get_ref()) {
            Ok(req) => req,
            Err(err) => return finish("PlanGrasp", start, Err(err)),
        };
        let drained = self.app.drain_over();
        let plan = async {
            tokio::select! {
                result = self.app.plan(req) => result,
                () = drained => Err(ServiceError::Unavailable(
                    "the server is shutting down and its drain deadline has passed; plan again on another replica".into(),
                )),
            }
        };
        let result = match deadline {
            None => plan.await,
            Some(budget) => match tokio::time::timeout(budget, plan).await {
                Ok(result) => result,
                Err(_) => Err(ServiceError::DeadlineExceeded(format!(
                    "planning did not finish within the client's deadline ({} ms)",
                    budget.as_millis()
                ))),
            },
        };
        finish(
            "PlanGrasp",
            start,
            result.map(|planned| convert::plan_response_to_pb(&planned)),
        )
    }

    #[tracing::instrument(skip_all, fields(rpc = "ReportOutcome"))]
    async fn report_outcome(
        &self,
        request: Request<pb::ReportOutcomeRequest>,
    ) -> Result<Response<pb::ReportOutcomeResponse>, Status> {
        let start = Instant::now();
        let report = convert::outcome_from_pb(request.get_ref());
        // The session may be busy planning: wait for its lock on a blocking thread.
        let app = self.app.clone();
        let result = tokio::task::spawn_blocking(move || app.report_outcome(report))
            .await
            .map_err(ServiceError::from_join)
            .and_then(|r| r)
            .map(|stored| pb::ReportOutcomeResponse {
                outcomes_recorded: stored.outcomes_recorded,
                outcome_id: stored.outcome_id,
                proposal_id: stored.proposal_id.unwrap_or_default(),
            });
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
            .and_then(|r| r)
            .map(|closed| convert::closed_to_pb(&closed));
        finish("CloseSession", start, result)
    }

    #[tracing::instrument(skip_all, fields(rpc = "ListModels"))]
    async fn list_models(
        &self,
        _request: Request<pb::ListModelsRequest>,
    ) -> Result<Response<pb::ListModelsResponse>, Status> {
        let start = Instant::now();
        let result = self.app.list_models().map(|rows| pb::ListModelsResponse {
            models: rows.iter().map(convert::model_info_to_pb).collect(),
        });
        finish("ListModels", start, result)
    }
}
