//! Running the service: both listeners, the session sweeper, and graceful shutdown.
//!
//! [`run`] takes listeners that are already bound (so tests bind port 0 and read the port
//! back) and a shutdown future (so `serve` passes ctrl-c/SIGTERM and tests pass a oneshot).
//! When the future resolves, both servers stop accepting connections, finish the requests in
//! flight, and `run` returns.

use super::app::App;
use super::grpc::GrpcService;
use super::proto::v1::grasp_planner_server::GraspPlannerServer;
use super::proto::FILE_DESCRIPTOR_SET;
use super::{config::ServiceConfig, errors::ServiceError, http};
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
    tokio::spawn(async move {
        shutdown.await;
        let _ = stop_tx.send(true);
    });
    let stopped = |mut rx: watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|stop| *stop).await;
    };

    let (health_reporter, health_service) = tonic_health::server::health_reporter();
    let max_message = app.config.max_grpc_message_bytes;
    let planner = GraspPlannerServer::new(GrpcService::new(app.clone()))
        .max_decoding_message_size(max_message)
        .max_encoding_message_size(max_message);
    let reflection_v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(|e| ServiceError::Internal(format!("reflection v1: {e}")))?;
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()
        .map_err(|e| ServiceError::Internal(format!("reflection v1alpha: {e}")))?;
    if app.is_ready() {
        health_reporter
            .set_serving::<GraspPlannerServer<GrpcService>>()
            .await;
    } else {
        health_reporter
            .set_not_serving::<GraspPlannerServer<GrpcService>>()
            .await;
    }

    let grpc = tonic::transport::Server::builder()
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(planner)
        .serve_with_incoming_shutdown(
            tonic::transport::server::TcpIncoming::from(grpc_listener),
            stopped(stop_rx.clone()),
        );
    let http = axum::serve(http_listener, http::router(app.clone()))
        .with_graceful_shutdown(stopped(stop_rx.clone()));

    let sweeper = {
        let app = app.clone();
        let interval = Duration::from_secs_f64(app.config.sessions.sweep_interval_s);
        let mut stop = stop_rx.clone();
        tokio::spawn(async move {
            let mut ticker = tokio::time::interval(interval);
            loop {
                tokio::select! {
                    _ = ticker.tick() => app.sweep(),
                    _ = stop.wait_for(|s| *s) => break,
                }
            }
        })
    };

    tracing::info!(%grpc_addr, %http_addr, ready = app.is_ready(), "keygrasp serving");
    let (grpc_result, http_result) = tokio::join!(grpc, http);
    sweeper.abort();
    grpc_result.map_err(|e| ServiceError::Internal(format!("gRPC server: {e}")))?;
    http_result.map_err(|e| io("HTTP server", e))?;
    tracing::info!("keygrasp stopped");
    Ok(())
}
