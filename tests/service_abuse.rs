//! The service under abuse: memory limits that hold while a frame is fused, a drain deadline
//! on shutdown, client faults as INVALID_ARGUMENT, open streams as activity, bounded echoes
//! of client strings, a per-client session quota and the plan-artefact policy. Each test
//! names the defect it covers; every one of them failed before the fix.

mod service_common;

use keygrasp::service::config::{ArtefactPolicy, ClientKeySource};
use keygrasp::service::proto::v1 as pb;
use prost::bytes::{Buf, BufMut};
use service_common::*;
use std::time::Duration;
use tonic::codec::{Codec, DecodeBuf, Decoder, EncodeBuf, Encoder};
use tonic::{Code, Status};

/// A stream that sends what the test pushes into `tx`, and stays open until `tx` drops.
fn open_stream() -> (
    tokio::sync::mpsc::Sender<pb::StreamFramesRequest>,
    tokio_stream::wrappers::ReceiverStream<pb::StreamFramesRequest>,
) {
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    (tx, tokio_stream::wrappers::ReceiverStream::new(rx))
}

fn message(session_id: &str, frame: &pb::Frame) -> pb::StreamFramesRequest {
    pb::StreamFramesRequest {
        session_id: session_id.into(),
        frame: Some(frame.clone()),
    }
}

/// 160×120 pixels of flat depth seen with fx = 5: a field of view of almost 180°, so the
/// truncation band of the pixels crosses tens of thousands of blocks. Every pixel is masked
/// as object, so the frame is fused as it is rather than segmented first.
fn wide_angle_frame() -> pb::Frame {
    let (width, height) = (160u32, 120u32);
    let depth: Vec<u8> = (0..width * height)
        .flat_map(|i| {
            let (x, y) = ((i % width) as f32 - 80.0, (i / width) as f32 - 60.0);
            // A sphere-like bulge in the middle of the view.
            (1.0 - 0.3 * (1.0 - (x * x + y * y) / 10_000.0).max(0.0)).to_le_bytes()
        })
        .collect();
    pb::Frame {
        intrinsics: Some(pb::Intrinsics {
            width,
            height,
            fx: 5.0,
            fy: 5.0,
            cx: 80.0,
            cy: 60.0,
        }),
        depth: Some(pb::DepthImage {
            encoding: Some(pb::depth_image::Encoding::F32LeM(depth)),
            depth_scale: 0.0,
        }),
        mask: Some(pb::Mask {
            object: vec![1; (width * height) as usize],
        }),
        world_from_camera: Some(keygrasp::service::convert::pose_to_pb(
            &keygrasp::geometry::Isometry3::identity(),
        )),
        ..Default::default()
    }
}

/// Defect 1: a voxel below the floor is refused; a frame that would allocate too many
/// blocks, or more memory than the session or the server may hold, is refused before
/// anything is allocated, and closing a session returns its memory.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn memory_limits_hold_while_a_frame_is_fused() {
    let mut config = test_config(shipped_models());
    config.sessions.max_session_memory_bytes = 256 << 10;
    let server = TestServer::start(config).await;
    let mut client = server.client().await;

    let tiny = client
        .open_session(pb::OpenSessionRequest {
            object_class: "cup".into(),
            voxel_size_m: 1e-4,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(tiny.code(), Code::InvalidArgument, "{}", tiny.message());
    assert!(
        tiny.message().contains("at least 0.001"),
        "{}",
        tiny.message()
    );

    let id = open(&mut client, "cup").await.unwrap();
    let err = stream(&mut client, &id, &[wide_angle_frame()])
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted, "{}", err.message());
    assert!(err.message().contains("blocks"), "{}", err.message());
    // Nothing was allocated: the session holds a few kilobytes, not hundreds of megabytes.
    assert!(server.app.memory.used_bytes() < 64 << 10);

    // A real cup view needs more than the 256 KiB this session may hold.
    let frames = wire_frames("cup", 1, 3);
    let err = stream(&mut client, &id, &frames[..1]).await.unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted, "{}", err.message());
    assert!(
        err.message().contains("the session holds"),
        "{}",
        err.message()
    );
    assert!(server.app.memory.used_bytes() <= 256 << 10);
    client
        .close_session(pb::CloseSessionRequest { session_id: id })
        .await
        .unwrap();
    assert_eq!(server.app.memory.used_bytes(), 0);
    server.stop().await;
}

