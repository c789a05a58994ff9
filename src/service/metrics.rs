//! Prometheus metrics. The recorder is process-global (the `metrics` facade has one), so it
//! is installed once and every server in the process (tests start several) shares it; the
//! handle renders the text format for `GET /metrics`.
//!
//! Names (all prefixed `keygrasp_`): `rpc_requests_total{rpc,code}`,
//! `rpc_duration_seconds{rpc}`, `http_requests_total{route,status}`,
//! `stage_duration_seconds{stage}`, `sessions_open`, `sessions_expired_total`,
//! `frames_fused_total`, `plans_total{mode,model}`, `retrains_total{model,result}`,
//! `retrain_duration_seconds{model}`, `outcomes_total{model,held,task_met}`.

use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle};
use std::sync::OnceLock;
use std::time::Duration;

static HANDLE: OnceLock<Result<PrometheusHandle, String>> = OnceLock::new();

/// Latency buckets, seconds: from 1 ms (a frame of a small render) to 30 s (a retrain).
const BUCKETS_S: [f64; 14] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
];

/// Installs the global recorder on first use and returns its handle. Fails only if another
/// recorder was installed by someone else in this process.
pub fn handle() -> Result<PrometheusHandle, String> {
    HANDLE
        .get_or_init(|| {
            PrometheusBuilder::new()
                .set_buckets(&BUCKETS_S)
                .map_err(|e| e.to_string())?
                .install_recorder()
                .map_err(|e| format!("cannot install the Prometheus recorder: {e}"))
        })
        .clone()
}

/// Records one finished RPC.
pub fn rpc(rpc: &'static str, code: tonic::Code, elapsed: Duration) {
    let code = format!("{code:?}");
    metrics::counter!("keygrasp_rpc_requests_total", "rpc" => rpc, "code" => code).increment(1);
    metrics::histogram!("keygrasp_rpc_duration_seconds", "rpc" => rpc)
        .record(elapsed.as_secs_f64());
}

/// Records one finished HTTP request.
pub fn http(route: &'static str, status: u16, elapsed: Duration) {
    metrics::counter!("keygrasp_http_requests_total", "route" => route, "status" => status.to_string())
        .increment(1);
    metrics::histogram!("keygrasp_http_duration_seconds", "route" => route)
        .record(elapsed.as_secs_f64());
}

/// Records the time of one pipeline stage (milliseconds, as the planner reports them).
pub fn stage_ms(stage: &str, elapsed_ms: f64) {
    metrics::histogram!("keygrasp_stage_duration_seconds", "stage" => stage.to_string())
        .record(elapsed_ms / 1000.0);
}

/// Sets the number of open sessions.
pub fn sessions_open(count: usize) {
    metrics::gauge!("keygrasp_sessions_open").set(count as f64);
}

/// Counts sessions closed by the idle sweeper.
pub fn sessions_expired(count: usize) {
    metrics::counter!("keygrasp_sessions_expired_total").increment(count as u64);
}

/// Counts fused frames.
pub fn frames_fused(count: u64) {
    metrics::counter!("keygrasp_frames_fused_total").increment(count);
}

/// Counts one plan.
pub fn plan(mode: &'static str, model: &str) {
    metrics::counter!("keygrasp_plans_total", "mode" => mode, "model" => model.to_string())
        .increment(1);
}

/// Counts one retrain and its duration.
pub fn retrain(model: &str, ok: bool, elapsed: Duration) {
    let result = if ok { "ok" } else { "error" };
    metrics::counter!("keygrasp_retrains_total", "model" => model.to_string(), "result" => result)
        .increment(1);
    metrics::histogram!("keygrasp_retrain_duration_seconds", "model" => model.to_string())
        .record(elapsed.as_secs_f64());
}

/// Counts one reported outcome.
pub fn outcome(model: &str, held: bool, task_met: bool) {
    metrics::counter!(
        "keygrasp_outcomes_total",
        "model" => model.to_string(),
        "held" => held.to_string(),
        "task_met" => task_met.to_string()
    )
    .increment(1);
}
