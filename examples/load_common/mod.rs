//! What the load benchmark (`loadgen`) and the soak (`soak`) share: an in-process server on
//! loopback ports, the rendered frames every session streams, one full session as a robot
//! would run it, and the figures both print.

use keygrasp::service::convert::frame_to_pb;
use keygrasp::service::errors::ServiceError;
use keygrasp::service::proto::v1 as pb;
use keygrasp::service::proto::v1::grasp_planner_client::GraspPlannerClient;
use keygrasp::service::{App, ServiceConfig};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// A server running in this process; dropping `stop` (or sending on it) shuts it down.
pub struct LocalServer {
    /// `http://127.0.0.1:port` of its gRPC listener.
    pub url: String,
    /// Send to stop the server.
    pub stop: tokio::sync::oneshot::Sender<()>,
    /// The server task; resolves after `stop`.
    pub task: tokio::task::JoinHandle<Result<(), ServiceError>>,
}

/// Starts the service with the shipped models on loopback ports 0.
pub async fn start_server(mut config: ServiceConfig) -> anyhow::Result<LocalServer> {
    config.models_dir = concat!(env!("CARGO_MANIFEST_DIR"), "/models").into();
    let grpc = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let http = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let url = format!("http://{}", grpc.local_addr()?);
    let app = App::new(config)?;
    app.models()?;
    let (stop, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(keygrasp::service::run_app(grpc, http, app, async {
        let _ = stop_rx.await;
    }));
    Ok(LocalServer { url, stop, task })
}

/// The four simulated views of instance 1 of `class` at `width` pixels, as gRPC frames,
/// with the image size.
pub fn rendered_frames(class: &str, width: u32) -> anyhow::Result<(Vec<pb::Frame>, (u32, u32))> {
    let (frames, size) = render(class, width)?;
    let frames = frames
        .iter()
        .map(|f| frame_to_pb(f, &Default::default(), true))
        .collect();
    Ok((frames, size))
}

/// The same views as [`rendered_frames`], as the core's frames (no gRPC in between).
pub fn rendered_frame_values(
    class: &str,
    width: u32,
) -> anyhow::Result<Vec<keygrasp::camera::Frame>> {
    Ok(render(class, width)?.0)
}

fn render(class: &str, width: u32) -> anyhow::Result<(Vec<keygrasp::camera::Frame>, (u32, u32))> {
    let spec = keygrasp::sim::SceneSpec {
        class: class.into(),
        instance: 1,
        seed: 11,
        yaw_rad: 0.4,
        scale: 1.0,
    };
    let render = keygrasp::sim::RenderConfig {
        intrinsics: keygrasp::camera::Intrinsics::d415_at_width(width),
        ..keygrasp::sim::RenderConfig::default()
    };
    let scene = keygrasp::sim::render_scene(&spec, &render)?;
    Ok((
        scene.capture.frames,
        (render.intrinsics.width, render.intrinsics.height),
    ))
}

/// What one session cost: client-side milliseconds per RPC and the server's stage timings.
#[derive(Default)]
pub struct SessionTrace {
    /// Grasps the plan returned.
    pub grasps: usize,
    /// Client-side wall time per RPC, ms (keys sort in call order).
    pub rpc_ms: BTreeMap<&'static str, f64>,
    /// The plan's `timings_ms` as the server reported them.
    pub stage_ms: BTreeMap<String, f64>,
}

impl SessionTrace {
    /// Adds another session's figures to these (for means over many sessions).
    pub fn add(&mut self, other: &SessionTrace) {
        self.grasps += other.grasps;
        for (k, v) in &other.rpc_ms {
            *self.rpc_ms.entry(k).or_default() += v;
        }
        for (k, v) in &other.stage_ms {
            *self.stage_ms.entry(k.clone()).or_default() += v;
        }
    }
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

/// One robot's session: open → stream `frames` → plan `task` → (if `report`, a synthetic
/// outcome for the first grasp) → close.
pub async fn one_session(
    client: &mut GraspPlannerClient<tonic::transport::Channel>,
    class: &str,
    task: &str,
    frames: &[pb::Frame],
    report: bool,
) -> anyhow::Result<SessionTrace> {
    let mut trace = SessionTrace::default();
    let t = Instant::now();
    let id = client
        .open_session(pb::OpenSessionRequest {
            object_class: class.into(),
            ..Default::default()
        })
        .await?
        .into_inner()
        .session_id;
    trace.rpc_ms.insert("1 open", ms_since(t));
    let stream: Vec<_> = frames
        .iter()
        .map(|f| pb::StreamFramesRequest {
            session_id: id.clone(),
            frame: Some(f.clone()),
        })
        .collect();
    let t = Instant::now();
    client.stream_frames(tokio_stream::iter(stream)).await?;
    trace.rpc_ms.insert("2 stream frames (fusion)", ms_since(t));
    let t = Instant::now();
    let plan = client
        .plan_grasp(pb::PlanGraspRequest {
            session_id: id.clone(),
            task: task.into(),
            max_grasps: 3,
            ..Default::default()
        })
        .await?
        .into_inner();
    trace.rpc_ms.insert("3 plan", ms_since(t));
    if report && !plan.grasps.is_empty() {
        // No robot executed anything: the outcome is marked synthetic so that it never
        // counts as evidence about the model.
        client
            .report_outcome(pb::ReportOutcomeRequest {
                session_id: id.clone(),
                plan_id: plan.plan_id.clone(),
                grasp_rank: 1,
                held: true,
                task_met: true,
                note: "examples/load_common".into(),
                synthetic: true,
                propose_exemplar: false,
            })
            .await?;
    }
    let t = Instant::now();
    client
        .close_session(pb::CloseSessionRequest { session_id: id })
        .await?;
    trace.rpc_ms.insert("4 close", ms_since(t));
    trace.grasps = plan.grasps.len();
    trace.stage_ms = plan.timings_ms.into_iter().collect();
    Ok(trace)
}

/// The `q` quantile of sorted durations, ms (NaN when empty).
pub fn percentile_ms(sorted: &[Duration], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[rank.min(sorted.len() - 1)].as_secs_f64() * 1000.0
}

/// A memory figure of this process from /proc/self/status (`VmRSS`, `VmHWM`), MB.
pub fn proc_status_mb(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}