/// Defect 1, the server's total: one atomic account over every session, charged before the
/// blocks exist, so a second session cannot take what the first holds.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_server_total_is_charged_before_fusing() {
    let frames = wire_frames("cup", 1, 3);
    // Measure one frame's memory with a generous server, then allow one and a half frames.
    let probe = TestServer::start(test_config(shipped_models())).await;
    let mut client = probe.client().await;
    let id = open(&mut client, "cup").await.unwrap();
    let one = stream(&mut client, &id, &frames[..1])
        .await
        .unwrap()
        .memory_bytes;
    probe.stop().await;

    let mut config = test_config(shipped_models());
    config.sessions.max_total_memory_bytes = one * 3 / 2;
    let server = TestServer::start(config).await;
    let mut client = server.client().await;
    let a = open(&mut client, "cup").await.unwrap();
    let b = open(&mut client, "cup").await.unwrap();
    stream(&mut client, &a, &frames[..1]).await.unwrap();
    let err = stream(&mut client, &b, &frames[..1]).await.unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted, "{}", err.message());
    assert!(err.message().contains("server's"), "{}", err.message());
    assert!(server.app.memory.used_bytes() <= one * 3 / 2);
    server.stop().await;
}

/// Defect 2: on the shutdown signal readiness turns false at once, an open stream is ended
/// with UNAVAILABLE at the drain deadline, and the server returns cleanly.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_drains_open_streams_within_the_deadline() {
    let mut config = test_config(shipped_models());
    config.drain_deadline_s = 0.5;
    let mut server = TestServer::start(config).await;
    let mut client = server.client().await;
    let id = open(&mut client, "cup").await.unwrap();
    let frames = wire_frames("cup", 1, 3);
    let (tx, rx) = open_stream();
    tx.send(message(&id, &frames[0])).await.unwrap();
    let call = tokio::spawn(async move { client.stream_frames(rx).await });
    // Wait until the frame is fused, so the stream is truly open and idle.
    let session = server.app.session(&id).unwrap();
    while session.lock().unwrap().object.frames_fused() == 0 {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    drop(session);
    assert!(server.app.is_ready());
    server.signal_stop();
    // The hang guard is far above the deadline: without a deadline this waits forever.
    let guard = Duration::from_secs(60);
    let answer = tokio::time::timeout(guard, call)
        .await
        .expect("stream ended");
    assert!(!server.app.is_ready());
    let err = answer.unwrap().unwrap_err();
    assert_eq!(err.code(), Code::Unavailable, "{}", err.message());
    assert!(err.message().contains("shutting down"), "{}", err.message());
    tokio::time::timeout(guard, server.wait())
        .await
        .expect("server returned")
        .unwrap();
    drop(tx);
}

/// Defect 3: coincident given keypoints make the task model fail: the client's fault.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn coincident_keypoints_are_invalid_arguments() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let mut client = server.client().await;
    let id = open(&mut client, "cup").await.unwrap();
    let mut frames = wire_frames("cup", 1, 3);
    let same = pb::Vector3 {
        x: 0.1,
        y: 0.2,
        z: 0.05,
    };
    frames[0].keypoints_3d = ["top", "bottom", "handle"]
        .iter()
        .map(|name| pb::Keypoint3d {
            name: name.to_string(),
            position: Some(same),
        })
        .collect();
    stream(&mut client, &id, &frames).await.unwrap();
    let err = client
        .plan_grasp(pb::PlanGraspRequest {
            session_id: id,
            task: "handover".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument, "{}", err.message());
    assert!(err.message().contains("coincide"), "{}", err.message());
    server.stop().await;
}

/// Sends bytes as they are, so a test can send what no protobuf encoder would.
#[derive(Clone, Copy, Default)]
struct RawCodec;
struct RawEncoder;
struct RawDecoder;

impl Codec for RawCodec {
    type Encode = Vec<u8>;
    type Decode = Vec<u8>;
    type Encoder = RawEncoder;
    type Decoder = RawDecoder;
    fn encoder(&mut self) -> RawEncoder {
        RawEncoder
    }
    fn decoder(&mut self) -> RawDecoder {
        RawDecoder
    }
}

