//! Prometheus metrics. The recorder is process-global (the `metrics` facade has one), so it
//! is installed once and every server in the process (tests start several) shares it; the
//! handle renders the text format for `GET /metrics`.
//!
//! Every family is described (help text with its unit) and registered when the recorder is
//! installed, and every series whose labels are known at start (each RPC, route, stage and
//! loaded model) is registered at zero by [`register_models`]. A dashboard panel therefore
//! shows 0 on a quiet server instead of "No data", and a query that names a metric the
//! server does not have can be told apart from a server that has seen no traffic.
//!
//! Families (all prefixed `keygrasp_`): `rpc_requests_total{rpc,code}`,
//! `rpc_duration_seconds{rpc}`, `http_requests_total{route,status}`,
//! `http_duration_seconds{route}`, `stage_duration_seconds{stage}`, `sessions_open`,
//! `sessions_expired_total`, `frames_fused_total`, `plans_total{mode,model}`,
//! `retrains_total{model,result}`, `retrain_duration_seconds{model}`,
//! `outcomes_total{model,held,task_met,synthetic}`, `store_duration_seconds{op}`,
//! `store_events_total{event}`, `store_offline`, `models_reloaded_total{model}`.

use metrics::Unit;
use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle};
use std::sync::OnceLock;
use std::time::Duration;

static HANDLE: OnceLock<Result<PrometheusHandle, String>> = OnceLock::new();

/// The HTTP path that serves the text exposition (the Prometheus config and the K8s
/// annotations must name the same one).
pub const METRICS_PATH: &str = "/metrics";

/// Latency buckets, seconds: from 1 ms (a frame of a small render) to 30 s (a retrain).
const BUCKETS_S: [f64; 14] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
];

/// Every gRPC method of `keygrasp.v1.GraspPlanner`, as the `rpc` label names it.
pub const RPCS: [&str; 6] = [
    "OpenSession",
    "StreamFrames",
    "PlanGrasp",
    "ReportOutcome",
    "CloseSession",
    "ListModels",
];

/// Every HTTP route pattern, as the `route` label names it (`other` for unknown paths).
pub const HTTP_ROUTES: [&str; 19] = [
    "/",
    "/plans/{plan_id}/heatmap.png",
    "/plans/{plan_id}/surface.ply",
    "/healthz",
    "/readyz",
    METRICS_PATH,
    "/openapi.json",
    "/v1/models",
    "/v1/models/{class}/{task}",
    "/v1/exemplars",
    "/v1/exemplars/{id}",
    "/v1/proposals",
    "/v1/proposals/{id}/approve",
    "/v1/proposals/{id}/reject",
    "/v1/outcomes",
    "/v1/calibration",
    "/v1/calibration/{class}/{task}/reliability.png",
    "/v1/hold-calibration/{class}/reliability.png",
    "other",
];

/// The pipeline stages the service times (the planner's own stages, fusion and perception).
pub const STAGES: [&str; 8] = [
    "fuse",
    "perceive",
    "perceive_reused",
    "setup",
    "sampling",
    "candidates",
    "optimisation",
    "total",
];

/// One metric family: name, kind, unit and help text.
struct Family {
    name: &'static str,
    kind: Kind,
    unit: Unit,
    help: &'static str,
}

#[derive(Clone, Copy)]
enum Kind {
    Counter,
    Gauge,
    Histogram,
}

