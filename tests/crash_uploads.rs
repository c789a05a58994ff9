//! Durability under kill -9: the real server binary takes exemplar uploads from several
//! clients at once and is killed with SIGKILL at a random moment, then restarted, round
//! after round on one store. After every restart:
//! - every exemplar whose upload was acknowledged is stored and served;
//! - no temporary file is left anywhere in the store;
//! - the index is consistent: each model's `exemplar_ids` equals its exemplar files, and
//!   `/v1/models` says the same.

mod spawned;

use rand::{Rng, SeedableRng};
use spawned::{copy_tree, shipped_models, Spawned, ADMIN_TOKEN};
use std::collections::BTreeSet;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

const ROUNDS: usize = 6;
const CLIENTS: usize = 3;
const CLASS: &str = "screwdriver";
const TASK: &str = "tool_use";

/// A distinct, valid exemplar: the shipped one with its grasp points moved by `k` × 0.1 mm.
fn variant(shipped: &serde_json::Value, k: usize) -> serde_json::Value {
    let mut exemplar = shipped.clone();
    let shift = k as f64 * 1e-4;
    if let Some(points) = exemplar["grasp_points"].as_array_mut() {
        for p in points.iter_mut() {
            if let Some(x) = p[0].as_f64() {
                p[0] = (x + shift).into();
            }
        }
    }
    exemplar["id"] = String::new().into();
    exemplar
}

fn files_named(root: &Path, pred: &dyn Fn(&str) -> bool, out: &mut Vec<String>) {
    for entry in std::fs::read_dir(root).unwrap() {
        let entry = entry.unwrap();
        let path = entry.path();
        if entry.file_type().unwrap().is_dir() {
            files_named(&path, pred, out);
        } else if pred(&entry.file_name().to_string_lossy()) {
            out.push(path.display().to_string());
        }
    }
}

fn stored_ids(models: &Path) -> BTreeSet<String> {
    std::fs::read_dir(models.join("exemplars").join(CLASS).join(TASK))
        .unwrap()
        .filter_map(|e| {
            let name = e.unwrap().file_name().to_string_lossy().to_string();
            name.strip_suffix(".json")
                .filter(|_| !name.starts_with('.'))
                .map(str::to_string)
        })
        .collect()
}

fn model_ids(models: &Path) -> BTreeSet<String> {
    let path = models
        .join("task_models")
        .join(CLASS)
        .join(format!("{TASK}.json"));
    let model: serde_json::Value =
        serde_json::from_slice(&std::fs::read(path).unwrap()).expect("model file is whole JSON");
    model["exemplar_ids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect()
}

async fn check_restarted(server: &Spawned, models: &Path, acknowledged: &BTreeSet<String>) {
    let mut temps = Vec::new();
    files_named(models, &|n| n.contains(".tmp-"), &mut temps);
    assert!(
        temps.is_empty(),
        "temporary files left: {temps:?}\n{}",
        server.log()
    );

    let on_disk = stored_ids(models);
    let missing: Vec<_> = acknowledged.difference(&on_disk).collect();
    assert!(missing.is_empty(), "acknowledged but lost: {missing:?}");
    assert_eq!(
        model_ids(models),
        on_disk,
        "the model index lags its exemplar files\n{}",
        server.log()
    );

    let http = reqwest::Client::new();
    let row: serde_json::Value = http
        .get(server.url(&format!("/v1/models/{CLASS}/{TASK}")))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let served: BTreeSet<String> = row["exemplar_ids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(served, on_disk, "{row}");
    for id in acknowledged {
        let status = http
            .get(server.url(&format!("/v1/exemplars/{id}")))
            .send()
            .await
            .unwrap()
            .status();
        assert_eq!(status, 200, "acknowledged exemplar {id} is not served");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn acknowledged_uploads_survive_kill_9_and_the_index_follows_the_files() {
    let store = tempfile::tempdir().unwrap();
    let models = store.path().join("models");
    copy_tree(&shipped_models(), &models);
    let shipped_dir = models.join("exemplars").join(CLASS).join(TASK);
    let first = std::fs::read_dir(&shipped_dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let shipped: serde_json::Value =
        serde_json::from_slice(&std::fs::read(first).unwrap()).unwrap();

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
    let acknowledged = Arc::new(Mutex::new(BTreeSet::<String>::new()));
    let next_variant = Arc::new(Mutex::new(1usize));
    let mut attempted = 0usize;
    let log = tempfile::tempdir().unwrap();
    for round in 0..ROUNDS {
        let server = Spawned::start(&models, &log.path().join(format!("round{round}.log")));
        let snapshot = acknowledged.lock().unwrap().clone();
        check_restarted(&server, &models, &snapshot).await;

        let url = server.url("/v1/exemplars");
        let mut tasks = Vec::new();
        for _ in 0..CLIENTS {
            let (url, shipped) = (url.clone(), shipped.clone());
            let (acknowledged, next_variant) = (acknowledged.clone(), next_variant.clone());
            tasks.push(tokio::spawn(async move {
                let http = reqwest::Client::new();
                let mut sent = 0usize;
                loop {
                    let k = {
                        let mut next = next_variant.lock().unwrap();
                        *next += 1;
                        *next
                    };
                    sent += 1;
                    let response = http
                        .post(&url)
                        .bearer_auth(ADMIN_TOKEN)
                        .json(&variant(&shipped, k))
                        .send()
                        .await;
                    let Ok(response) = response else { return sent };
                    if response.status() != 201 {
                        return sent;
                    }
                    let Ok(body) = response.json::<serde_json::Value>().await else {
                        return sent;
                    };
                    if let Some(id) = body["id"].as_str() {
                        acknowledged.lock().unwrap().insert(id.to_string());
                    }
                }
            }));
        }
        let delay_ms = rng.random_range(150..1500);
        tokio::time::sleep(Duration::from_millis(delay_ms)).await;
        server.kill9();
        for task in tasks {
            attempted += task.await.unwrap();
        }
    }
    let server = Spawned::start(&models, &log.path().join("final.log"));
    let acknowledged = acknowledged.lock().unwrap().clone();
    check_restarted(&server, &models, &acknowledged).await;
    let present = stored_ids(&models).intersection(&acknowledged).count();
    // What the restarts had to put right (from the servers' logs).
    let (mut refits, mut temps) = (0, 0);
    for entry in std::fs::read_dir(log.path()).unwrap() {
        let text = std::fs::read_to_string(entry.unwrap().path()).unwrap_or_default();
        refits += text.matches("it lagged its exemplar files").count();
        temps += text.matches("removed a stale temporary file").count();
    }
    println!(
        "crash test: {ROUNDS} kill -9 rounds, {attempted} uploads sent, {} acknowledged, \
         {present} present after restart; restarts refitted {refits} lagging model(s) and \
         removed {temps} stale temporary file(s)",
        acknowledged.len()
    );
    assert!(
        !acknowledged.is_empty(),
        "no upload was acknowledged: the test exercised nothing"
    );
    assert_eq!(present, acknowledged.len());
}