impl Encoder for RawEncoder {
    type Item = Vec<u8>;
    type Error = Status;
    fn encode(&mut self, item: Vec<u8>, dst: &mut EncodeBuf<'_>) -> Result<(), Status> {
        dst.put_slice(&item);
        Ok(())
    }
}

impl Decoder for RawDecoder {
    type Item = Vec<u8>;
    type Error = Status;
    fn decode(&mut self, src: &mut DecodeBuf<'_>) -> Result<Option<Vec<u8>>, Status> {
        let mut out = vec![0; src.remaining()];
        src.copy_to_slice(&mut out);
        Ok(Some(out))
    }
}

/// Defect 3: a message that is not valid protobuf is INVALID_ARGUMENT, unary or streamed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_protobuf_is_an_invalid_argument() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let mut grpc = tonic::client::Grpc::new(server.channel().await);
    // A field tag whose varint never ends.
    let garbage = vec![0xff; 12];
    for method in ["OpenSession", "PlanGrasp", "CloseSession"] {
        grpc.ready().await.unwrap();
        let path = format!("/keygrasp.v1.GraspPlanner/{method}");
        let err = grpc
            .unary(
                tonic::Request::new(garbage.clone()),
                tonic::codegen::http::uri::PathAndQuery::try_from(path).unwrap(),
                RawCodec,
            )
            .await
            .unwrap_err();
        assert_eq!(
            err.code(),
            Code::InvalidArgument,
            "{method}: {}",
            err.message()
        );
    }
    grpc.ready().await.unwrap();
    let err = grpc
        .client_streaming(
            tonic::Request::new(tokio_stream::iter(vec![garbage])),
            tonic::codegen::http::uri::PathAndQuery::from_static(
                "/keygrasp.v1.GraspPlanner/StreamFrames",
            ),
            RawCodec,
        )
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument, "{}", err.message());
    server.stop().await;
}

/// Defect 4: a stream that sends a frame less often than the idle TTL keeps its session.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_open_stream_keeps_its_session_alive() {
    let mut config = test_config(shipped_models());
    config.sessions.idle_ttl_s = 0.4;
    config.sessions.sweep_interval_s = 0.05;
    let server = TestServer::start(config).await;
    let mut client = server.client().await;
    let id = open(&mut client, "cup").await.unwrap();
    let frames = wire_frames("cup", 1, 3);
    let (tx, rx) = open_stream();
    let call = tokio::spawn(async move { client.stream_frames(rx).await });
    for frame in &frames[..3] {
        tx.send(message(&id, frame)).await.unwrap();
        // Three TTLs between frames, with the sweeper running.
        tokio::time::sleep(Duration::from_millis(1200)).await;
    }
    drop(tx);
    let summary = call.await.unwrap().unwrap().into_inner();
    assert_eq!(summary.frames_accepted, 3);
    assert_eq!(summary.frames_total, 3);
    server.stop().await;
}