const FAMILIES: [Family; 18] = [
    Family {
        name: "keygrasp_rpc_requests_total",
        kind: Kind::Counter,
        unit: Unit::Count,
        help: "Finished gRPC calls, by method and status code (count).",
    },
    Family {
        name: "keygrasp_rpc_duration_seconds",
        kind: Kind::Histogram,
        unit: Unit::Seconds,
        help: "Wall time of a gRPC call, by method (seconds).",
    },
    Family {
        name: "keygrasp_http_requests_total",
        kind: Kind::Counter,
        unit: Unit::Count,
        help: "Finished HTTP requests, by route pattern and status (count).",
    },
    Family {
        name: "keygrasp_http_duration_seconds",
        kind: Kind::Histogram,
        unit: Unit::Seconds,
        help: "Wall time of an HTTP request, by route pattern (seconds).",
    },
    Family {
        name: "keygrasp_stage_duration_seconds",
        kind: Kind::Histogram,
        unit: Unit::Seconds,
        help: "Wall time of one pipeline stage (fusion, perception, planning steps) (seconds).",
    },
    Family {
        name: "keygrasp_sessions_open",
        kind: Kind::Gauge,
        unit: Unit::Count,
        help: "Sessions open now (count).",
    },
    Family {
        name: "keygrasp_sessions_expired_total",
        kind: Kind::Counter,
        unit: Unit::Count,
        help: "Sessions closed by the idle sweeper (count).",
    },
    Family {
        name: "keygrasp_frames_fused_total",
        kind: Kind::Counter,
        unit: Unit::Count,
        help: "RGB-D frames fused into a session's pSDF grid (count).",
    },
    Family {
        name: "keygrasp_plans_total",
        kind: Kind::Counter,
        unit: Unit::Count,
        help: "Plans answered, by mode and model@version (count).",
    },
    Family {
        name: "keygrasp_retrains_total",
        kind: Kind::Counter,
        unit: Unit::Count,
        help:
            "Task-model refits after an exemplar upload or deletion, by model and result (count).",
    },
    Family {
        name: "keygrasp_retrain_duration_seconds",
        kind: Kind::Histogram,
        unit: Unit::Seconds,
        help: "Wall time of a task-model refit, by model (seconds).",
    },
    Family {
        name: "keygrasp_outcomes_total",
        kind: Kind::Counter,
        unit: Unit::Count,
        help: "Grasp outcomes reported, by model@version, held, task_met and synthetic \
               (synthetic: made up by a tool, never used to calibrate) (count).",
    },
    Family {
        name: "keygrasp_stored_outcomes",
        kind: Kind::Gauge,
        unit: Unit::Count,
        help: "Outcomes in the durable store (kept across restarts), by model \
               (class/task@version) and kind: reported (real), success (held and task met), \
               synthetic (count).",
    },
    Family {
        name: "keygrasp_calibration_error",
        kind: Kind::Gauge,
        unit: Unit::Count,
        help: "Expected calibration error (10 fixed bins) of the success probabilities the \
               server gave, against the real outcomes reported for them, by model \
               (class/task@version); 0 until a real outcome is reported (ratio).",
    },
    Family {
        name: "keygrasp_store_duration_seconds",
        kind: Kind::Histogram,
        unit: Unit::Seconds,
        help: "Wall time of a call to the run-time state store (open, catch_up), by \
               operation (seconds).",
    },
    Family {
        name: "keygrasp_store_events_total",
        kind: Kind::Counter,
        unit: Unit::Count,
        help: "Events of the database listener: connected, changed (a model notification), \
               lost (count).",
    },
    Family {
        name: "keygrasp_store_offline",
        kind: Kind::Gauge,
        unit: Unit::Count,
        help: "1 while the database is lost (or not reached yet) and the replica serves its \
               last models read-only, 0 while the store is reachable (count).",
    },
    Family {
        name: "keygrasp_models_reloaded_total",
        kind: Kind::Counter,
        unit: Unit::Count,
        help: "Model versions committed by another replica and swapped in here, by model \
               (count).",
    },
];

/// Installs the global recorder on first use, describes and registers every family, and
/// returns the handle. Fails only if another recorder was installed by someone else in this
/// process.
pub fn handle() -> Result<PrometheusHandle, String> {
    HANDLE
        .get_or_init(|| {
            let handle = PrometheusBuilder::new()
                .set_buckets(&BUCKETS_S)
                .map_err(|e| e.to_string())?
                .install_recorder()
                .map_err(|e| format!("cannot install the Prometheus recorder: {e}"))?;
            describe_and_register();
            Ok(handle)
        })
        .clone()
}

/// The names of every metric family the server exports.
pub fn family_names() -> Vec<&'static str> {
    FAMILIES.iter().map(|f| f.name).collect()
}

fn describe_and_register() {
    for family in &FAMILIES {
        match family.kind {
            Kind::Counter => metrics::describe_counter!(family.name, family.unit, family.help),
            Kind::Gauge => metrics::describe_gauge!(family.name, family.unit, family.help),
            Kind::Histogram => {
                metrics::describe_histogram!(family.name, family.unit, family.help)
            }
        }
    }
    // Label-free families and the series whose labels are fixed by the code.
    metrics::gauge!("keygrasp_sessions_open").set(0.0);
    let _ = metrics::counter!("keygrasp_sessions_expired_total");
    let _ = metrics::counter!("keygrasp_frames_fused_total");
    for rpc in RPCS {
        let _ = metrics::counter!("keygrasp_rpc_requests_total", "rpc" => rpc, "code" => "Ok");
        let _ = metrics::histogram!("keygrasp_rpc_duration_seconds", "rpc" => rpc);
    }
    for route in HTTP_ROUTES {
        let _ =
            metrics::counter!("keygrasp_http_requests_total", "route" => route, "status" => "200");
        let _ = metrics::histogram!("keygrasp_http_duration_seconds", "route" => route);
    }
    for stage in STAGES {
        let _ = metrics::histogram!("keygrasp_stage_duration_seconds", "stage" => stage);
    }
    let _ = metrics::counter!("keygrasp_plans_total", "mode" => "baseline", "model" => "baseline");
    for op in ["open", "catch_up"] {
        let _ = metrics::histogram!("keygrasp_store_duration_seconds", "op" => op);
    }
    for event in ["connected", "changed", "lost"] {
        let _ = metrics::counter!("keygrasp_store_events_total", "event" => event);
    }
    metrics::gauge!("keygrasp_store_offline").set(0.0);
}

