//! The Grafana dashboard cannot drift from the code: every metric named in every panel query
//! of `deploy/grafana/dashboards/keygrasp.json` (and every label its matchers select on)
//! must be exported by `/metrics` of the real server binary, both on a fresh server and
//! after one full session (open → stream → plan → outcome → close).

mod spawned;

use keygrasp::service::proto::v1 as pb;
use pb::grasp_planner_client::GraspPlannerClient;
use spawned::{shipped_models, sum_of, Spawned};
use std::collections::{BTreeMap, BTreeSet};

const DASHBOARD: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/deploy/grafana/dashboards/keygrasp.json"
);

/// One metric selector found in a query: the metric and the label names its matchers use.
#[derive(Debug, Clone, PartialEq)]
struct Selector {
    metric: String,
    labels: Vec<String>,
}

const KEYWORDS: [&str; 6] = ["and", "or", "unless", "bool", "offset", "atan2"];
/// Aggregation operators: they may be followed by `by (...)` before their parenthesis.
const AGGREGATIONS: [&str; 12] = [
    "sum",
    "min",
    "max",
    "avg",
    "group",
    "stddev",
    "stdvar",
    "count",
    "count_values",
    "bottomk",
    "topk",
    "quantile",
];
const GROUPING: [&str; 6] = [
    "by",
    "without",
    "on",
    "ignoring",
    "group_left",
    "group_right",
];

/// The metric selectors of one PromQL expression: identifiers that are neither functions,
/// keywords, grouping clauses, numbers nor durations, with their `{...}` label names.
fn selectors(expr: &str) -> Vec<Selector> {
    let chars: Vec<char> = expr.chars().collect();
    let mut out: Vec<Selector> = Vec::new();
    let mut i = 0;
    let skip_ws = |mut j: usize| {
        while j < chars.len() && chars[j].is_whitespace() {
            j += 1;
        }
        j
    };
    while i < chars.len() {
        let c = chars[i];
        if c == '"' || c == '\'' || c == '`' {
            i += 1;
            while i < chars.len() && chars[i] != c {
                i += if chars[i] == '\\' { 2 } else { 1 };
            }
            i += 1;
        } else if c == '[' {
            while i < chars.len() && chars[i] != ']' {
                i += 1;
            }
            i += 1;
        } else if c == '{' {
            // Label matchers of the selector just read: `name op "value"`, comma separated.
            let mut labels = Vec::new();
            i += 1;
            while i < chars.len() && chars[i] != '}' {
                let j = skip_ws(i);
                let start = j;
                let mut k = j;
                while k < chars.len() && (chars[k].is_alphanumeric() || chars[k] == '_') {
                    k += 1;
                }
                if k > start {
                    labels.push(chars[start..k].iter().collect::<String>());
                }
                // Skip the operator and the quoted value.
                let mut m = k;
                while m < chars.len() && chars[m] != '"' && chars[m] != '}' {
                    m += 1;
                }
                if m < chars.len() && chars[m] == '"' {
                    m += 1;
                    while m < chars.len() && chars[m] != '"' {
                        m += if chars[m] == '\\' { 2 } else { 1 };
                    }
                    m += 1;
                }
                let m = skip_ws(m);
                i = if m < chars.len() && chars[m] == ',' {
                    m + 1
                } else {
                    m
                };
            }
            i += 1;
            if let Some(last) = out.last_mut() {
                last.labels.extend(labels);
            }
        } else if c.is_ascii_digit() || c == '.' {
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '.') {
                i += 1;
            }
        } else if c.is_alphabetic() || c == '_' || c == ':' {
            let start = i;
            while i < chars.len()
                && (chars[i].is_alphanumeric() || chars[i] == '_' || chars[i] == ':')
            {
                i += 1;
            }
            let word: String = chars[start..i].iter().collect();
            let next = skip_ws(i);
            if GROUPING.contains(&word.as_str()) {
                if next < chars.len() && chars[next] == '(' {
                    i = next;
                    while i < chars.len() && chars[i] != ')' {
                        i += 1;
                    }
                    i += 1;
                }
            } else if AGGREGATIONS.contains(&word.as_str())
                || (next < chars.len() && chars[next] == '(')
            {
                // An aggregation or a function call.
            } else if !KEYWORDS.contains(&word.as_str()) {
                out.push(Selector {
                    metric: word,
                    labels: Vec::new(),
                });
            }
        } else {
            i += 1;
        }
    }
    out
}

/// Every `expr` anywhere in the dashboard (panels, rows, templating), with the title of the
/// object that holds it.
fn queries(value: &serde_json::Value, title: &str, out: &mut Vec<(String, String)>) {
    match value {
        serde_json::Value::Object(map) => {
            let title = map
                .get("title")
                .and_then(|t| t.as_str())
                .unwrap_or(title)
                .to_string();
            if let Some(expr) = map.get("expr").and_then(|e| e.as_str()) {
                out.push((title.clone(), expr.to_string()));
            }
            for v in map.values() {
                queries(v, &title, out);
            }
        }
        serde_json::Value::Array(items) => items.iter().for_each(|v| queries(v, title, out)),
        _ => {}
    }
}

