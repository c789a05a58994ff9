//! The keygrasp service: gRPC (`keygrasp.v1.GraspPlanner`, tonic) and HTTP (axum) doors
//! onto one shared core ([`app::App`]), with sessions, metrics, a dashboard and config.
//!
//! This is transport only: it implements no part of the paper. A request is converted and
//! validated ([`convert`]), handed to one `App` method which calls the pipeline off the
//! async runtime, and the answer converted back; every error class maps to a gRPC and an
//! HTTP status in one place ([`errors`]). Start with [`server::run`].
//!
//! ```text
//! robot ──gRPC──▶ grpc.rs ──┐                       ┌─▶ fusion / pipeline::perceive
//!                           ├─▶ app.rs (sessions, ──┼─▶ pipeline::plan
//! admin ──HTTP──▶ http.rs ──┘    model registry)    └─▶ task_model registry (retrain)
//! ```

pub mod api;
pub mod app;
pub mod artefacts;
pub mod config;
pub mod convert;
pub mod dashboard;
pub mod deadline;
pub mod errors;
mod fleet;
pub mod grpc;
pub mod http;
pub mod http_learning;
pub mod metrics;
pub mod models;
pub mod openapi;
pub mod proto;
pub mod server;
pub mod session;
pub mod sessions;

pub use app::App;
pub use config::{LogFormat, ServiceConfig};
pub use errors::ServiceError;
pub use server::{run, run_app};
