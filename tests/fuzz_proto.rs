//! Fuzzing the proto → domain conversion on the stable toolchain: ≥ 10⁴ mutated encodings
//! of a valid `keygrasp.v1.Frame`, decoded with prost and converted through the service's
//! public entry points (`convert::check_frame_size`, then `convert::frame_from_pb`), and
//! ≥ 10⁴ frames with arbitrary numbers in every numeric field. An error is the right answer;
//! a panic fails.

mod fuzz_common;

use fuzz_common::ProtoSeed;
use keygrasp::service::convert;
use keygrasp::service::proto::v1 as pb;
use proptest::prelude::*;
use std::sync::OnceLock;

fn seed() -> &'static ProtoSeed {
    static SEED: OnceLock<ProtoSeed> = OnceLock::new();
    SEED.get_or_init(ProtoSeed::new)
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 10_000,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Any f64, with the extremes well represented.
fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        Just(1e308),
        Just(-1e308),
        Just(1e-300),
        Just(0.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        -10.0..10.0f64,
    ]
}

#[test]
fn the_seed_converts() {
    use prost::Message;
    let frame = pb::Frame::decode(seed().frame.as_slice()).unwrap();
    assert!(convert::frame_from_pb(&frame).is_ok());
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn mutated_frames_never_panic(ops in prop::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..12)) {
        seed().frame(&ops);
    }

    #[test]
    fn arbitrary_numbers_never_panic(
        k in prop::array::uniform4(number()),
        size in (0u32..64, 0u32..64),
        t in prop::array::uniform3(number()),
        q in prop::array::uniform4(number()),
        kp in prop::array::uniform3(number()),
        scale in number(),
    ) {
        use prost::Message;
        let mut frame = pb::Frame::decode(seed().frame.as_slice()).unwrap();
        if let Some(i) = frame.intrinsics.as_mut() {
            (i.width, i.height) = size;
            (i.fx, i.fy, i.cx, i.cy) = (k[0], k[1], k[2], k[3]);
        }
        if let Some(pose) = frame.world_from_camera.as_mut() {
            pose.translation = Some(pb::Vector3 { x: t[0], y: t[1], z: t[2] });
            pose.rotation = Some(pb::Quaternion { x: q[0], y: q[1], z: q[2], w: q[3] });
        }
        if let Some(first) = frame.keypoints_2d.first_mut() {
            (first.u, first.v, first.confidence) = (kp[0], kp[1], kp[2]);
        }
        if let Some(d) = frame.depth.as_mut() {
            d.depth_scale = scale;
        }
        if convert::check_frame_size(&frame, 1920 * 1080).is_ok() {
            let _ = convert::frame_from_pb(&frame);
        }
        let plane = pb::Plane { normal: Some(pb::Vector3 { x: q[0], y: q[1], z: q[2] }), offset_m: scale };
        let _ = convert::plane_from_pb(Some(&plane));
        let _ = convert::pose_from_pb(frame.world_from_camera.as_ref(), "world_from_base");
    }
}
