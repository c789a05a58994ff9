//! Frames on the wire ↔ core frames: sizes checked before any buffer is decoded, then
//! intrinsics, depth, mask, colour, pose and keypoints validated one by one.

use super::{invalid, point_to_pb, pose_from_pb, pose_to_pb, vector_from_pb};
use crate::camera::{ColorImage, DepthImage, Frame, Intrinsics, Keypoint2d, Mask};
use crate::geometry::Point3;
use crate::pipeline::Observation;
use crate::service::api;
use crate::service::errors::ServiceError;
use crate::service::proto::v1 as pb;
use std::collections::BTreeMap;

/// Longest keypoint name accepted (class definitions use short snake_case names).
const MAX_KEYPOINT_NAME_LEN: usize = 64;
/// Farthest a given 3-D keypoint may be from the world origin, metres: a robot's workspace
/// is a few metres; 1e308 is finite but no position.
const MAX_KEYPOINT_DISTANCE_M: f64 = 100.0;

/// Checks a frame's declared size against the server's limit before decoding any buffer,
/// so an oversized frame costs nothing.
pub fn check_frame_size(frame: &pb::Frame, max_frame_pixels: u64) -> Result<(), ServiceError> {
    let k = frame
        .intrinsics
        .as_ref()
        .ok_or_else(|| invalid("frame.intrinsics is missing"))?;
    let pixels = k.width as u64 * k.height as u64;
    if pixels > max_frame_pixels {
        return Err(ServiceError::ResourceExhausted(format!(
            "frame is {}×{} = {pixels} pixels, more than this server's limit of {max_frame_pixels}",
            k.width, k.height
        )));
    }
    Ok(())
}

/// Decodes and validates one wire frame into a core [`Frame`], plus the 3-D keypoints the
/// client already knows (world frame).
pub fn frame_from_pb(frame: &pb::Frame) -> Result<(Frame, BTreeMap<String, Point3>), ServiceError> {
    let k = frame
        .intrinsics
        .as_ref()
        .ok_or_else(|| invalid("frame.intrinsics is missing"))?;
    let intrinsics = Intrinsics {
        width: k.width,
        height: k.height,
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
    };
    intrinsics.validate()?;
    let (width, height) = (k.width, k.height);
    let depth = depth_from_pb(frame, width, height)?;
    let mask = match &frame.mask {
        Some(mask) => Some(Mask::new(
            width,
            height,
            mask.object.iter().map(|&b| b != 0).collect(),
        )?),
        None => None,
    };
    let color = match &frame.color {
        Some(color) => Some(ColorImage::new(width, height, color.rgb8.clone())?),
        None => None,
    };
    let world_from_camera = pose_from_pb(frame.world_from_camera.as_ref(), "world_from_camera")?;
    let mut keypoints_2d = Vec::with_capacity(frame.keypoints_2d.len());
    for kp in &frame.keypoints_2d {
        check_keypoint_name(&kp.name)?;
        keypoints_2d.push(Keypoint2d {
            name: kp.name.clone(),
            u: kp.u,
            v: kp.v,
            confidence: kp.confidence,
        });
    }
    let mut keypoints_3d = BTreeMap::new();
    for kp in &frame.keypoints_3d {
        check_keypoint_name(&kp.name)?;
        let position = kp
            .position
            .as_ref()
            .ok_or_else(|| invalid(format!("3-D keypoint {:?} has no position", kp.name)))?;
        let position = vector_from_pb(position, &format!("3-D keypoint {:?}", kp.name))?;
        if position.norm() > MAX_KEYPOINT_DISTANCE_M {
            return Err(invalid(format!(
                "3-D keypoint {:?} is {:.3e} m from the world origin, more than {MAX_KEYPOINT_DISTANCE_M} m",
                kp.name,
                position.norm()
            )));
        }
        keypoints_3d.insert(kp.name.clone(), Point3::from(position));
    }
    let frame = Frame {
        intrinsics,
        depth,
        mask,
        color,
        world_from_camera,
        keypoints_2d,
    };
    frame.validate()?;
    Ok((frame, keypoints_3d))
}

