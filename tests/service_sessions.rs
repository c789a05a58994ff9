//! Sessions over the wire: frames fuse as they stream, limits answer RESOURCE_EXHAUSTED,
//! malformed frames INVALID_ARGUMENT, idle sessions expire to NOT_FOUND, and one session's
//! bad request never disturbs another.

mod service_common;

use keygrasp::service::proto::v1 as pb;
use service_common::{open, shipped_models, stream, test_config, wire_frames, TestServer};
use std::time::Duration;
use tonic::Code;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_fuse_and_bad_frames_are_rejected_without_harm() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let mut client = server.client().await;
    let frames = wire_frames("cup", 1, 3);
    assert_eq!(frames.len(), 4);

    let good = open(&mut client, "cup").await.unwrap();
    let summary = stream(&mut client, &good, &frames[..2]).await.unwrap();
    assert_eq!(summary.frames_accepted, 2);
    assert_eq!(summary.frames_total, 2);
    assert!(summary.pixels_used > 1000, "{summary:?}");
    assert!(summary.block_count > 0 && summary.memory_bytes > 0);

    // Each malformed frame goes to its own session; the good one keeps working after.
    let bad = open(&mut client, "cup").await.unwrap();
    let mut short_depth = frames[0].clone();
    if let Some(pb::depth_image::Encoding::U16Le(bytes)) =
        short_depth.depth.as_mut().and_then(|d| d.encoding.as_mut())
    {
        bytes.truncate(bytes.len() - 2);
    }
    let err = stream(&mut client, &bad, &[short_depth]).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(err.message().contains("depth"), "{}", err.message());

    let mut zero_focal = frames[0].clone();
    zero_focal.intrinsics.as_mut().unwrap().fx = 0.0;
    let err = stream(&mut client, &bad, &[zero_focal]).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(err.message().contains("intrinsics"), "{}", err.message());

    let mut nan_pose = frames[0].clone();
    nan_pose
        .world_from_camera
        .as_mut()
        .unwrap()
        .rotation
        .as_mut()
        .unwrap()
        .w = f64::NAN;
    let err = stream(&mut client, &bad, &[nan_pose]).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);

    let mut bad_mask = frames[0].clone();
    bad_mask.mask.as_mut().unwrap().object.push(1);
    let err = stream(&mut client, &bad, &[bad_mask]).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(err.message().contains("mask"), "{}", err.message());

    // A frame from another session in the same stream is refused.
    let mixed = vec![
        pb::StreamFramesRequest {
            session_id: bad.clone(),
            frame: Some(frames[0].clone()),
        },
        pb::StreamFramesRequest {
            session_id: good.clone(),
            frame: Some(frames[1].clone()),
        },
    ];
    let err = client
        .stream_frames(tokio_stream::iter(mixed))
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument);

    let summary = stream(&mut client, &good, &frames[2..]).await.unwrap();
    assert_eq!(summary.frames_total, 4);
    let closed = client
        .close_session(pb::CloseSessionRequest {
            session_id: good.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(closed.frames_fused, 4);
    let again = client
        .close_session(pb::CloseSessionRequest { session_id: good })
        .await
        .unwrap_err();
    assert_eq!(again.code(), Code::NotFound);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn limits_answer_resource_exhausted() {
    let mut config = test_config(shipped_models());
    config.sessions.max_sessions = 2;
    config.sessions.max_frames_per_session = 3;
    config.sessions.max_frame_pixels = 320 * 180;
    let server = TestServer::start(config).await;
    let mut client = server.client().await;
    let frames = wire_frames("cup", 2, 5);

    let a = open(&mut client, "cup").await.unwrap();
    let _b = open(&mut client, "cup").await.unwrap();
    let full = open(&mut client, "cup").await.unwrap_err();
    assert_eq!(full.code(), Code::ResourceExhausted);
    assert!(full.message().contains("2 sessions"), "{}", full.message());

    let err = stream(&mut client, &a, &frames).await.unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted);
    assert!(err.message().contains("3 frames"), "{}", err.message());
    // The three frames before the limit stayed fused.
    let closed = client
        .close_session(pb::CloseSessionRequest { session_id: a })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(closed.frames_fused, 3);

    let c = open(&mut client, "cup").await.unwrap();
    let mut huge = frames[0].clone();
    huge.intrinsics.as_mut().unwrap().width = 4096;
    let err = stream(&mut client, &c, &[huge]).await.unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_sessions_expire() {
    let mut config = test_config(shipped_models());
    config.sessions.idle_ttl_s = 0.2;
    config.sessions.sweep_interval_s = 0.05;
    let server = TestServer::start(config).await;
    let mut client = server.client().await;
    let id = open(&mut client, "spoon").await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let err = client
        .plan_grasp(pb::PlanGraspRequest {
            session_id: id,
            task: "handover".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::NotFound);
    assert_eq!(server.app.sessions.len(), 0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_requests_are_validated() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let mut client = server.client().await;
    let id = open(&mut client, "cup").await.unwrap();
    let request = |task: &str| pb::PlanGraspRequest {
        session_id: id.clone(),
        task: task.into(),
        ..Default::default()
    };
    let empty = client.plan_grasp(request("pour")).await.unwrap_err();
    assert_eq!(empty.code(), Code::FailedPrecondition);
    stream(&mut client, &id, &wire_frames("cup", 1, 9)[..1])
        .await
        .unwrap();
    let unknown_task = client.plan_grasp(request("tool_use")).await.unwrap_err();
    assert_eq!(unknown_task.code(), Code::NotFound);
    assert!(
        unknown_task.message().contains("pour"),
        "{}",
        unknown_task.message()
    );
    let weights = client
        .plan_grasp(pb::PlanGraspRequest {
            weights: Some(pb::Weights {
                w1: 0.5,
                w2: 0.5,
                w3: 0.5,
            }),
            ..request("pour")
        })
        .await
        .unwrap_err();
    assert_eq!(weights.code(), Code::InvalidArgument);
    let mode = client
        .plan_grasp(pb::PlanGraspRequest {
            mode: 7,
            ..request("pour")
        })
        .await
        .unwrap_err();
    assert_eq!(mode.code(), Code::InvalidArgument);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_honours_the_client_deadline() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let mut client = server.client().await;
    let id = open(&mut client, "cup").await.unwrap();
    stream(&mut client, &id, &wire_frames("cup", 1, 4))
        .await
        .unwrap();
    // Perception and planning of four frames take well over 20 ms.
    let mut request = tonic::Request::new(pb::PlanGraspRequest {
        session_id: id.clone(),
        task: "pour".into(),
        ..Default::default()
    });
    // The header alone, as a client in another language sends it: tonic's own client would
    // also enforce the deadline locally and report CANCELLED before the server's answer.
    request
        .metadata_mut()
        .insert("grpc-timeout", "20m".parse().unwrap());
    let err = client.plan_grasp(request).await.unwrap_err();
    assert_eq!(err.code(), Code::DeadlineExceeded, "{err:?}");
    // The session is still usable afterwards.
    let closed = client
        .close_session(pb::CloseSessionRequest { session_id: id })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(closed.frames_fused, 4);
    server.stop().await;
}
