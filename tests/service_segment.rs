//! A frame without a mask over the real server (gRPC on loopback port 0): the server
//! segments the object from depth and says, per frame, which cluster it took, how many
//! pixels it has and why; keypoints on two objects are refused with INVALID_ARGUMENT.
//! Uses PCL's milk-carton-and-bottles scene from `../shared/data/rgbd` and skips without it.

mod rgbd_common;
mod service_common;

use keygrasp::service::proto::v1 as pb;
use service_common::{open, stream, test_config, TestServer};
use tonic::Code;

/// The scene as a wire frame without a mask, the camera at the world origin.
fn wire_frame(keypoints: &[(&str, f64, f64)]) -> Option<pb::Frame> {
    let frame = rgbd_common::frame(
        &rgbd_common::capture_dir("pcl_milk_cartoon_clorox"),
        keypoints,
        false,
    )?;
    Some(keygrasp::service::convert::frame_to_pb(
        &frame,
        &Default::default(),
        true,
    ))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frame_without_a_mask_reports_the_cluster_it_took() {
    // Placed by hand on the milk carton (columns 228–335, rows 55–235 of color.png).
    let Some(carton) = wire_frame(&[("top", 280.0, 150.0), ("bottom", 265.0, 205.0)]) else {
        return;
    };
    let server = TestServer::start(test_config(service_common::shipped_models())).await;
    let mut client = server.client().await;
    let id = open(&mut client, "cup").await.unwrap();
    let summary = stream(&mut client, &id, &[carton]).await.unwrap();
    assert_eq!(summary.frames_accepted, 1);
    assert_eq!(summary.segmentations.len(), 1, "{summary:?}");
    let s = &summary.segmentations[0];
    println!("{s:?}");
    assert_eq!(s.frame_index, 0);
    assert!(s.cluster < s.cluster_count);
    assert!(
        s.cluster_count >= 3,
        "carton, bleach and detergent: {}",
        s.cluster_count
    );
    assert!(
        (3000..20000).contains(&s.pixel_count),
        "{} px",
        s.pixel_count
    );
    assert!(s.reason.contains("top, bottom"), "{}", s.reason);
    let table = s.table.as_ref().unwrap();
    assert!(table.adopted, "the session had no table");
    // The carpet, seen from above and in front: its normal points up toward the camera (−y
    // in the optical frame) and it lies about a metre below and ahead.
    let n = table.plane.as_ref().unwrap().normal.as_ref().unwrap();
    assert!(n.y < -0.5, "{n:?}");
    assert!(table.rms_m < 0.006, "{} m", table.rms_m);
    // Only the carton's pixels were fused.
    assert!(summary.pixels_used <= s.pixel_count);
    assert!(summary.pixels_used as f64 > 0.9 * s.pixel_count as f64);

    // Keypoints on the carton and on the bleach: refused, not guessed.
    let both = wire_frame(&[("top", 280.0, 150.0), ("bottom", 450.0, 210.0)]).unwrap();
    let id = open(&mut client, "cup").await.unwrap();
    let err = stream(&mut client, &id, &[both]).await.unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument, "{err:?}");
    assert!(
        err.message().contains("2 different clusters"),
        "{}",
        err.message()
    );
    server.stop().await;
}