/// The frame's depth buffer in either wire encoding.
fn depth_from_pb(frame: &pb::Frame, width: u32, height: u32) -> Result<DepthImage, ServiceError> {
    let depth = frame
        .depth
        .as_ref()
        .ok_or_else(|| invalid("frame.depth is missing"))?;
    Ok(match &depth.encoding {
        Some(pb::depth_image::Encoding::U16Le(bytes)) => {
            if bytes.len() % 2 != 0 {
                return Err(invalid(format!(
                    "depth u16_le has {} bytes, not a whole number of u16 values",
                    bytes.len()
                )));
            }
            let raw: Vec<u16> = bytes
                .chunks_exact(2)
                .map(|c| u16::from_le_bytes([c[0], c[1]]))
                .collect();
            DepthImage::from_u16(width, height, &raw, depth.depth_scale)?
        }
        Some(pb::depth_image::Encoding::F32LeM(bytes)) => {
            if bytes.len() % 4 != 0 {
                return Err(invalid(format!(
                    "depth f32_le_m has {} bytes, not a whole number of f32 values",
                    bytes.len()
                )));
            }
            let depth_m: Vec<f32> = bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            DepthImage::from_f32_m(width, height, depth_m)?
        }
        None => return Err(invalid("frame.depth has neither u16_le nor f32_le_m")),
    })
}

fn check_keypoint_name(name: &str) -> Result<(), ServiceError> {
    if name.is_empty() || name.len() > MAX_KEYPOINT_NAME_LEN {
        return Err(invalid(format!(
            "keypoint name {} must have 1 to {MAX_KEYPOINT_NAME_LEN} characters",
            api::echo(name)
        )));
    }
    Ok(())
}

/// A wire frame as the core's [`Observation`].
pub fn observation_from_pb(frame: &pb::Frame) -> Result<Observation, ServiceError> {
    let (frame, keypoints_3d) = frame_from_pb(frame)?;
    Ok(Observation {
        frame,
        keypoints_3d,
    })
}

/// Encodes a core frame for the wire (used by the demo, tests and the load generator).
/// Depth goes as 16-bit millimetres when `u16_mm` is set, as float metres otherwise.
pub fn frame_to_pb(
    frame: &Frame,
    keypoints_3d: &BTreeMap<String, Point3>,
    u16_mm: bool,
) -> pb::Frame {
    let k = &frame.intrinsics;
    let depth = if u16_mm {
        let raw = frame.depth.to_u16(0.001);
        pb::DepthImage {
            encoding: Some(pb::depth_image::Encoding::U16Le(
                raw.iter().flat_map(|v| v.to_le_bytes()).collect(),
            )),
            depth_scale: 0.001,
        }
    } else {
        pb::DepthImage {
            encoding: Some(pb::depth_image::Encoding::F32LeM(
                frame
                    .depth
                    .depth_m
                    .iter()
                    .flat_map(|v| v.to_le_bytes())
                    .collect(),
            )),
            depth_scale: 0.0,
        }
    };
    pb::Frame {
        intrinsics: Some(pb::Intrinsics {
            width: k.width,
            height: k.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
        }),
        depth: Some(depth),
        mask: frame.mask.as_ref().map(|m| pb::Mask {
            object: m.object.iter().map(|&b| u8::from(b)).collect(),
        }),
        color: frame.color.as_ref().map(|c| pb::ColorImage {
            rgb8: c.rgb.clone(),
        }),
        world_from_camera: Some(pose_to_pb(&frame.world_from_camera)),
        keypoints_2d: frame
            .keypoints_2d
            .iter()
            .map(|kp| pb::Keypoint2d {
                name: kp.name.clone(),
                u: kp.u,
                v: kp.v,
                confidence: kp.confidence,
            })
            .collect(),
        keypoints_3d: keypoints_3d
            .iter()
            .map(|(name, p)| pb::Keypoint3d {
                name: name.clone(),
                position: Some(point_to_pb(p)),
            })
            .collect(),
    }
}