/// Records one timed store call.
pub fn store_call(op: &'static str, elapsed: Duration) {
    metrics::histogram!("keygrasp_store_duration_seconds", "op" => op)
        .record(elapsed.as_secs_f64());
}

/// Counts one listener event.
pub fn store_event(event: &crate::store::StoreEvent) {
    let name = match event {
        crate::store::StoreEvent::Connected => "connected",
        crate::store::StoreEvent::Changed { .. } => "changed",
        crate::store::StoreEvent::ClassChanged { .. } => "class_changed",
        crate::store::StoreEvent::OutcomeAdded { .. } => "outcome_added",
        crate::store::StoreEvent::Lost(_) => "lost",
    };
    metrics::counter!("keygrasp_store_events_total", "event" => name).increment(1);
}

/// Whether the store is reachable.
pub fn store_online(online: bool) {
    metrics::gauge!("keygrasp_store_offline").set(if online { 0.0 } else { 1.0 });
}

/// Counts a model version swapped in from another replica.
pub fn model_reloaded(model: &str) {
    metrics::counter!("keygrasp_models_reloaded_total", "model" => model.to_string()).increment(1);
}

/// Registers at zero the series of every loaded model, given as (`class/task`, version):
/// plans, outcomes (every held × task_met × synthetic), retrains and their durations.
pub fn register_models(models: &[(String, u64)]) {
    for (model_id, version) in models {
        let versioned = format!("{model_id}@{version}");
        let _ = metrics::counter!(
            "keygrasp_plans_total",
            "mode" => "task_model",
            "model" => versioned.clone()
        );
        for held in [false, true] {
            for task_met in [false, true] {
                for synthetic in [false, true] {
                    let _ = outcome_counter(&versioned, held, task_met, synthetic);
                }
            }
        }
        for result in ["ok", "error"] {
            let _ = metrics::counter!(
                "keygrasp_retrains_total",
                "model" => model_id.clone(),
                "result" => result
            );
        }
        let _ =
            metrics::histogram!("keygrasp_retrain_duration_seconds", "model" => model_id.clone());
        let _ = metrics::counter!("keygrasp_models_reloaded_total", "model" => model_id.clone());
        let label = format!("{model_id}@{version}");
        for kind in ["reported", "success", "synthetic"] {
            let _ = metrics::gauge!("keygrasp_stored_outcomes", "model" => label.clone(), "kind" => kind);
        }
        let _ = metrics::gauge!("keygrasp_calibration_error", "model" => label);
    }
}

/// Sets the stored-outcome gauges of every key the durable store holds.
pub fn register_stored_outcomes(store: &crate::outcomes::OutcomeStore) {
    for (key, counts) in store.counts() {
        stored_outcomes(key, counts);
        if let Some(ece) = store.calibration_error(key) {
            calibration_error(key, ece);
        }
    }
}

/// Sets one key's stored-outcome gauges.
pub fn stored_outcomes(key: &crate::outcomes::OutcomeKey, counts: &crate::outcomes::OutcomeCounts) {
    let label = format!("{}@{}", key.model_id, key.model_version);
    for (kind, n) in [
        ("reported", counts.reported),
        ("success", counts.success),
        ("synthetic", counts.synthetic),
    ] {
        metrics::gauge!("keygrasp_stored_outcomes", "model" => label.clone(), "kind" => kind)
            .set(n as f64);
    }
}

/// Sets one key's calibration error.
pub fn calibration_error(key: &crate::outcomes::OutcomeKey, ece: f64) {
    let label = format!("{}@{}", key.model_id, key.model_version);
    metrics::gauge!("keygrasp_calibration_error", "model" => label).set(ece);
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

/// Counts one reported outcome; a synthetic one (made up by a tool) under its own label.
pub fn outcome(model: &str, held: bool, task_met: bool, synthetic: bool) {
    outcome_counter(model, held, task_met, synthetic).increment(1);
}

fn outcome_counter(model: &str, held: bool, task_met: bool, synthetic: bool) -> metrics::Counter {
    metrics::counter!(
        "keygrasp_outcomes_total",
        "model" => model.to_string(),
        "held" => held.to_string(),
        "task_met" => task_met.to_string(),
        "synthetic" => synthetic.to_string()
    )
}