/// Checks a dashboard against a scrape; the error lists every panel query that names a
/// metric (or a matcher label) the scrape lacks.
fn check(dashboard: &serde_json::Value, metrics_text: &str) -> Result<usize, Vec<String>> {
    let mut labels_of: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (name, labels, _) in spawned::samples(metrics_text) {
        let entry = labels_of.entry(name).or_default();
        entry.extend(labels.into_iter().map(|(k, _)| k));
    }
    let mut found = Vec::new();
    queries(dashboard, "", &mut found);
    let mut problems = Vec::new();
    let mut checked = 0;
    for (title, expr) in &found {
        for sel in selectors(expr) {
            checked += 1;
            match labels_of.get(&sel.metric) {
                None => problems.push(format!(
                    "panel {title:?}: metric {} is not exported (query: {expr})",
                    sel.metric
                )),
                Some(have) => {
                    for label in sel.labels.iter().filter(|l| !have.contains(*l)) {
                        problems.push(format!(
                            "panel {title:?}: metric {} has no label {label:?} (query: {expr})",
                            sel.metric
                        ));
                    }
                }
            }
        }
    }
    if found.is_empty() {
        problems.push("the dashboard holds no query".into());
    }
    if problems.is_empty() {
        Ok(checked)
    } else {
        Err(problems)
    }
}

fn real_dashboard() -> serde_json::Value {
    let text = std::fs::read_to_string(DASHBOARD).expect("read the dashboard");
    serde_json::from_str(&text).expect("the dashboard is JSON")
}

/// Replaces the first panel query with one naming a metric nobody exports.
fn broken_copy(dashboard: &serde_json::Value) -> serde_json::Value {
    let mut text = serde_json::to_string(dashboard).unwrap();
    let at = text
        .find("keygrasp_plans_total")
        .expect("a plans query to break");
    text.replace_range(at..at + "keygrasp_plans_total".len(), "keygrasp_plan_total");
    serde_json::from_str(&text).unwrap()
}

#[test]
fn selectors_are_read_out_of_promql() {
    let got = selectors(
        "histogram_quantile(0.9, sum by (le, stage) (rate(keygrasp_stage_duration_seconds_bucket[5m])))",
    );
    assert_eq!(
        got,
        vec![Selector {
            metric: "keygrasp_stage_duration_seconds_bucket".into(),
            labels: vec![]
        }]
    );
    let got = selectors(
        "sum(keygrasp_outcomes_total{held=\"true\", synthetic!=\"a,b\"}) / clamp_min(sum(x_total offset 5m),1) * 60",
    );
    assert_eq!(got.len(), 2, "{got:?}");
    assert_eq!(got[0].metric, "keygrasp_outcomes_total");
    assert_eq!(got[0].labels, vec!["held", "synthetic"]);
    assert_eq!(got[1].metric, "x_total");
}

#[test]
fn a_query_naming_a_missing_metric_or_label_fails_the_check() {
    let scrape = "# TYPE a_total counter\na_total{model=\"m\"} 0\nb_bucket{le=\"+Inf\"} 0\n";
    let good = serde_json::json!({"panels": [
        {"title": "A", "targets": [{"expr": "sum by (model) (rate(a_total{model=\"m\"}[1m]))"}]},
        {"title": "B", "targets": [{"expr": "histogram_quantile(0.5, rate(b_bucket[5m]))"}]}
    ]});
    assert_eq!(check(&good, scrape), Ok(2));
    let typo = serde_json::json!({"panels": [
        {"title": "A", "targets": [{"expr": "sum(rate(a_totl[1m]))"}]}
    ]});
    let err = check(&typo, scrape).unwrap_err();
    assert!(
        err[0].contains("a_totl") && err[0].contains("\"A\""),
        "{err:?}"
    );
    let label = serde_json::json!({"panels": [
        {"title": "A", "targets": [{"expr": "sum(a_total{synthetic=\"false\"})"}]}
    ]});
    let err = check(&label, scrape).unwrap_err();
    assert!(err[0].contains("synthetic"), "{err:?}");
    // The real dashboard, broken, against a scrape that has every family but the typo.
    let err = check(&broken_copy(&real_dashboard()), scrape).unwrap_err();
    assert!(
        err.iter().any(|p| p.contains("keygrasp_plan_total")),
        "{err:?}"
    );
}

