//! Fusing a client's frame into its session, off the async workers.

use super::App;
use crate::pipeline::{FrameSegmentation, IntegrateReport, Observation};
use crate::service::errors::ServiceError;
use crate::service::metrics;
use crate::service::session::Session;
use crate::service::sessions::lock;
use std::sync::{Arc, Mutex};
use std::time::Instant;

impl App {
    /// Fuses one decoded frame into a session, off the async workers. Limits are checked
    /// before anything is allocated: the session's frame count here, the frame's blocks and
    /// the session's and server's memory in [`crate::pipeline::ObjectSession::integrate`].
    /// With the report comes what segmentation did when the frame had no mask.
    pub async fn fuse_frame(
        self: &Arc<Self>,
        session: Arc<Mutex<Session>>,
        observation: Observation,
    ) -> Result<(IntegrateReport, Option<FrameSegmentation>), ServiceError> {
        let max_frames = self.config.sessions.max_frames_per_session;
        tokio::task::spawn_blocking(move || fuse_blocking(&session, observation, max_frames))
            .await
            .map_err(ServiceError::from_join)?
    }
}

fn fuse_blocking(
    session: &Mutex<Session>,
    observation: Observation,
    max_frames: u32,
) -> Result<(IntegrateReport, Option<FrameSegmentation>), ServiceError> {
    let mut session = lock(session);
    let fused = session.object.frames_fused();
    if fused >= max_frames {
        return Err(ServiceError::ResourceExhausted(format!(
            "the session already holds its maximum of {max_frames} frames; plan, or open a new session"
        )));
    }
    let report = tracing::info_span!("fuse", frame = fused).in_scope(|| {
        let start = Instant::now();
        let report = session.object.integrate(observation);
        metrics::stage_ms("fuse", start.elapsed().as_secs_f64() * 1000.0);
        report
    })?;
    metrics::frames_fused(1);
    Ok((report, session.object.last_segmentation().cloned()))
}