/// Defect 5: long client strings are refused by length, and what comes back is bounded.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn long_client_strings_are_refused_and_not_echoed() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let mut client = server.client().await;
    let long = "a".repeat(16 << 10);
    let err = open(&mut client, &long).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument, "{}", err.message());
    assert!(err.message().len() < 300, "{} bytes", err.message().len());
    assert!(err.message().contains("object_class"), "{}", err.message());

    let plan = client
        .plan_grasp(pb::PlanGraspRequest {
            session_id: long.clone(),
            task: "handover".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(plan.code(), Code::InvalidArgument, "{}", plan.message());
    assert!(plan.message().len() < 300, "{} bytes", plan.message().len());
    let close = client
        .close_session(pb::CloseSessionRequest { session_id: long })
        .await
        .unwrap_err();
    assert_eq!(close.code(), Code::InvalidArgument, "{}", close.message());
    assert!(
        close.message().len() < 300,
        "{} bytes",
        close.message().len()
    );
    // An unknown id of ordinary length is NOT_FOUND, quoted in full.
    let unknown = client
        .close_session(pb::CloseSessionRequest {
            session_id: "0123abcd".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(unknown.code(), Code::NotFound);
    assert!(
        unknown.message().contains("\"0123abcd\""),
        "{}",
        unknown.message()
    );
    server.stop().await;
}

/// Defect 8: one client cannot take every slot; behind one address, a configured metadata
/// key tells robots apart.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_are_limited_per_client() {
    let mut config = test_config(shipped_models());
    config.sessions.max_sessions_per_client = 2;
    let server = TestServer::start(config).await;
    let mut client = server.client().await;
    open(&mut client, "cup").await.unwrap();
    open(&mut client, "cup").await.unwrap();
    let err = open(&mut client, "cup").await.unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted, "{}", err.message());
    assert!(err.message().contains("127.0.0.1"), "{}", err.message());
    server.stop().await;

    let mut config = test_config(shipped_models());
    config.sessions.max_sessions_per_client = 1;
    config.sessions.client_key = ClientKeySource::Metadata("x-robot-id".into());
    let server = TestServer::start(config).await;
    let mut client = server.client().await;
    let open_as = |robot: &str| {
        let mut request = tonic::Request::new(pb::OpenSessionRequest {
            object_class: "cup".into(),
            ..Default::default()
        });
        request
            .metadata_mut()
            .insert("x-robot-id", robot.parse().unwrap());
        request
    };
    client.open_session(open_as("arm-1")).await.unwrap();
    client.open_session(open_as("arm-2")).await.unwrap();
    let err = client.open_session(open_as("arm-1")).await.unwrap_err();
    assert_eq!(err.code(), Code::ResourceExhausted, "{}", err.message());
    server.stop().await;
}

/// Plans once on a fresh server with `policy`; returns the server, the session and the plan.
async fn planned_with(policy: ArtefactPolicy) -> (TestServer, String, String) {
    let mut config = test_config(shipped_models());
    config.plan_artefacts = policy;
    let server = TestServer::start(config).await;
    let mut client = server.client().await;
    let id = open(&mut client, "cup").await.unwrap();
    stream(&mut client, &id, &wire_frames("cup", 1, 3))
        .await
        .unwrap();
    let plan = client
        .plan_grasp(pb::PlanGraspRequest {
            session_id: id.clone(),
            task: "handover".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(plan.plan_id.len(), 32, "128-bit plan ids");
    (server, id, plan.plan_id)
}

/// Defect 8: plan artefacts need the admin token by default; as capabilities they need
/// only the id and expire with the session; off, they do not exist.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_artefacts_follow_the_policy() {
    let http = reqwest::Client::new();
    let get = |server: &TestServer, path: String, token: bool| {
        let mut request = http.get(server.url(&path));
        if token {
            request = request.bearer_auth(ADMIN_TOKEN);
        }
        request.send()
    };

    let (server, _, plan_id) = planned_with(ArtefactPolicy::Token).await;
    let ply = format!("/plans/{plan_id}/surface.ply");
    assert_eq!(
        get(&server, ply.clone(), false).await.unwrap().status(),
        401
    );
    assert_eq!(get(&server, ply.clone(), true).await.unwrap().status(), 200);
    let page = get(&server, "/".into(), false)
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        !page.contains(&plan_id),
        "the public dashboard lists no plan"
    );
    let page = get(&server, "/".into(), true)
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(page.contains(&plan_id), "an admin sees the plan list");
    server.stop().await;

    let (server, session_id, plan_id) = planned_with(ArtefactPolicy::Capability).await;
    let png = format!("/plans/{plan_id}/heatmap.png");
    assert_eq!(
        get(&server, png.clone(), false).await.unwrap().status(),
        200
    );
    let page = get(&server, "/".into(), true)
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(!page.contains(&plan_id), "capabilities are never listed");
    let mut client = server.client().await;
    client
        .close_session(pb::CloseSessionRequest { session_id })
        .await
        .unwrap();
    assert_eq!(get(&server, png, false).await.unwrap().status(), 404);
    server.stop().await;

    let (server, _, plan_id) = planned_with(ArtefactPolicy::Off).await;
    let png = format!("/plans/{plan_id}/heatmap.png");
    assert_eq!(get(&server, png, true).await.unwrap().status(), 404);
    server.stop().await;
}
