//! Shared by the service integration tests: start a real server on loopback port 0, and
//! connect the generated gRPC client and an HTTP client to it.

#![allow(dead_code)]

use keygrasp::service::proto::v1::grasp_planner_client::GraspPlannerClient;
use keygrasp::service::{App, ServiceConfig};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use tokio::sync::oneshot;
use tonic::transport::Channel;

/// An admin token long enough for the config validation.
pub const ADMIN_TOKEN: &str = "test-admin-token-0123456789";

/// The shipped model store.
pub fn shipped_models() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/models"))
}

/// A running server; dropping it without `stop` aborts it.
pub struct TestServer {
    pub grpc_addr: SocketAddr,
    pub http_addr: SocketAddr,
    pub app: Arc<App>,
    stop: Option<oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<Result<(), keygrasp::service::ServiceError>>>,
}

/// A config for tests: loopback, the given models, an admin token, small limits.
pub fn test_config(models_dir: PathBuf) -> ServiceConfig {
    let mut config = ServiceConfig {
        models_dir,
        // Each server its own outcome store: outcomes must not leak between tests.
        outcomes_dir: std::env::temp_dir().join(format!(
            "keygrasp-test-outcomes-{:032x}",
            rand::random::<u128>()
        )),
        admin_token: Some(ADMIN_TOKEN.into()),
        max_http_body_bytes: 64 << 10,
        ..ServiceConfig::default()
    };
    config.sessions.max_sessions = 8;
    config.sessions.max_frames_per_session = 6;
    config
}

impl TestServer {
    /// Binds both listeners on 127.0.0.1:0 and runs the server in the background.
    pub async fn start(config: ServiceConfig) -> TestServer {
        let grpc = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let http = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let grpc_addr = grpc.local_addr().unwrap();
        let http_addr = http.local_addr().unwrap();
        let app = App::new(config).expect("server state");
        let (stop_tx, stop_rx) = oneshot::channel::<()>();
        let task = tokio::spawn(keygrasp::service::run_app(grpc, http, app.clone(), async {
            let _ = stop_rx.await;
        }));
        TestServer {
            grpc_addr,
            http_addr,
            app,
            stop: Some(stop_tx),
            task: Some(task),
        }
    }

    /// A connected gRPC client.
    pub async fn client(&self) -> GraspPlannerClient<Channel> {
        let channel = self.channel().await;
        GraspPlannerClient::new(channel).max_decoding_message_size(64 << 20)
    }

    /// A connected channel (for the health and reflection clients).
    pub async fn channel(&self) -> Channel {
        let url = format!("http://{}", self.grpc_addr);
        for _ in 0..50 {
            if let Ok(channel) = Channel::from_shared(url.clone()).unwrap().connect().await {
                return channel;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        panic!("cannot connect to {url}");
    }

    /// `http://127.0.0.1:port` + path.
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{}", self.http_addr, path)
    }

    /// Sends the shutdown signal (as SIGTERM would) without waiting.
    pub fn signal_stop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
    }

    /// Waits for the server to return after [`TestServer::signal_stop`].
    pub async fn wait(mut self) -> Result<(), keygrasp::service::ServiceError> {
        match self.task.take() {
            Some(task) => task.await.expect("server task"),
            None => Ok(()),
        }
    }

    /// Stops gracefully and waits for the server to return.
    pub async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.unwrap().unwrap();
        }
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        if let Some(task) = self.task.take() {
            task.abort();
        }
    }
}

/// Checks that a body is Prometheus text exposition format 0.0.4, line by line, and returns
/// the samples as (name with labels, value).
pub fn parse_prometheus(text: &str) -> Vec<(String, f64)> {
    let mut samples = Vec::new();
    for line in text.lines() {
        if line.is_empty() {
            continue;
        }
        if let Some(rest) = line.strip_prefix('#') {
            let rest = rest.trim_start();
            assert!(
                rest.starts_with("HELP ") || rest.starts_with("TYPE "),
                "bad comment line: {line}"
            );
            if let Some(ty) = rest.strip_prefix("TYPE ") {
                let kind = ty.split_whitespace().nth(1).unwrap_or("");
                assert!(
                    ["counter", "gauge", "histogram", "summary", "untyped"].contains(&kind),
                    "bad TYPE: {line}"
                );
            }
            continue;
        }
        let (series, value) = line.rsplit_once(' ').expect("sample line has a value");
        let value: f64 = match value {
            "+Inf" => f64::INFINITY,
            "-Inf" => f64::NEG_INFINITY,
            v => v.parse().unwrap_or_else(|_| panic!("bad value in {line}")),
        };
        let name_end = series.find('{').unwrap_or(series.len());
        let name = &series[..name_end];
        assert!(
            !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':'),
            "bad metric name in {line}"
        );
        if name_end < series.len() {
            assert!(series.ends_with('}'), "unterminated labels in {line}");
        }
        samples.push((series.to_string(), value));
    }
    samples
}

/// Small (320×180) renders of the D415 view: fast to ray-cast and fuse, still 1.6 mm per
/// pixel at the sim's viewing distance.
pub fn small_render_config() -> keygrasp::sim::RenderConfig {
    keygrasp::sim::RenderConfig {
        intrinsics: keygrasp::camera::Intrinsics::d415_at_width(320),
        ..keygrasp::sim::RenderConfig::default()
    }
}

/// The four frames of a synthetic scene of `class` (instance, seed), encoded for the wire
/// as a RealSense would send them (u16 millimetres).
pub fn wire_frames(
    class: &str,
    instance: u32,
    seed: u64,
) -> Vec<keygrasp::service::proto::v1::Frame> {
    let spec = keygrasp::sim::SceneSpec {
        class: class.into(),
        instance,
        seed,
        yaw_rad: 0.3,
        scale: 1.0,
    };
    let scene = keygrasp::sim::render_scene(&spec, &small_render_config()).expect("scene");
    scene
        .capture
        .frames
        .iter()
        .map(|f| keygrasp::service::convert::frame_to_pb(f, &Default::default(), true))
        .collect()
}

/// Opens a session for `class` and returns its id.
pub async fn open(
    client: &mut GraspPlannerClient<Channel>,
    class: &str,
) -> Result<String, tonic::Status> {
    client
        .open_session(keygrasp::service::proto::v1::OpenSessionRequest {
            object_class: class.into(),
            ..Default::default()
        })
        .await
        .map(|r| r.into_inner().session_id)
}

/// Streams frames into a session.
pub async fn stream(
    client: &mut GraspPlannerClient<Channel>,
    session_id: &str,
    frames: &[keygrasp::service::proto::v1::Frame],
) -> Result<keygrasp::service::proto::v1::StreamFramesResponse, tonic::Status> {
    let messages: Vec<_> = frames
        .iter()
        .map(|f| keygrasp::service::proto::v1::StreamFramesRequest {
            session_id: session_id.into(),
            frame: Some(f.clone()),
        })
        .collect();
    client
        .stream_frames(tokio_stream::iter(messages))
        .await
        .map(|r| r.into_inner())
}
