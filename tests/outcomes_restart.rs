//! Outcomes that teach, over the real server process: a reported outcome is stored durably and
//! survives a kill -9 and restart; a real success moves the calibration while a synthetic one
//! is only counted; and the proposal round trip: report (held, task met, propose) → the
//! proposal is listed over REST with the admin token → approve → the model is retrained to a
//! new version, which the next plan uses.

mod service_common;
mod spawned;

use keygrasp::service::proto::v1 as pb;
use pb::grasp_planner_client::GraspPlannerClient;
use spawned::{copy_tree, shipped_models, sum_of, Spawned, ADMIN_TOKEN};
use tonic::transport::Channel;

async fn client(server: &Spawned) -> GraspPlannerClient<Channel> {
    GraspPlannerClient::connect(server.grpc_uri())
        .await
        .unwrap()
        .max_decoding_message_size(64 << 20)
}

/// Opens a cup session, streams the frames and plans handover.
async fn plan(client: &mut GraspPlannerClient<Channel>) -> (String, pb::PlanGraspResponse) {
    let id = client
        .open_session(pb::OpenSessionRequest {
            object_class: "cup".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .session_id;
    let messages: Vec<_> = service_common::wire_frames("cup", 1, 3)
        .into_iter()
        .map(|f| pb::StreamFramesRequest {
            session_id: id.clone(),
            frame: Some(f),
        })
        .collect();
    client
        .stream_frames(tokio_stream::iter(messages))
        .await
        .unwrap();
    let plan = client
        .plan_grasp(pb::PlanGraspRequest {
            session_id: id.clone(),
            task: "handover".into(),
            max_grasps: 3,
            seed: 1,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert!(plan.found, "{:?}", plan.refusal);
    (id, plan)
}

fn reported_samples(plan: &pb::PlanGraspResponse) -> u64 {
    plan.grasps[0]
        .calibration
        .as_ref()
        .expect("provenance")
        .reported_samples
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn outcomes_survive_a_restart_and_an_approved_proposal_retrains() {
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    copy_tree(&shipped_models(), &models);
    let outcomes = dir.path().join("outcomes");
    let log = dir.path().join("server.log");
    let http = reqwest::Client::new();

    let server = Spawned::start_with_outcomes(&models, &outcomes, &log);
    let mut grpc = client(&server).await;
    let (id, first) = plan(&mut grpc).await;
    assert_eq!(reported_samples(&first), 0);
    let version = first.model_version;
    let report = |synthetic: bool, propose: bool| pb::ReportOutcomeRequest {
        session_id: id.clone(),
        plan_id: first.plan_id.clone(),
        grasp_rank: 1,
        held: true,
        task_met: true,
        note: "test".into(),
        synthetic,
        propose_exemplar: propose,
    };
    // A synthetic outcome may not propose, and is counted but not learned from.
    let refused = grpc.report_outcome(report(true, true)).await.unwrap_err();
    assert_eq!(refused.code(), tonic::Code::InvalidArgument);
    let synthetic = grpc
        .report_outcome(report(true, false))
        .await
        .unwrap()
        .into_inner();
    assert!(synthetic.proposal_id.is_empty());
    let real = grpc
        .report_outcome(report(false, true))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(real.outcome_id.len(), 32);
    assert_eq!(real.proposal_id.len(), 32);
    let (_, second) = plan(&mut grpc).await;
    assert_eq!(
        reported_samples(&second),
        1,
        "the synthetic outcome was learned from"
    );
    // Killed without warning: what was acknowledged is on disk.
    server.kill9();

    let server = Spawned::start_with_outcomes(&models, &outcomes, &log.with_extension("2"));
    let stored: serde_json::Value = http
        .get(server.url("/v1/outcomes"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let rows = stored["outcomes"].as_array().unwrap();
    assert_eq!(rows.len(), 1, "{stored}");
    assert_eq!(rows[0]["class"], "cup");
    assert_eq!(rows[0]["task"], "handover");
    assert_eq!(rows[0]["model_version"], version);
    assert_eq!(
        (rows[0]["reported"].as_u64(), rows[0]["synthetic"].as_u64()),
        (Some(1), Some(1))
    );
    assert_eq!(rows[0]["success"], 1);
    let metrics = http
        .get(server.url("/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let label = format!("cup/handover@{version}");
    assert_eq!(
        sum_of(
            &metrics,
            "keygrasp_stored_outcomes",
            &[("model", &label), ("kind", "reported")]
        ),
        1.0
    );
    // The calibration after the restart still holds the real outcome.
    let mut grpc = client(&server).await;
    let (_, third) = plan(&mut grpc).await;
    assert_eq!(reported_samples(&third), 1);
    // So does the cup's hold calibration (any task's real report teaches it), beside the
    // shipped simulated prior; the synthetic one is not in it.
    let calibration: serde_json::Value = http
        .get(server.url("/v1/calibration"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let hold = calibration["hold"]
        .as_array()
        .unwrap()
        .iter()
        .find(|h| h["class"] == "cup")
        .unwrap_or_else(|| panic!("no cup hold calibration: {calibration}"));
    assert_eq!(hold["outcome"], "held");
    assert_eq!(hold["reported_samples"], 1, "{calibration}");
    assert!(hold["sim_samples"].as_u64().unwrap() > 0, "{calibration}");
    assert_eq!(calibration["sequence"]["method"], "product_of_tasks");
    let png = http
        .get(server.url("/v1/hold-calibration/cup/reliability.png"))
        .send()
        .await
        .unwrap();
    assert_eq!(png.status(), 200);
    assert_eq!(&png.bytes().await.unwrap()[1..4], b"PNG");
    let dashboard = http
        .get(server.url("/"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        dashboard.contains("Hold calibration") && dashboard.contains("/v1/hold-calibration/cup/"),
        "no hold panel on the dashboard"
    );

    // The proposal: listed only with the token, approved, retrained.
    let unauthorised = http.get(server.url("/v1/proposals")).send().await.unwrap();
    assert_eq!(unauthorised.status(), 401);
    let listed: serde_json::Value = http
        .get(server.url("/v1/proposals"))
        .bearer_auth(ADMIN_TOKEN)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let proposals = listed["proposals"].as_array().unwrap();
    assert_eq!(proposals.len(), 1, "{listed}");
    assert_eq!(proposals[0]["id"], real.proposal_id);
    assert_eq!(proposals[0]["status"], "pending");
    assert_eq!(proposals[0]["grasp_points"].as_array().unwrap().len(), 2);
    // Nothing changed before approval.
    assert_eq!(third.model_version, version);
    let approve = format!("/v1/proposals/{}/approve", real.proposal_id);
    let denied = http
        .post(server.url(&approve))
        .bearer_auth("not-the-token-at-all")
        .send()
        .await
        .unwrap();
    assert_eq!(denied.status(), 403);
    let approved = http
        .post(server.url(&approve))
        .bearer_auth(ADMIN_TOKEN)
        .send()
        .await
        .unwrap();
    assert_eq!(approved.status(), 200);
    let approved: serde_json::Value = approved.json().await.unwrap();
    assert_eq!(approved["status"], "approved");
    assert_eq!(approved["model_version"], version + 1);
    let again = http
        .post(server.url(&approve))
        .bearer_auth(ADMIN_TOKEN)
        .send()
        .await
        .unwrap();
    assert_eq!(
        again.status(),
        409,
        "a decided proposal cannot be approved twice"
    );
    let (_, fourth) = plan(&mut grpc).await;
    assert_eq!(fourth.model_version, version + 1);
    let exemplar_id = approved["exemplar_id"].as_str().unwrap();
    let exemplar = http
        .get(server.url(&format!("/v1/exemplars/{exemplar_id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(exemplar.status(), 200);
}
