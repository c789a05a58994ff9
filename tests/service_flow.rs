//! The whole product over the wire on an unseen cup (sim instance 1, 320×180 renders): open
//! → 4 frames → plan → report outcome → close; upload an exemplar → the model version goes
//! up → the next plan uses it; restart on the same models directory → it is still there.
//! The task is handover: the planner finds no pour grasp on this low-resolution capture (a
//! known problem, see the README), and the flow needs a grasp to report an outcome on.

mod service_common;

use keygrasp::service::proto::v1 as pb;
use service_common::{open, stream, test_config, wire_frames, TestServer, ADMIN_TOKEN};
use std::path::Path;
use tonic::Code;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

async fn plan(
    client: &mut keygrasp::service::proto::v1::grasp_planner_client::GraspPlannerClient<
        tonic::transport::Channel,
    >,
    session_id: &str,
    task: &str,
) -> Result<pb::PlanGraspResponse, tonic::Status> {
    let mut request = tonic::Request::new(pb::PlanGraspRequest {
        session_id: session_id.into(),
        task: task.into(),
        max_grasps: 3,
        seed: 1,
        ..Default::default()
    });
    request.set_timeout(std::time::Duration::from_secs(120));
    client.plan_grasp(request).await.map(|r| r.into_inner())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_flow_upload_and_restart() {
    let models = tempfile::tempdir().unwrap();
    copy_dir(
        Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/models")),
        models.path(),
    );
    let server = TestServer::start(test_config(models.path().to_path_buf())).await;
    let mut client = server.client().await;
    let http = reqwest::Client::new();

    let listed = client
        .list_models(pb::ListModelsRequest {})
        .await
        .unwrap()
        .into_inner()
        .models;
    let shipped_model = listed
        .iter()
        .find(|m| m.object_class == "cup" && m.task == "handover")
        .expect("cup/handover is shipped")
        .clone();
    assert!(
        shipped_model.version >= 1 && shipped_model.exemplar_count >= 1,
        "{shipped_model:?}"
    );

    let id = open(&mut client, "cup").await.unwrap();
    let fused = stream(&mut client, &id, &wire_frames("cup", 1, 21))
        .await
        .unwrap();
    assert_eq!(fused.frames_total, 4);
    let first = plan(&mut client, &id, "handover").await.unwrap();
    assert_eq!(first.model_id, "cup/handover");
    assert_eq!(first.model_version, shipped_model.version);
    assert!(
        !first.grasps.is_empty(),
        "no grasp: dropped {:?}",
        first.dropped
    );
    let best = &first.grasps[0];
    assert_eq!(best.rank, 1);
    assert_eq!(best.joints_rad.len(), 7);
    assert_eq!(best.contacts.len(), 2);
    let score = best.score.unwrap();
    assert!(score.total > 0.0 && score.total <= 1.0, "{score:?}");
    assert!(
        best.width_m > 0.0 && best.width_m <= 0.08,
        "{}",
        best.width_m
    );
    assert!(first.keypoints.iter().any(|k| k.name == "handle"));
    assert!(first.timings_ms.contains_key("perceive"));

    let outcome = client
        .report_outcome(pb::ReportOutcomeRequest {
            session_id: id.clone(),
            plan_id: first.plan_id.clone(),
            grasp_rank: 1,
            held: true,
            task_met: false,
            note: "test".into(),
            synthetic: true,
            propose_exemplar: false,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(outcome.outcomes_recorded, 1);
    let wrong_rank = client
        .report_outcome(pb::ReportOutcomeRequest {
            session_id: id.clone(),
            plan_id: first.plan_id.clone(),
            grasp_rank: 99,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(wrong_rank.code(), Code::InvalidArgument);

    // Upload a variant of a shipped exemplar: half its grasp points.
    let shipped_dir = models.path().join("exemplars/cup/handover");
    let shipped = std::fs::read_dir(&shipped_dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let mut exemplar: serde_json::Value =
        serde_json::from_slice(&std::fs::read(shipped).unwrap()).unwrap();
    let points = exemplar["grasp_points"].as_array().unwrap().clone();
    exemplar["grasp_points"] =
        serde_json::Value::Array(points[..points.len().div_ceil(2)].to_vec());
    exemplar["id"] = serde_json::Value::String(String::new());
    let created = http
        .post(server.url("/v1/exemplars"))
        .bearer_auth(ADMIN_TOKEN)
        .json(&exemplar)
        .send()
        .await
        .unwrap();
    assert_eq!(created.status().as_u16(), 201, "{:?}", created.text().await);
    let created: serde_json::Value = created.json().await.unwrap();
    let new_version = created["version"].as_u64().unwrap();
    assert_eq!(new_version, shipped_model.version + 1, "{created}");
    let exemplar_id = created["id"].as_str().unwrap().to_string();

    let second = plan(&mut client, &id, "handover").await.unwrap();
    assert_eq!(second.model_version, new_version);
    // No frame was fused since the first plan: the session's perception is reused.
    assert!(
        second.timings_ms.contains_key("perceive_reused"),
        "{:?}",
        second.timings_ms
    );
    assert_eq!(second.keypoints, first.keypoints);
    let fetched = http
        .get(server.url(&format!("/v1/exemplars/{exemplar_id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(fetched.status().as_u16(), 200);
    // Plan artefacts need the admin token under the default policy.
    let heatmap = http
        .get(server.url(&format!("/plans/{}/heatmap.png", second.plan_id)))
        .bearer_auth(ADMIN_TOKEN)
        .send()
        .await
        .unwrap();
    assert_eq!(heatmap.status().as_u16(), 200);
    assert_eq!(&heatmap.bytes().await.unwrap()[..4], b"\x89PNG");
    let metrics = http
        .get(server.url("/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let samples = service_common::parse_prometheus(&metrics);
    assert!(samples
        .iter()
        .any(|(s, v)| s.starts_with("keygrasp_outcomes_total{") && *v >= 1.0));
    assert!(samples
        .iter()
        .any(|(s, _)| s.starts_with("keygrasp_stage_duration_seconds_bucket{")));
    let closed = client
        .close_session(pb::CloseSessionRequest { session_id: id })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        (closed.frames_fused, closed.plans, closed.outcomes),
        (4, 2, 1)
    );
    server.stop().await;

    // A new server on the same store still has the exemplar and the new model.
    let server = TestServer::start(test_config(models.path().to_path_buf())).await;
    let http = reqwest::Client::new();
    let model: serde_json::Value = http
        .get(server.url("/v1/models/cup/handover"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(model["version"].as_u64(), Some(new_version), "{model}");
    let ids: Vec<&str> = model["exemplar_ids"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert!(ids.contains(&exemplar_id.as_str()), "{ids:?}");
    let unknown = http
        .get(server.url("/v1/models/cup/fly"))
        .send()
        .await
        .unwrap();
    assert_eq!(unknown.status().as_u16(), 404);
    server.stop().await;
}
