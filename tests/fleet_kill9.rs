//! kill -9 during uploads, on the PostgreSQL store: a real `serve` process takes exemplar
//! uploads from two clients and is killed with SIGKILL at a random moment, round after round.
//! After every kill the database holds the old or the new state of the model, never a mix:
//! the stored model lists exactly the stored exemplars, its version rose by exactly the
//! number of exemplars added, and every acknowledged upload is there.

mod pg_common;
mod spawned;

use rand::{Rng, SeedableRng};
use spawned::{shipped_models, Spawned, ADMIN_TOKEN};
use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::Duration;

const ROUNDS: usize = 4;

fn variant(k: usize) -> serde_json::Value {
    let dir = shipped_models().join("exemplars/screwdriver/tool_use");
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

/// (version, exemplar ids the model lists, exemplar rows) of screwdriver/tool_use.
fn stored(cluster: &pg_common::PgCluster) -> (u64, Vec<String>, Vec<String>) {
    let body = cluster.psql(
        "kill9",
        "SELECT body FROM task_models WHERE class = 'screwdriver' AND task = 'tool_use'",
    );
    let model: serde_json::Value = serde_json::from_str(&body).expect("model body is JSON");
    let listed: Vec<String> = model["exemplar_ids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    let rows = cluster.psql(
        "kill9",
        "SELECT id FROM exemplars WHERE class = 'screwdriver' AND task = 'tool_use' ORDER BY id",
    );
    let rows: Vec<String> = rows.lines().map(str::to_string).collect();
    (model["version"].as_u64().unwrap(), listed, rows)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_writer_leaves_the_old_or_the_new_model_never_a_mix() {
    let cluster = pg_common::PgCluster::start();
    let url = cluster.create_database("kill9");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_keygrasp"))
        .args(["store", "import", "--from"])
        .arg(shipped_models())
        .args(["--to", &url])
        .status()
        .unwrap();
    assert!(status.success());
    let (version0, listed0, rows0) = stored(&cluster);
    assert_eq!(listed0, rows0);

    let work = tempfile::tempdir().unwrap();
    let env = [("KEYGRASP_STORE", url.as_str())];
    let acknowledged = Arc::new(Mutex::new(BTreeSet::<String>::new()));
    let next = Arc::new(Mutex::new(0usize));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(29);
    for round in 0..ROUNDS {
        let server = Spawned::start_with_env(
            &shipped_models(),
            &work.path().join(format!("{round}.outcomes")),
            &work.path().join(format!("{round}.log")),
            &env,
        );
        let url = server.url("/v1/exemplars");
        let mut clients = Vec::new();
        for _ in 0..2 {
            let (url, acknowledged, next) = (url.clone(), acknowledged.clone(), next.clone());
            clients.push(tokio::spawn(async move {
                let http = reqwest::Client::new();
                loop {
                    let k = {
                        let mut n = next.lock().unwrap();
                        *n += 1;
                        *n
                    };
                    let Ok(response) = http
                        .post(&url)
                        .bearer_auth(ADMIN_TOKEN)
                        .json(&variant(k))
                        .send()
                        .await
                    else {
                        return;
                    };
                    // A lost race with the other client is refused, not a failure.
                    if response.status() == 400 || response.status() == 412 {
                        continue;
                    }
                    if response.status() != 201 {
                        return;
                    }
                    let Ok(body) = response.json::<serde_json::Value>().await else {
                        return;
                    };
                    if let Some(id) = body["id"].as_str() {
                        acknowledged.lock().unwrap().insert(id.to_string());
                    }
                }
            }));
        }
        tokio::time::sleep(Duration::from_millis(rng.random_range(200..1500))).await;
        server.kill9();
        for client in clients {
            client.await.unwrap();
        }
        let (version, listed, rows) = stored(&cluster);
        assert_eq!(
            listed, rows,
            "round {round}: the model lists exactly the stored exemplars"
        );
        assert_eq!(
            version - version0,
            (rows.len() - rows0.len()) as u64,
            "round {round}: one version per stored exemplar"
        );
        let rows: BTreeSet<String> = rows.into_iter().collect();
        let acknowledged = acknowledged.lock().unwrap().clone();
        assert!(
            acknowledged.is_subset(&rows),
            "round {round}: acknowledged uploads are stored"
        );
    }
    let added = stored(&cluster).2.len() - rows0.len();
    println!("{ROUNDS} kills, {added} exemplars stored, all consistent");
    assert!(added > 0, "no upload got through: the test tested nothing");
}
