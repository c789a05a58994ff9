//! A fleet on one database: real `keygrasp serve` processes on a throwaway PostgreSQL.
//! - `store import` seeds the empty database, and a second import changes nothing;
//! - an upload to replica A is served by replica B (polled with a generous deadline: the
//!   propagation time is measured by `bench_fleet`, never asserted);
//! - with the database stopped, both replicas keep serving their models, an upload is
//!   refused with 503, and a replica started meanwhile is up but not ready;
//! - once the database is back, all three recover without a restart: the late replica turns
//!   ready, uploads are accepted again and every replica serves the newest version.

mod pg_common;
mod spawned;

use spawned::{shipped_models, Spawned, ADMIN_TOKEN};
use std::time::{Duration, Instant};

const CLASS: &str = "screwdriver";
const TASK: &str = "tool_use";
/// Long enough for a loaded CI machine; the loop ends as soon as the condition holds.
const DEADLINE: Duration = Duration::from_secs(90);

fn import(url: &str) -> String {
    store_command(&[
        "import",
        "--from",
        &shipped_models().display().to_string(),
        "--to",
        url,
    ])
}

fn store_command(args: &[&str]) -> String {
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_keygrasp"))
        .arg("store")
        .args(args)
        .env_remove("KEYGRASP_STORE")
        .output()
        .expect("run keygrasp store import");
    let stdout = String::from_utf8_lossy(&output.stdout).to_string();
    assert!(
        output.status.success(),
        "store {args:?} failed: {stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        !stdout.contains(pg_common::PASSWORD),
        "the password is printed: {stdout}"
    );
    stdout
}

async fn wait_for<F, Fut>(what: &str, mut check: F)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let start = Instant::now();
    while start.elapsed() < DEADLINE {
        if check().await {
            return;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    panic!("{what}: not within {DEADLINE:?}");
}

async fn served_version(http: &reqwest::Client, server: &Spawned) -> Option<u64> {
    let url = server.url(&format!("/v1/models/{CLASS}/{TASK}"));
    let response = http.get(url).send().await.ok()?;
    if response.status() != 200 {
        return None;
    }
    response.json::<serde_json::Value>().await.ok()?["version"].as_u64()
}

async fn ready(http: &reqwest::Client, server: &Spawned) -> u16 {
    match http.get(server.url("/readyz")).send().await {
        Ok(r) => r.status().as_u16(),
        Err(_) => 0,
    }
}

/// A distinct exemplar: a shipped one with its grasp points moved by `k` × 0.1 mm.
fn variant(k: usize) -> serde_json::Value {
    let dir = shipped_models().join("exemplars").join(CLASS).join(TASK);
    let first = std::fs::read_dir(dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let mut exemplar: serde_json::Value =
        serde_json::from_slice(&std::fs::read(first).unwrap()).unwrap();
    for p in exemplar["grasp_points"].as_array_mut().unwrap() {
        let x = p[0].as_f64().unwrap();
        p[0] = (x + k as f64 * 1e-4).into();
    }
    exemplar["id"] = "".into();
    exemplar
}

async fn upload(http: &reqwest::Client, server: &Spawned, k: usize) -> (u16, serde_json::Value) {
    let response = http
        .post(server.url("/v1/exemplars"))
        .bearer_auth(ADMIN_TOKEN)
        .json(&variant(k))
        .send()
        .await
        .expect("upload request");
    let status = response.status().as_u16();
    (status, response.json().await.unwrap_or_default())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replicas_share_models_and_survive_a_database_restart() {
    let cluster = pg_common::PgCluster::start();
    let url = cluster.create_database("fleet");
    let first = import(&url);
    assert!(first.contains("models written"), "{first}");
    let again = import(&url);
    assert!(
        again.contains(" 0 models written"),
        "a second import changed something: {again}"
    );

    let work = tempfile::tempdir().unwrap();
    let store_env = cluster.url_without_password("fleet");
    let env = [
        ("KEYGRASP_STORE", store_env.as_str()),
        ("KEYGRASP_DB_PASSWORD", pg_common::PASSWORD),
    ];
    let start = |name: &str| {
        Spawned::start_with_env(
            &shipped_models(),
            &work.path().join(format!("{name}.outcomes")),
            &work.path().join(format!("{name}.log")),
            &env,
        )
    };
    let a = start("a");
    let b = start("b");
    let http = reqwest::Client::new();
    for server in [&a, &b] {
        wait_for("replica ready", || async {
            ready(&http, server).await == 200
        })
        .await;
    }
    let before = served_version(&http, &b).await.expect("B serves the model");

    let (status, body) = upload(&http, &a, 1).await;
    assert_eq!(status, 201, "upload to A: {body}");
    let version = body["version"].as_u64().unwrap();
    assert_eq!(version, before + 1);
    wait_for("B serves A's new version", || async {
        served_version(&http, &b).await == Some(version)
    })
    .await;
    // B took the model in; it did not retrain (only A logged a retrain).
    assert!(!b.log().contains("exemplar added, model swapped in"));
    assert!(
        b.log().contains("model reloaded from the database"),
        "{}",
        b.log()
    );
    let id = body["id"].as_str().unwrap();
    let on_b = http
        .get(b.url(&format!("/v1/exemplars/{id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(on_b.status(), 200, "B reads the exemplar A stored");

    // The database goes away.
    cluster.stop();
    let c = start("c");
    assert_eq!(
        ready(&http, &c).await,
        503,
        "a replica without its database is not ready"
    );
    wait_for("B refuses uploads while the database is away", || async {
        upload(&http, &b, 2).await.0 == 503
    })
    .await;
    for server in [&a, &b] {
        assert_eq!(
            served_version(&http, server).await,
            Some(version),
            "last models still served"
        );
        assert_eq!(ready(&http, server).await, 200);
    }

    // It comes back: no replica is restarted.
    cluster.restart();
    wait_for("C turns ready", || async { ready(&http, &c).await == 200 }).await;
    let newest = std::sync::Mutex::new(version);
    wait_for("A accepts uploads again", || async {
        let (status, body) = upload(&http, &a, 3).await;
        if status == 201 {
            *newest.lock().unwrap() = body["version"].as_u64().unwrap_or(0);
        }
        status == 201
    })
    .await;
    let newest = *newest.lock().unwrap();
    assert_eq!(newest, version + 1);
    for server in [&b, &c] {
        wait_for("every replica serves the newest version", || async {
            served_version(&http, server).await == Some(newest)
        })
        .await;
    }
}
