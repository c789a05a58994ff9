//! Running the service: both listeners, the session sweeper, and graceful shutdown.
//!
//! [`run`] takes listeners that are already bound (so tests bind port 0 and read the port
//! back) and a shutdown future (so `serve` passes ctrl-c/SIGTERM and tests pass a oneshot).
//!
//! Shutdown drains within a deadline, because an orchestrator kills a pod that takes too
//! long (Kubernetes after 30 s): when the future resolves, readiness (gRPC health and
//! `/readyz`) turns NOT_SERVING at once, new sessions are refused and both servers stop
//! accepting connections. Requests in flight may finish until `drain_deadline_s`; then
//! open streams and plans still running end with UNAVAILABLE, and `run` returns (a second
//! later at most, whatever a client does) so the process exits 0.

use super::app::App;
use super::grpc::GrpcService;
use super::proto::v1::grasp_planner_server::GraspPlannerServer;
use super::proto::FILE_DESCRIPTOR_SET;
use super::{config::ServiceConfig, errors::ServiceError, http};
use axum::http as hyper_http;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::watch;

/// Serves gRPC on `grpc_listener` and HTTP on `http_listener` until `shutdown` resolves.
pub async fn run(
    grpc_listener: TcpListener,
    http_listener: TcpListener,
    config: ServiceConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServiceError> {
    let mut config = config;
    // The port actually bound (a test binds port 0): the default replica id and the
    // address advertised to the fleet are made from it.
    if let Ok(addr) = grpc_listener.local_addr() {
        config.grpc_addr = addr;
    }
    let app = App::new(config)?;
    run_app(grpc_listener, http_listener, app, shutdown).await
}

/// [`run`] with a state built by the caller (the demo and tests inspect it).
pub async fn run_app(
    grpc_listener: TcpListener,
    http_listener: TcpListener,
    app: Arc<App>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServiceError> {
    let io = |what: &str, e: std::io::Error| ServiceError::Internal(format!("{what}: {e}"));
    let grpc_addr = grpc_listener
        .local_addr()
        .map_err(|e| io("gRPC listener", e))?;
    let http_addr = http_listener
        .local_addr()
        .map_err(|e| io("HTTP listener", e))?;

    // One shutdown signal fanned out to both servers and the sweeper.
    let (stop_tx, stop_rx) = watch::channel(false);
    let (health_reporter, health_service) = tonic_health::server::health_reporter();
    spawn_drain(app.clone(), health_reporter.clone(), shutdown, stop_tx);
    let stopped = |mut rx: watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|stop| *stop).await;
    };

    let max_message = app.config.max_grpc_message_bytes;
    let planner = GraspPlannerServer::new(GrpcService::new(app.clone()))
        .max_decoding_message_size(max_message)
        .max_encoding_message_size(max_message);
    let (reflection_v1, reflection_v1alpha) = reflection_services()?;
    set_health(&health_reporter, app.is_ready()).await;

    let grpc = tonic::transport::Server::builder()
        .layer(tower::util::MapResponseLayer::new(
            malformed_is_invalid_argument::<tonic::body::Body>,
        ))
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(planner)
        .serve_with_incoming_shutdown(
            // Without TCP_NODELAY a reply written in two segments waits for the client's
            // delayed ACK (40 ms on Linux) before its second part leaves: a third of a
            // session's time on loopback.
            tonic::transport::server::TcpIncoming::from(grpc_listener).with_nodelay(Some(true)),
            stopped(stop_rx.clone()),
        );
    let http = axum::serve(with_nodelay(http_listener), http::router(app.clone()))
        .with_graceful_shutdown(stopped(stop_rx.clone()));

    let sweeper = spawn_sweeper(app.clone(), stop_rx.clone());
    let health_watch = spawn_health_watch(app.clone(), health_reporter.clone(), stop_rx.clone());

    tracing::info!(%grpc_addr, %http_addr, ready = app.is_ready(), "keygrasp serving");
    let servers = async { tokio::join!(grpc, http) };
    // A client that keeps its connection open after its stream was ended must not hold
    // the process past the deadline: a second after it, stop waiting.
    let hard_stop = {
        let drained = app.drain_over();
        async move {
            drained.await;
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
    };
    let finished = tokio::select! {
        results = servers => Some(results),
        () = hard_stop => None,
    };
    sweeper.abort();
    health_watch.abort();
    // Graceful shutdown: this replica's sessions are gone, say so to the fleet now rather
    // than when their lease lapses.
    let leaving = app.clone();
    let _ = tokio::task::spawn_blocking(move || leaving.unregister_all_sessions()).await;
    match finished {
        Some((grpc_result, http_result)) => {
            grpc_result.map_err(|e| ServiceError::Internal(format!("gRPC server: {e}")))?;
            http_result.map_err(|e| io("HTTP server", e))?;
            tracing::info!("keygrasp stopped");
        }
        None => tracing::warn!("drain deadline passed with connections still open; stopped"),
    }
    Ok(())
}

/// gRPC server reflection (v1 and the v1alpha that older grpcurl versions ask for), listing
/// the planner and the health service.
fn reflection_services() -> Result<
    (
        tonic_reflection::server::v1::ServerReflectionServer<
            impl tonic_reflection::server::v1::ServerReflection,
        >,
        tonic_reflection::server::v1alpha::ServerReflectionServer<
            impl tonic_reflection::server::v1alpha::ServerReflection,
        >,
    ),
    ServiceError,
> {
    let v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(|e| ServiceError::Internal(format!("reflection v1: {e}")))?;
    let v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()
        .map_err(|e| ServiceError::Internal(format!("reflection v1alpha: {e}")))?;
    Ok((v1, v1alpha))
}

async fn set_health(reporter: &tonic_health::server::HealthReporter, serving: bool) {
    if serving {
        reporter
            .set_serving::<GraspPlannerServer<GrpcService>>()
            .await;
    } else {
        reporter
            .set_not_serving::<GraspPlannerServer<GrpcService>>()
            .await;
        reporter
            .set_service_status("", tonic_health::ServingStatus::NotServing)
            .await;
    }
}

/// On `shutdown`: readiness off at once, servers told to stop, and the drain deadline
/// started; when it passes, open streams and plans are ended (see `App::end_drain`).
fn spawn_drain(
    app: Arc<App>,
    health: tonic_health::server::HealthReporter,
    shutdown: impl Future<Output = ()> + Send + 'static,
    stop_tx: watch::Sender<bool>,
) {
    let drain = Duration::from_secs_f64(app.config.drain_deadline_s);
    tokio::spawn(async move {
        shutdown.await;
        app.start_draining();
        set_health(&health, false).await;
        tracing::info!(drain_deadline_s = drain.as_secs_f64(), "draining");
        let _ = stop_tx.send(true);
        tokio::time::sleep(drain).await;
        app.end_drain();
    });
}

/// Keeps gRPC health in step with readiness, which changes after start when the store
/// (a database unreachable at start) is loaded later.
fn spawn_health_watch(
    app: Arc<App>,
    health: tonic_health::server::HealthReporter,
    mut stop: watch::Receiver<bool>,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let mut ticker = tokio::time::interval(Duration::from_millis(250));
        let mut serving = app.is_ready();
        loop {
            let stopped = tokio::select! {
                _ = ticker.tick() => false,
                _ = stop.wait_for(|s| *s) => true,
            };
            if stopped {
                break;
            }
            let now = app.is_ready();
            if now != serving {
                serving = now;
                set_health(&health, now).await;
                tracing::info!(ready = now, "readiness changed");
            }
        }
    })
}