fn frames() -> Vec<pb::Frame> {
    let spec = keygrasp::sim::SceneSpec {
        class: "cup".into(),
        instance: 1,
        seed: 3,
        yaw_rad: 0.3,
        scale: 1.0,
    };
    let render = keygrasp::sim::RenderConfig {
        intrinsics: keygrasp::camera::Intrinsics::d415_at_width(320),
        ..keygrasp::sim::RenderConfig::default()
    };
    let scene = keygrasp::sim::render_scene(&spec, &render).expect("scene");
    scene
        .capture
        .frames
        .iter()
        .map(|f| keygrasp::service::convert::frame_to_pb(f, &Default::default(), true))
        .collect()
}

async fn scrape(server: &Spawned) -> String {
    let response = reqwest::get(server.url("/metrics"))
        .await
        .expect("GET /metrics");
    assert_eq!(response.status(), 200);
    response.text().await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_dashboard_query_is_backed_by_a_metric_of_the_real_server() {
    let log = tempfile::NamedTempFile::new().unwrap();
    let server = Spawned::start(&shipped_models(), log.path());
    let dashboard = real_dashboard();

    // A fresh server already exports every family the dashboard uses, at zero.
    let fresh = scrape(&server).await;
    let checked =
        check(&dashboard, &fresh).unwrap_or_else(|p| panic!("fresh server:\n{}", p.join("\n")));
    assert!(
        checked >= 15,
        "only {checked} selectors found in the dashboard"
    );
    assert_eq!(sum_of(&fresh, "keygrasp_plans_total", &[]), 0.0);
    assert_eq!(sum_of(&fresh, "keygrasp_sessions_expired_total", &[]), 0.0);
    // Every family the server declares is on the first scrape, at zero, with help text.
    let fresh_samples = spawned::samples(&fresh);
    for family in keygrasp::service::metrics::family_names() {
        let count = format!("{family}_count");
        let exported: Vec<f64> = fresh_samples
            .iter()
            .filter(|(n, _, _)| n == family || *n == count)
            .map(|(_, _, v)| *v)
            .collect();
        assert!(
            !exported.is_empty(),
            "{family} is missing from a fresh server's /metrics"
        );
        assert!(
            exported.iter().all(|v| *v == 0.0),
            "{family} is not at zero: {exported:?}"
        );
        assert!(
            fresh.contains(&format!("# HELP {family} ")),
            "{family} has no help text"
        );
    }

    // One full session, its outcome marked synthetic (nothing was executed).
    let mut client = GraspPlannerClient::connect(server.grpc_uri())
        .await
        .unwrap()
        .max_decoding_message_size(64 << 20);
    let id = client
        .open_session(pb::OpenSessionRequest {
            object_class: "cup".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .session_id;
    let wire = frames();
    let requests: Vec<_> = wire
        .iter()
        .map(|f| pb::StreamFramesRequest {
            session_id: id.clone(),
            frame: Some(f.clone()),
        })
        .collect();
    let streamed = client
        .stream_frames(tokio_stream::iter(requests))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(streamed.frames_accepted as usize, wire.len());
    let plan = client
        .plan_grasp(pb::PlanGraspRequest {
            session_id: id.clone(),
            task: "handover".into(),
            max_grasps: 3,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert!(
        !plan.grasps.is_empty(),
        "the cup handover plan found no grasp"
    );
    client
        .report_outcome(pb::ReportOutcomeRequest {
            session_id: id.clone(),
            plan_id: plan.plan_id.clone(),
            grasp_rank: 1,
            held: true,
            task_met: true,
            note: "tests/dashboard_metrics.rs".into(),
            synthetic: true,
            propose_exemplar: false,
        })
        .await
        .unwrap();
    client
        .close_session(pb::CloseSessionRequest { session_id: id })
        .await
        .unwrap();

    let after = scrape(&server).await;
    check(&dashboard, &after).unwrap_or_else(|p| panic!("after a session:\n{}", p.join("\n")));
    assert_eq!(
        sum_of(&after, "keygrasp_frames_fused_total", &[]),
        wire.len() as f64
    );
    assert_eq!(sum_of(&after, "keygrasp_plans_total", &[]), 1.0);
    assert_eq!(
        sum_of(&after, "keygrasp_outcomes_total", &[("synthetic", "true")]),
        1.0
    );
    assert_eq!(
        sum_of(&after, "keygrasp_outcomes_total", &[("synthetic", "false")]),
        0.0
    );
    assert_eq!(sum_of(&after, "keygrasp_sessions_open", &[]), 0.0);
    assert!(
        sum_of(
            &after,
            "keygrasp_http_requests_total",
            &[("route", "/metrics")]
        ) >= 1.0,
        "the first scrape was not counted"
    );

    // The same check on a broken copy fails, naming the missing metric.
    let problems = check(&broken_copy(&dashboard), &after).unwrap_err();
    assert!(
        problems.iter().any(|p| p.contains("keygrasp_plan_total")),
        "{problems:?}"
    );
    server.kill9();
}
