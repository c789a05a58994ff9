//! Every error the service can return, and the one place where core errors become gRPC
//! status codes and HTTP status codes.
//!
//! Handlers never pick a status themselves: they return [`ServiceError`], whose `From`
//! impls below decide the class of each core error (the client's fault → INVALID_ARGUMENT
//! / 400, missing thing → NOT_FOUND / 404, a limit → RESOURCE_EXHAUSTED / 429, ours →
//! INTERNAL / 500), and whose two conversions at the bottom turn the class into a status.

use crate::camera::CameraError;
use crate::fusion::FusionError;
use crate::geometry::PoseError;
use crate::grasp::GraspError;
use crate::keypoints::KeypointError;
use crate::pipeline::perceive::PerceiveError;
use crate::pipeline::plan::PipelineError;
use crate::pipeline::SessionError;
use crate::robot::RobotError;
use crate::store::StoreError;
use crate::task_model::TaskModelError;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

/// A failed request: its class (which decides the status) and a message for the client.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ServiceError {
    /// Unknown or expired session, unknown task, model or exemplar.
    #[error("{0}")]
    NotFound(String),
    /// The request is malformed: bad buffer, intrinsics, pose, class, weights.
    #[error("{0}")]
    InvalidArgument(String),
    /// The request is well formed but the state does not allow it (no frames fused yet).
    #[error("{0}")]
    FailedPrecondition(String),
    /// The session is open on another replica of the fleet: FAILED_PRECONDITION (HTTP 409)
    /// like any wrong-state call, with the owner in the response metadata
    /// ([`SESSION_OWNER_KEY`], [`SESSION_OWNER_ADDRESS_KEY`]) so a client or proxy can retry
    /// there without parsing the message.
    #[error("{message}")]
    SessionElsewhere {
        /// For the client (names the owner too).
        message: String,
        /// The owner's replica id.
        owner: String,
        /// The owner's advertised gRPC address.
        address: String,
    },
    /// A limit: too many sessions, frames, or too much memory.
    #[error("{0}")]
    ResourceExhausted(String),
    /// An admin call without a token.
    #[error("{0}")]
    Unauthenticated(String),
    /// An admin call with a wrong token, or when the server has none configured.
    #[error("{0}")]
    PermissionDenied(String),
    /// The client's deadline passed before the answer was ready.
    #[error("{0}")]
    DeadlineExceeded(String),
    /// The server cannot answer yet (models not loaded) or is shutting down.
    #[error("{0}")]
    Unavailable(String),
    /// An HTTP body larger than the configured limit.
    #[error("{0}")]
    PayloadTooLarge(String),
    /// Our fault: a bug, a failed disk write, a worker that panicked.
    #[error("{0}")]
    Internal(String),
}

impl ServiceError {
    /// The gRPC code of this error.
    pub fn grpc_code(&self) -> tonic::Code {
        use tonic::Code;
        match self {
            ServiceError::NotFound(_) => Code::NotFound,
            ServiceError::InvalidArgument(_) => Code::InvalidArgument,
            ServiceError::FailedPrecondition(_) => Code::FailedPrecondition,
            ServiceError::SessionElsewhere { .. } => Code::FailedPrecondition,
            ServiceError::ResourceExhausted(_) => Code::ResourceExhausted,
            ServiceError::Unauthenticated(_) => Code::Unauthenticated,
            ServiceError::PermissionDenied(_) => Code::PermissionDenied,
            ServiceError::DeadlineExceeded(_) => Code::DeadlineExceeded,
            ServiceError::Unavailable(_) => Code::Unavailable,
            ServiceError::PayloadTooLarge(_) => Code::ResourceExhausted,
            ServiceError::Internal(_) => Code::Internal,
        }
    }

