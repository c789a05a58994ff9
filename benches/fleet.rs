//! Propagation time across a fleet: two real `keygrasp serve` processes on a throwaway
//! PostgreSQL; 20 exemplar uploads to replica A, each timed from A's 201 answer until
//! replica B's `/v1/models` shows the new version (polled every 2 ms). Prints p50 and max.
//! Then 20 class definitions added with plain SQL, each timed from `psql`'s return (the
//! commit) until B lists the class; and the cost of the session registry on OpenSession:
//! 200 OpenSession calls (each closed again) on A against 200 on a replica with the
//! directory store (no registry), p50 and p95 of the call as the client sees it.
//!
//! `cargo bench --bench fleet` (release build of the server). Needs PostgreSQL's initdb and
//! pg_ctl, as the store tests do.

#[path = "../tests/pg_common/mod.rs"]
mod pg_common;
#[path = "../tests/spawned/mod.rs"]
mod spawned;

use keygrasp::service::proto::v1 as pb;
use pb::grasp_planner_client::GraspPlannerClient;
use spawned::{copy_tree, shipped_models, Spawned, ADMIN_TOKEN};
use std::time::{Duration, Instant};

const UPLOADS: usize = 20;
const CLASSES: usize = 20;
const OPENS: usize = 200;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

async fn lists_class(http: &reqwest::Client, server: &Spawned, class: &str) -> bool {
    let Ok(r) = http.get(server.url("/v1/models")).send().await else {
        return false;
    };
    r.text()
        .await
        .is_ok_and(|t| t.contains(&format!("\"{class}\"")))
}

/// OpenSession latency (ms, sorted) of `OPENS` calls on `server`, each session closed.
async fn open_latencies(server: &Spawned) -> Vec<f64> {
    let mut client = GraspPlannerClient::connect(server.grpc_uri())
        .await
        .expect("connect");
    let mut times = Vec::with_capacity(OPENS);
    for _ in 0..OPENS {
        let started = Instant::now();
        let id = client
            .open_session(pb::OpenSessionRequest {
                object_class: "cup".into(),
                ..Default::default()
            })
            .await
            .expect("open")
            .into_inner()
            .session_id;
        times.push(started.elapsed().as_secs_f64() * 1e3);
        client
            .close_session(pb::CloseSessionRequest { session_id: id })
            .await
            .expect("close");
    }
    times.sort_by(f64::total_cmp);
    times
}

fn variant(k: usize) -> serde_json::Value {
    let dir = shipped_models().join("exemplars/screwdriver/tool_use");
    let first = std::fs::read_dir(dir)
        .expect("shipped exemplars")
        .next()
        .expect("one exemplar")
        .expect("dir entry")
        .path();
    let mut exemplar: serde_json::Value =
        serde_json::from_slice(&std::fs::read(first).expect("read")).expect("json");
    if let Some(points) = exemplar["grasp_points"].as_array_mut() {
        for p in points {
            let x = p[0].as_f64().unwrap_or(0.0);
            p[0] = (x + k as f64 * 1e-4).into();
        }
    }
    exemplar["id"] = "".into();
    exemplar
}

async fn version_on(http: &reqwest::Client, server: &Spawned) -> Option<u64> {
    let r = http
        .get(server.url("/v1/models/screwdriver/tool_use"))
        .send()
        .await
        .ok()?;
    r.json::<serde_json::Value>().await.ok()?["version"].as_u64()
}

fn main() {
    let cluster = pg_common::PgCluster::start();
    let url = cluster.create_database("bench");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_keygrasp"))
        .args(["store", "import", "--from"])
        .arg(shipped_models())
        .args(["--to", &url])
        .status()
        .expect("run store import");
    assert!(status.success(), "store import failed");
    let work = tempfile::tempdir().expect("tempdir");
    let env = [("KEYGRASP_STORE", url.as_str())];
    let start = |name: &str| {
        Spawned::start_with_env(
            &shipped_models(),
            &work.path().join(format!("{name}.outcomes")),
            &work.path().join(format!("{name}.log")),
            &env,
        )
    };
    let (a, b) = (start("a"), start("b"));
    let runtime = tokio::runtime::Runtime::new().expect("runtime");
    let mut propagation_ms = runtime.block_on(async {
        let http = reqwest::Client::new();
        let mut times = Vec::new();
        for k in 1..=UPLOADS {
            let response = http
                .post(a.url("/v1/exemplars"))
                .bearer_auth(ADMIN_TOKEN)
                .json(&variant(k))
                .send()
                .await
                .expect("upload");
            assert_eq!(response.status(), 201, "upload {k}");
            let acked = Instant::now();
            let body: serde_json::Value = response.json().await.expect("body");
            let version = body["version"].as_u64().expect("version");
            let deadline = acked + Duration::from_secs(60);
            while version_on(&http, &b).await != Some(version) {
                assert!(
                    Instant::now() < deadline,
                    "B never served version {version}"
                );
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
            times.push(acked.elapsed().as_secs_f64() * 1e3);
        }
        times
    });
    propagation_ms.sort_by(f64::total_cmp);
    let p50 = propagation_ms[propagation_ms.len() / 2];
    let max = propagation_ms[propagation_ms.len() - 1];
    println!(
        "fleet propagation A upload acknowledged -> B serves the version, {UPLOADS} uploads: \
         p50 {p50:.1} ms, max {max:.1} ms"
    );

    let mut class_ms = runtime.block_on(async {
        let http = reqwest::Client::new();
        let mut times = Vec::new();
        for k in 1..=CLASSES {
            let name = format!("bench{k}");
            cluster.psql(
                "bench",
                &format!(
                    "INSERT INTO classes (name, body) SELECT '{name}', \
                     regexp_replace(body, '\"name\": \"cup\"', '\"name\": \"{name}\"') \
                     FROM classes WHERE name = 'cup'"
                ),
            );
            let committed = Instant::now();
            let deadline = committed + Duration::from_secs(60);
            while !lists_class(&http, &b, &name).await {
                assert!(Instant::now() < deadline, "B never listed class {name}");
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
            times.push(committed.elapsed().as_secs_f64() * 1e3);
        }
        times
    });
    class_ms.sort_by(f64::total_cmp);
    println!(
        "fleet class change committed -> B serves the class, {CLASSES} classes: \
         p50 {:.1} ms, max {:.1} ms",
        percentile(&class_ms, 0.5),
        class_ms[class_ms.len() - 1]
    );

    let models = work.path().join("dir-models");
    copy_tree(&shipped_models(), &models);
    let d = Spawned::start(&models, &work.path().join("d.log"));
    let (registry, directory) = runtime.block_on(async {
        // Warm both (connections, allocator) before timing.
        let _ = open_latencies(&a).await;
        let _ = open_latencies(&d).await;
        (open_latencies(&a).await, open_latencies(&d).await)
    });
    println!(
        "OpenSession, {OPENS} calls: with the session registry (PostgreSQL store) p50 {:.2} ms, \
         p95 {:.2} ms; directory store (no registry) p50 {:.2} ms, p95 {:.2} ms",
        percentile(&registry, 0.5),
        percentile(&registry, 0.95),
        percentile(&directory, 0.5),
        percentile(&directory, 0.95)
    );
}
