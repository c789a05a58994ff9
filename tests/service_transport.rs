//! The transport alone, against a real server on loopback: health, reflection (v1 and
//! v1alpha), metrics, OpenAPI, admin authentication, body limits, malformed input and
//! unknown sessions. Needs no fused frame, so it runs in a few seconds.

mod service_common;

use keygrasp::service::proto::v1 as pb;
use service_common::{parse_prometheus, shipped_models, test_config, TestServer, ADMIN_TOKEN};
use tonic::Code;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection_answer() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let channel = server.channel().await;

    let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
    let overall = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        overall.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    let planner = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: "keygrasp.v1.GraspPlanner".into(),
        })
        .await
        .unwrap()
        .into_inner();
    let expected = if server.app.is_ready() {
        tonic_health::pb::health_check_response::ServingStatus::Serving
    } else {
        tonic_health::pb::health_check_response::ServingStatus::NotServing
    };
    assert_eq!(planner.status, expected as i32);

    {
        use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
        use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
        use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
        use tonic_reflection::pb::v1::ServerReflectionRequest;
        let mut client = ServerReflectionClient::new(channel.clone());
        let requests = vec![
            ServerReflectionRequest {
                host: String::new(),
                message_request: Some(MessageRequest::ListServices(String::new())),
            },
            ServerReflectionRequest {
                host: String::new(),
                message_request: Some(MessageRequest::FileContainingSymbol(
                    "keygrasp.v1.GraspPlanner".into(),
                )),
            },
        ];
        let mut responses = client
            .server_reflection_info(tokio_stream::iter(requests))
            .await
            .unwrap()
            .into_inner();
        let first = responses.message().await.unwrap().unwrap();
        let Some(MessageResponse::ListServicesResponse(list)) = first.message_response else {
            panic!("expected a service list, got {first:?}");
        };
        let names: Vec<_> = list.service.iter().map(|s| s.name.as_str()).collect();
        assert!(names.contains(&"keygrasp.v1.GraspPlanner"), "{names:?}");
        assert!(names.contains(&"grpc.health.v1.Health"), "{names:?}");
        let second = responses.message().await.unwrap().unwrap();
        let Some(MessageResponse::FileDescriptorResponse(files)) = second.message_response else {
            panic!("expected file descriptors, got {second:?}");
        };
        assert!(!files.file_descriptor_proto.is_empty());
    }
    {
        use tonic_reflection::pb::v1alpha::server_reflection_client::ServerReflectionClient;
        use tonic_reflection::pb::v1alpha::server_reflection_request::MessageRequest;
        use tonic_reflection::pb::v1alpha::server_reflection_response::MessageResponse;
        use tonic_reflection::pb::v1alpha::ServerReflectionRequest;
        let mut client = ServerReflectionClient::new(channel);
        let request = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        let mut responses = client
            .server_reflection_info(tokio_stream::iter(vec![request]))
            .await
            .unwrap()
            .into_inner();
        let first = responses.message().await.unwrap().unwrap();
        let Some(MessageResponse::ListServicesResponse(list)) = first.message_response else {
            panic!("expected a service list, got {first:?}");
        };
        assert!(list
            .service
            .iter()
            .any(|s| s.name == "keygrasp.v1.GraspPlanner"));
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn http_basics_and_metrics_parse() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let http = reqwest::Client::new();

    let health = http.get(server.url("/healthz")).send().await.unwrap();
    assert_eq!(health.status().as_u16(), 200);
    let ready = http.get(server.url("/readyz")).send().await.unwrap();
    assert_eq!(
        ready.status().as_u16(),
        if server.app.is_ready() { 200 } else { 503 }
    );

    let openapi: serde_json::Value = http
        .get(server.url("/openapi.json"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(openapi["openapi"], "3.1.0");
    assert!(openapi["paths"]["/v1/exemplars"]["post"].is_object());

    // Make at least one RPC so its counters and histograms exist.
    let mut client = server.client().await;
    let err = client
        .close_session(pb::CloseSessionRequest {
            session_id: "nope".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::NotFound);

    let dashboard = http.get(server.url("/")).send().await.unwrap();
    assert_eq!(dashboard.status().as_u16(), 200);
    assert!(dashboard.text().await.unwrap().contains("<h2>Sessions"));

    let metrics = http.get(server.url("/metrics")).send().await.unwrap();
    assert_eq!(metrics.status().as_u16(), 200);
    let text = metrics.text().await.unwrap();
    let samples = parse_prometheus(&text);
    let closed = samples
        .iter()
        .find(|(s, _)| {
            s.starts_with("keygrasp_rpc_requests_total{")
                && s.contains("rpc=\"CloseSession\"")
                && s.contains("code=\"NotFound\"")
        })
        .unwrap_or_else(|| panic!("no CloseSession counter in\n{text}"));
    assert!(closed.1 >= 1.0);
    assert!(
        samples
            .iter()
            .any(|(s, _)| s.starts_with("keygrasp_rpc_duration_seconds_bucket{")),
        "no latency histogram in\n{text}"
    );
    assert!(samples
        .iter()
        .any(|(s, _)| s.starts_with("keygrasp_http_requests_total{")));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn admin_needs_the_right_token_and_bodies_are_checked() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let http = reqwest::Client::new();
    let url = server.url("/v1/exemplars");
    let body =
        serde_json::json!({"class": "cup", "task": "pour", "keypoints": {}, "grasp_points": []});

    let none = http.post(&url).json(&body).send().await.unwrap();
    assert_eq!(none.status().as_u16(), 401);
    let wrong = http
        .post(&url)
        .bearer_auth("wrong-token-wrong-token")
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(wrong.status().as_u16(), 403);
    let error: serde_json::Value = wrong.json().await.unwrap();
    assert_eq!(error["error"], "permission_denied");
    let delete = http
        .delete(server.url("/v1/exemplars/abc"))
        .send()
        .await
        .unwrap();
    assert_eq!(delete.status().as_u16(), 401);

    let malformed = http
        .post(&url)
        .bearer_auth(ADMIN_TOKEN)
        .header("content-type", "application/json")
        .body("{\"class\": \"cup\", ")
        .send()
        .await
        .unwrap();
    assert_eq!(malformed.status().as_u16(), 400);
    let error: serde_json::Value = malformed.json().await.unwrap();
    assert!(error["message"]
        .as_str()
        .unwrap()
        .contains("malformed JSON"));

    let oversize = http
        .post(&url)
        .bearer_auth(ADMIN_TOKEN)
        .header("content-type", "application/json")
        .body(vec![b' '; 65 << 10])
        .send()
        .await
        .unwrap();
    assert_eq!(oversize.status().as_u16(), 413);
    server.stop().await;

    // With no token configured, admin calls are refused even with a plausible token.
    let mut config = test_config(shipped_models());
    config.admin_token = None;
    let server = TestServer::start(config).await;
    let refused = http
        .post(server.url("/v1/exemplars"))
        .bearer_auth(ADMIN_TOKEN)
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(refused.status().as_u16(), 403);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_sessions_are_not_found_everywhere() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let mut client = server.client().await;
    let plan = client
        .plan_grasp(pb::PlanGraspRequest {
            session_id: "0123".into(),
            task: "pour".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(plan.code(), Code::NotFound);
    assert!(plan.message().contains("session"), "{}", plan.message());
    let frames = client
        .stream_frames(tokio_stream::iter(vec![pb::StreamFramesRequest {
            session_id: "0123".into(),
            frame: Some(pb::Frame::default()),
        }]))
        .await
        .unwrap_err();
    assert_eq!(frames.code(), Code::NotFound);
    let outcome = client
        .report_outcome(pb::ReportOutcomeRequest {
            session_id: "0123".into(),
            plan_id: "p".into(),
            grasp_rank: 1,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(outcome.code(), Code::NotFound);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_open_requests_are_invalid_arguments() {
    let server = TestServer::start(test_config(shipped_models())).await;
    assert!(server.app.is_ready(), "the shipped models/ should load");
    let mut client = server.client().await;
    let unknown = client
        .open_session(pb::OpenSessionRequest {
            object_class: "spaceship".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(unknown.code(), Code::InvalidArgument);
    assert!(unknown.message().contains("cup"), "{}", unknown.message());
    let flat = client
        .open_session(pb::OpenSessionRequest {
            object_class: "cup".into(),
            table: Some(pb::Plane {
                normal: Some(pb::Vector3::default()),
                offset_m: 0.0,
            }),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(flat.code(), Code::InvalidArgument);
    let nan_base = client
        .open_session(pb::OpenSessionRequest {
            object_class: "cup".into(),
            world_from_base: Some(pb::Pose {
                translation: Some(pb::Vector3 {
                    x: f64::NAN,
                    y: 0.0,
                    z: 0.0,
                }),
                rotation: Some(pb::Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                }),
            }),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(nan_base.code(), Code::InvalidArgument);
    assert!(
        nan_base.message().contains("world_from_base"),
        "{}",
        nan_base.message()
    );
    server.stop().await;
}