/// Closes idle sessions every `sweep_interval_s` until the stop signal.
fn spawn_sweeper(app: Arc<App>, mut stop: watch::Receiver<bool>) -> tokio::task::JoinHandle<()> {
    let interval = Duration::from_secs_f64(app.config.sessions.sweep_interval_s);
    tokio::spawn(async move {
        let mut ticker = tokio::time::interval(interval);
        loop {
            tokio::select! {
                _ = ticker.tick() => {
                    app.sweep();
                    // Histogram samples wait in the recorder until drained; a server nobody
                    // scrapes must not hold them all.
                    app.metrics.run_upkeep();
                }
                _ = stop.wait_for(|s| *s) => break,
            }
        }
    })
}

/// tonic answers a request it cannot decode with INTERNAL before any handler runs; a
/// malformed message is the client's fault, so the status becomes INVALID_ARGUMENT.
fn malformed_is_invalid_argument<B>(
    mut response: hyper_http::Response<B>,
) -> hyper_http::Response<B> {
    let headers = response.headers_mut();
    let internal = headers
        .get("grpc-status")
        .is_some_and(|v| v.as_bytes() == b"13");
    let decode = headers.get("grpc-message").is_some_and(|v| {
        let m = v.as_bytes();
        m.starts_with(b"failed to decode") || m.starts_with(b"failed%20to%20decode")
    });
    if internal && decode {
        headers.insert("grpc-status", hyper_http::HeaderValue::from_static("3"));
    }
    response
}

/// The HTTP listener with TCP_NODELAY set on every connection it accepts, as the gRPC
/// listener has: a reply written in two segments (headers, then a body such as a plan's
/// surface) would otherwise wait for the client's delayed ACK before its second part left.
fn with_nodelay(
    listener: TcpListener,
) -> impl axum::serve::Listener<Io = tokio::net::TcpStream, Addr = std::net::SocketAddr> {
    use axum::serve::ListenerExt;
    listener.tap_io(|tcp| {
        if let Err(err) = tcp.set_nodelay(true) {
            tracing::debug!(error = %err, "cannot set TCP_NODELAY on an HTTP connection");
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::serve::Listener;

    /// Accepts one loopback connection on `listener` and says whether it has TCP_NODELAY.
    async fn accepted_nodelay<L>(mut listener: L, addr: std::net::SocketAddr) -> bool
    where
        L: Listener<Io = tokio::net::TcpStream>,
    {
        let client = tokio::spawn(tokio::net::TcpStream::connect(addr));
        let (stream, _) = listener.accept().await;
        let _client = client.await.expect("client task").expect("connect");
        stream.nodelay().expect("read TCP_NODELAY")
    }

    #[tokio::test]
    async fn http_connections_are_accepted_with_nodelay() {
        let plain = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = plain.local_addr().expect("address");
        // Without the wrapper the kernel's default (Nagle on) is what a connection gets.
        assert!(!accepted_nodelay(plain, addr).await);
        let wrapped = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = wrapped.local_addr().expect("address");
        assert!(accepted_nodelay(with_nodelay(wrapped), addr).await);
    }
}