    /// The HTTP status of this error.
    pub fn http_status(&self) -> StatusCode {
        match self {
            ServiceError::NotFound(_) => StatusCode::NOT_FOUND,
            ServiceError::InvalidArgument(_) => StatusCode::BAD_REQUEST,
            ServiceError::FailedPrecondition(_) => StatusCode::CONFLICT,
            ServiceError::SessionElsewhere { .. } => StatusCode::CONFLICT,
            ServiceError::ResourceExhausted(_) => StatusCode::TOO_MANY_REQUESTS,
            ServiceError::Unauthenticated(_) => StatusCode::UNAUTHORIZED,
            ServiceError::PermissionDenied(_) => StatusCode::FORBIDDEN,
            ServiceError::DeadlineExceeded(_) => StatusCode::GATEWAY_TIMEOUT,
            ServiceError::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            ServiceError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ServiceError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// A short machine-readable name of the class (the `error` field of HTTP bodies).
    pub fn kind(&self) -> &'static str {
        match self {
            ServiceError::NotFound(_) => "not_found",
            ServiceError::InvalidArgument(_) => "invalid_argument",
            ServiceError::FailedPrecondition(_) => "failed_precondition",
            ServiceError::SessionElsewhere { .. } => "session_elsewhere",
            ServiceError::ResourceExhausted(_) => "resource_exhausted",
            ServiceError::Unauthenticated(_) => "unauthenticated",
            ServiceError::PermissionDenied(_) => "permission_denied",
            ServiceError::DeadlineExceeded(_) => "deadline_exceeded",
            ServiceError::Unavailable(_) => "unavailable",
            ServiceError::PayloadTooLarge(_) => "payload_too_large",
            ServiceError::Internal(_) => "internal",
        }
    }

    /// A blocking worker failed to return (it panicked or was cancelled at shutdown).
    pub fn from_join(err: tokio::task::JoinError) -> Self {
        ServiceError::Internal(format!("worker failed: {err}"))
    }
}

/// Longest status message sent, bytes: messages travel in HTTP/2 headers, and a client's
/// header limit (16 KiB by default in most stacks) must never be what fails.
pub const MAX_STATUS_MESSAGE_BYTES: usize = 1024;

/// `message`, cut on a character boundary to at most `max` bytes (marked with `…`).
pub fn bounded(message: &str, max: usize) -> String {
    if message.len() <= max {
        return message.to_string();
    }
    let mut cut = max.saturating_sub('…'.len_utf8());
    while !message.is_char_boundary(cut) {
        cut -= 1;
    }
    format!("{}…", &message[..cut])
}

/// Response metadata (gRPC) and header (HTTP) naming the replica that owns a session.
pub const SESSION_OWNER_KEY: &str = "x-keygrasp-session-owner";
/// Response metadata (gRPC) and header (HTTP) with that replica's advertised address.
pub const SESSION_OWNER_ADDRESS_KEY: &str = "x-keygrasp-session-owner-address";

impl ServiceError {
    /// The (key, value) pairs a response carries besides its status: the owner of a
    /// session held elsewhere. Values that are not valid header text (another replica's
    /// row, not ours to trust) are left out; the message still names them.
    fn owner_pairs(&self) -> Vec<(&'static str, String)> {
        match self {
            ServiceError::SessionElsewhere { owner, address, .. } => [
                (SESSION_OWNER_KEY, owner),
                (SESSION_OWNER_ADDRESS_KEY, address),
            ]
            .into_iter()
            .filter(|(_, v)| {
                !v.is_empty() && v.len() <= 256 && v.bytes().all(|b| b.is_ascii_graphic())
            })
            .map(|(k, v)| (k, v.clone()))
            .collect(),
            _ => Vec::new(),
        }
    }
}

impl From<ServiceError> for tonic::Status {
    fn from(err: ServiceError) -> Self {
        let mut metadata = tonic::metadata::MetadataMap::new();
        for (key, value) in err.owner_pairs() {
            if let Ok(value) = value.parse() {
                metadata.insert(key, value);
            }
        }
        tonic::Status::with_metadata(
            err.grpc_code(),
            bounded(&err.to_string(), MAX_STATUS_MESSAGE_BYTES),
            metadata,
        )
    }
}

impl IntoResponse for ServiceError {
    fn into_response(self) -> Response {
        let message = bounded(&self.to_string(), MAX_STATUS_MESSAGE_BYTES);
        let mut body = serde_json::json!({ "error": self.kind(), "message": message });
        let pairs = self.owner_pairs();
        if let ServiceError::SessionElsewhere { owner, address, .. } = &self {
            body["owner"] = owner.as_str().into();
            body["owner_address"] = address.as_str().into();
        }
        let mut response = (self.http_status(), axum::Json(body)).into_response();
        for (key, value) in pairs {
            if let Ok(value) = axum::http::HeaderValue::from_str(&value) {
                response.headers_mut().insert(key, value);
            }
        }
        response
    }
}

impl From<CameraError> for ServiceError {
    fn from(err: CameraError) -> Self {
        // Every camera error is a malformed frame sent by the client.
        ServiceError::InvalidArgument(err.to_string())
    }
}

impl From<PoseError> for ServiceError {
    fn from(err: PoseError) -> Self {
        ServiceError::InvalidArgument(err.to_string())
    }
}

impl From<StoreError> for ServiceError {
    fn from(err: StoreError) -> Self {
        match &err {
            // A name or id the client chose (exemplar id, class, gripper) breaks the rules.
            StoreError::BadName { .. } | StoreError::BadPath { .. } => {
                ServiceError::InvalidArgument(err.to_string())
            }
            StoreError::NotFound { .. } => ServiceError::NotFound(err.to_string()),
            // Another replica published first: the client retries against the new state.
            StoreError::Conflict(_) => ServiceError::FailedPrecondition(err.to_string()),
            // The database is away: this replica serves its last models read-only.
            StoreError::Database { .. } => ServiceError::Unavailable(err.to_string()),
            // The store's own files are broken or the disk failed: the operator's problem.
            StoreError::Io { .. }
            | StoreError::BadJson { .. }
            | StoreError::BadField { .. }
            | StoreError::Invalid { .. }
            | StoreError::Serialise { .. } => ServiceError::Internal(err.to_string()),
        }
    }
}

impl From<FusionError> for ServiceError {
    fn from(err: FusionError) -> Self {
        match &err {
            // Bad voxel size from OpenSession, or a malformed frame.
            FusionError::Config(_)
            | FusionError::Camera(_)
            | FusionError::BadPose
            | FusionError::NotOrthonormal { .. } => ServiceError::InvalidArgument(err.to_string()),
            // The request is fine but the session has not seen enough of the object yet.
            FusionError::NoFrames | FusionError::EmptySurface(_) => {
                ServiceError::FailedPrecondition(err.to_string())
            }
        }
    }
}

impl From<RobotError> for ServiceError {
    fn from(err: RobotError) -> Self {
        // The robot comes from the server's own store: a broken URDF is the operator's.
        ServiceError::Internal(err.to_string())
    }
}

impl From<GraspError> for ServiceError {
    fn from(err: GraspError) -> Self {
        match &err {
            // Planner settings come from the request (weights, max grasps).
            GraspError::InvalidConfig(_) => ServiceError::InvalidArgument(err.to_string()),
            // Gripper files are the server's; a bad one is found at load.
            GraspError::GripperIo { .. }
            | GraspError::GripperParse { .. }
            | GraspError::InvalidGripper { .. } => ServiceError::Internal(err.to_string()),
            // A surface the planner cannot use: too little of the object was seen.
            GraspError::Surface(_) | GraspError::Mesh(_) => {
                ServiceError::FailedPrecondition(err.to_string())
            }
            // Scores that do not fit the surface come from the client's keypoints (a
            // degenerate or absurd skeleton gives non-finite scores).
            GraspError::TaskScores(_) => ServiceError::InvalidArgument(err.to_string()),
        }
    }
}

impl From<TaskModelError> for ServiceError {
    fn from(err: TaskModelError) -> Self {
        use TaskModelError as E;
        let message = err.to_string();
        match err {
            E::Store(store) => store.into(),
            E::Keypoint(keypoint) => keypoint.into(),
            // What the client named does not exist.
            E::UnknownTask { .. } | E::NoModel { .. } | E::ExemplarNotFound(_) => {
                ServiceError::NotFound(message)
            }
            // Bad exemplar content, or a class the server does not know.
            E::UnknownClass(_)
            | E::UnknownKeypoint { .. }
            | E::NotFinite(_)
            | E::NoGraspPoints
            | E::CoincidingKeypoints { .. }
            | E::Borrowed { .. }
            | E::NoTrainingData { .. }
            | E::Fit { .. }
            | E::Sequence(_) => ServiceError::InvalidArgument(message),
            // Well-formed, but the state does not allow it (409 on HTTP).
            E::MissingKeypoints { .. }
            | E::ExemplarExists(_)
            | E::LastExemplar { .. }
            | E::EmptySurface => ServiceError::FailedPrecondition(message),
            // The store's model files disagree with their paths: ours.
            E::Mismatch { .. } => ServiceError::Internal(message),
        }
    }
}

impl From<PerceiveError> for ServiceError {
    fn from(err: PerceiveError) -> Self {
        match err {
            PerceiveError::Fusion(fusion) => fusion.into(),
            // Planning before the object was seen well enough.
            PerceiveError::NoFrames | PerceiveError::EmptySurface => {
                ServiceError::FailedPrecondition(err.to_string())
            }
            // A single view's keypoint with no depth under it: the request's keypoints.
            PerceiveError::Keypoints(_) => ServiceError::InvalidArgument(err.to_string()),
            PerceiveError::Completion(_) => ServiceError::Internal(err.to_string()),
        }
    }
}

impl ServiceError {
    /// The same class with another message.
    fn with_message(self, message: String) -> ServiceError {
        use ServiceError as E;
        match self {
            E::NotFound(_) => E::NotFound(message),
            E::InvalidArgument(_) => E::InvalidArgument(message),
            E::FailedPrecondition(_) => E::FailedPrecondition(message),
            E::SessionElsewhere { owner, address, .. } => E::SessionElsewhere {
                message,
                owner,
                address,
            },
            E::ResourceExhausted(_) => E::ResourceExhausted(message),
            E::Unauthenticated(_) => E::Unauthenticated(message),
            E::PermissionDenied(_) => E::PermissionDenied(message),
            E::DeadlineExceeded(_) => E::DeadlineExceeded(message),
            E::Unavailable(_) => E::Unavailable(message),
            E::PayloadTooLarge(_) => E::PayloadTooLarge(message),
            E::Internal(_) => E::Internal(message),
        }
    }
}

impl From<PipelineError> for ServiceError {
    fn from(err: PipelineError) -> Self {
        let message = err.to_string();
        match err {
            PipelineError::Grasp(grasp) => grasp.into(),
            // The frames did not show a keypoint the task model needs.
            PipelineError::MissingKeypoints { .. } => ServiceError::FailedPrecondition(message),
            // The model's own error decides (coinciding or non-finite keypoints are the
            // client's); the message keeps the model's name.
            PipelineError::Scoring { source, .. } => {
                ServiceError::from(source).with_message(message)
            }
            // The service always resolves a model unless it plans the baseline.
            PipelineError::NoTaskModel => ServiceError::Internal(message),
        }
    }
}

impl From<SessionError> for ServiceError {
    fn from(err: SessionError) -> Self {
        match err {
            SessionError::FrameTooLarge { .. }
            | SessionError::SessionMemory { .. }
            | SessionError::PoolMemory { .. } => ServiceError::ResourceExhausted(err.to_string()),
            SessionError::Fusion(e) => e.into(),
            SessionError::Perceive(e) => e.into(),
            SessionError::Scene(e) => e.into(),
            SessionError::Plan(e) => e.into(),
            // The frame's depth holds no table with an object on it, or its keypoints are
            // ambiguous: the client's data, not the server's state.
            SessionError::Segment(e) => ServiceError::InvalidArgument(format!(
                "frame without a mask could not be segmented: {e}"
            )),
        }
    }
}

impl From<KeypointError> for ServiceError {
    fn from(err: KeypointError) -> Self {
        // Keypoint errors reach the service only from client data (exemplar keypoints,
        // observed keypoints); shipped class definitions are validated at load.
        ServiceError::InvalidArgument(err.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_map_to_the_documented_statuses() {
        let nan: ServiceError = PoseError::NotFinite.into();
        assert_eq!(nan.grpc_code(), tonic::Code::InvalidArgument);
        assert_eq!(nan.http_status(), StatusCode::BAD_REQUEST);
        let gone = ServiceError::NotFound("session abc".into());
        assert_eq!(tonic::Status::from(gone).code(), tonic::Code::NotFound);
        let big = ServiceError::PayloadTooLarge("body".into());
        assert_eq!(big.http_status().as_u16(), 413);
        let full = ServiceError::ResourceExhausted("sessions".into());
        assert_eq!(full.grpc_code(), tonic::Code::ResourceExhausted);
        assert_eq!(full.http_status().as_u16(), 429);
    }

    #[test]
    fn a_session_elsewhere_names_its_owner_in_metadata_and_headers() {
        let err = ServiceError::SessionElsewhere {
            message: "session 0a is open on replica b".into(),
            owner: "b".into(),
            address: "10.0.0.2:50051".into(),
        };
        let status = tonic::Status::from(err.clone());
        assert_eq!(status.code(), tonic::Code::FailedPrecondition);
        assert_eq!(status.metadata().get(SESSION_OWNER_KEY).unwrap(), "b");
        assert_eq!(
            status.metadata().get(SESSION_OWNER_ADDRESS_KEY).unwrap(),
            "10.0.0.2:50051"
        );
        let response = err.into_response();
        assert_eq!(response.status(), StatusCode::CONFLICT);
        assert_eq!(response.headers().get(SESSION_OWNER_KEY).unwrap(), "b");
        // A value that is no header text (a foreign row) is left out, never a panic.
        let odd = ServiceError::SessionElsewhere {
            message: "m".into(),
            owner: "bad\nid".into(),
            address: String::new(),
        };
        let status = tonic::Status::from(odd);
        assert!(status.metadata().get(SESSION_OWNER_KEY).is_none());
        assert_eq!(status.code(), tonic::Code::FailedPrecondition);
    }

    /// Every error a client's request can cause, and the code it must get: the client's
    /// faults are INVALID_ARGUMENT (or a precondition / limit), never INTERNAL.
    #[test]
    fn client_faults_are_never_internal() {
        use tonic::Code;
        let coincide = || TaskModelError::CoincidingKeypoints {
            a: "rim".into(),
            b: "base".into(),
            distance_mm: 0.0,
        };
        let table: Vec<(ServiceError, Code)> = vec![
            (
                PipelineError::Scoring {
                    model: "cup/pour".into(),
                    source: coincide(),
                }
                .into(),
                Code::InvalidArgument,
            ),
            (
                PipelineError::Scoring {
                    model: "cup/pour".into(),
                    source: TaskModelError::NotFinite("keypoint rim".into()),
                }
                .into(),
                Code::InvalidArgument,
            ),
            (
                GraspError::TaskScores("score 3 is NaN".into()).into(),
                Code::InvalidArgument,
            ),
            (
                GraspError::InvalidConfig("weights".into()).into(),
                Code::InvalidArgument,
            ),
            (
                PipelineError::MissingKeypoints {
                    model: "cup/pour".into(),
                    missing: vec!["rim".into()],
                }
                .into(),
                Code::FailedPrecondition,
            ),
            (
                SessionError::FrameTooLarge { limit: 10 }.into(),
                Code::ResourceExhausted,
            ),
            (
                SessionError::SessionMemory {
                    needed: 1,
                    held: 2,
                    limit: 2,
                }
                .into(),
                Code::ResourceExhausted,
            ),
            (
                SessionError::PoolMemory {
                    needed: 1,
                    used: 2,
                    limit: 2,
                }
                .into(),
                Code::ResourceExhausted,
            ),
            (
                SessionError::Fusion(FusionError::BadPose).into(),
                Code::InvalidArgument,
            ),
            (
                SessionError::Perceive(PerceiveError::EmptySurface).into(),
                Code::FailedPrecondition,
            ),
            (
                SessionError::Plan(PipelineError::Scoring {
                    model: "cup/pour".into(),
                    source: coincide(),
                })
                .into(),
                Code::InvalidArgument,
            ),
            (
                KeypointError::BadName {
                    what: "keypoint",
                    name: "X".into(),
                    why: "uppercase".into(),
                }
                .into(),
                Code::InvalidArgument,
            ),
            (PoseError::NotFinite.into(), Code::InvalidArgument),
            (
                FusionError::Config("voxel".into()).into(),
                Code::InvalidArgument,
            ),
        ];
        for (err, code) in table {
            assert_eq!(err.grpc_code(), code, "{err}");
        }
        let scoring: ServiceError = PipelineError::Scoring {
            model: "cup/pour".into(),
            source: coincide(),
        }
        .into();
        assert!(scoring.to_string().contains("cup/pour"), "{scoring}");
    }

    #[test]
    fn status_messages_are_bounded() {
        let huge = ServiceError::NotFound("é".repeat(50_000));
        let status = tonic::Status::from(huge);
        assert!(status.message().len() <= MAX_STATUS_MESSAGE_BYTES);
        assert!(status.message().ends_with('…'));
        assert_eq!(bounded("short", 10), "short");
    }
}
