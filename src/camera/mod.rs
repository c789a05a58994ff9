//! Cameras: pinhole intrinsics, depth images, masks, colour, one observed frame, and the
//! RealSense noise model of sec. IV-A (eq. 7–9, in [`noise`]), and what a view saw beside
//! its object ([`silhouette`]).
//!
//! The camera frame is the optical frame: x right, y down, z forward along the optical
//! axis. Depth is the z coordinate (not the ray length). Pixel centres sit at integer
//! coordinates, so pixel (0, 0) covers [-0.5, 0.5]².

pub mod noise;
pub mod silhouette;

pub use noise::NoiseModel;
pub use silhouette::Silhouette;

use crate::geometry::{Isometry3, Point3};

/// Why camera data was rejected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    /// Width, height or a focal length is zero/negative, or a value is not finite.
    #[error("bad intrinsics: {0}")]
    BadIntrinsics(String),
    /// A pixel buffer does not have width × height entries.
    #[error("{what} buffer has {got} values, expected {width}×{height} = {expected}")]
    BufferSize {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        got: usize,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// width × height (× channels).
        expected: usize,
    },
    /// The depth scale is not a positive finite number.
    #[error("depth scale must be positive and finite, got {0}")]
    BadDepthScale(f64),
    /// An image's size differs from the intrinsics.
    #[error("{what} is {got_width}×{got_height} but the intrinsics say {width}×{height}")]
    SizeMismatch {
        /// Which image.
        what: &'static str,
        /// Image width.
        got_width: u32,
        /// Image height.
        got_height: u32,
        /// Intrinsics width.
        width: u32,
        /// Intrinsics height.
        height: u32,
    },
    /// The mask selects no pixel.
    #[error("the object mask is empty: no pixel is marked as object")]
    EmptyMask,
    /// A keypoint observation is not finite or its confidence is outside [0, 1].
    #[error("keypoint {name:?} observation is invalid: {why}")]
    BadKeypoint {
        /// Keypoint name.
        name: String,
        /// What is wrong.
        why: String,
    },
}

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// The RealSense D415 colour-aligned depth at 1280×720: f = 0.5·1280 / tan(65°/2)
    /// (eq. 8), principal point at the image centre.
    pub fn d415_1280x720() -> Self {
        let f = 0.5 * 1280.0 / (65.0f64.to_radians() / 2.0).tan();
        Intrinsics {
            width: 1280,
            height: 720,
            fx: f,
            fy: f,
            cx: 639.5,
            cy: 359.5,
        }
    }

    /// The D415's field of view at a smaller (or larger) image `width`, 16:9: the focal
    /// lengths scale with the width, the principal point stays at the centre. Used for fast
    /// renders (320 or 640 pixels wide) that keep the camera's geometry.
    pub fn d415_at_width(width: u32) -> Self {
        let full = Intrinsics::d415_1280x720();
        let s = f64::from(width) / f64::from(full.width);
        let height = (f64::from(full.height) * s).round() as u32;
        Intrinsics {
            width,
            height,
            fx: full.fx * s,
            fy: full.fy * s,
            cx: (f64::from(width) - 1.0) / 2.0,
            cy: (f64::from(height) - 1.0) / 2.0,
        }
    }

    /// Checks sizes and focal lengths are positive and everything is finite.
    pub fn validate(&self) -> Result<(), CameraError> {
        if self.width == 0 || self.height == 0 {
            return Err(CameraError::BadIntrinsics(format!(
                "image size {}×{} must be positive",
                self.width, self.height
            )));
        }
        if !(self.fx.is_finite() && self.fy.is_finite() && self.fx > 0.0 && self.fy > 0.0) {
            return Err(CameraError::BadIntrinsics(format!(
                "focal lengths fx={} fy={} must be positive and finite",
                self.fx, self.fy
            )));
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(CameraError::BadIntrinsics(
                "principal point must be finite".into(),
            ));
        }
        Ok(())
    }

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Projects a point in the camera frame to pixel coordinates `(u, v)`; `None` behind
    /// the camera.
    pub fn project(&self, point_in_camera: &Point3) -> Option<(f64, f64)> {
        if point_in_camera.z <= 1e-9 {
            return None;
        }
        Some((
            self.fx * point_in_camera.x / point_in_camera.z + self.cx,
            self.fy * point_in_camera.y / point_in_camera.z + self.cy,
        ))
    }

    /// The camera-frame point at pixel `(u, v)` with depth `depth_m` (z, not ray length).
    pub fn backproject(&self, u: f64, v: f64, depth_m: f64) -> Point3 {
        Point3::new(
            (u - self.cx) / self.fx * depth_m,
            (v - self.cy) / self.fy * depth_m,
            depth_m,
        )
    }
}

/// A depth image in metres along the optical axis; 0 or NaN means no measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Row-major depth, metres.
    pub depth_m: Vec<f32>,
}

impl DepthImage {
    /// From 32-bit float metres.
    pub fn from_f32_m(width: u32, height: u32, depth_m: Vec<f32>) -> Result<Self, CameraError> {
        check_len("depth", depth_m.len(), width, height, 1)?;
        Ok(DepthImage {
            width,
            height,
            depth_m,
        })
    }

    /// From 16-bit units where `value × depth_scale` is metres; 0 is invalid.
    pub fn from_u16(
        width: u32,
        height: u32,
        raw: &[u16],
        depth_scale: f64,
    ) -> Result<Self, CameraError> {
        if !(depth_scale.is_finite() && depth_scale > 0.0) {
            return Err(CameraError::BadDepthScale(depth_scale));
        }
        check_len("depth", raw.len(), width, height, 1)?;
        let depth_m = raw
            .iter()
            .map(|&v| (v as f64 * depth_scale) as f32)
            .collect();
        Ok(DepthImage {
            width,
            height,
            depth_m,
        })
    }

    /// Depth at pixel `(x, y)` if valid (finite and positive).
    pub fn get_m(&self, x: u32, y: u32) -> Option<f32> {
        let d = self.depth_m[(y * self.width + x) as usize];
        (d.is_finite() && d > 0.0).then_some(d)
    }

    /// To 16-bit units with the given scale (rounded; out-of-range and invalid become 0).
    pub fn to_u16(&self, depth_scale: f64) -> Vec<u16> {
        self.depth_m
            .iter()
            .map(|&d| {
                if d.is_finite() && d > 0.0 {
                    let units = (d as f64 / depth_scale).round();
                    if units >= 1.0 && units <= u16::MAX as f64 {
                        units as u16
                    } else {
                        0
                    }
                } else {
                    0
                }
            })
            .collect()
    }
}

/// An object mask: true where the pixel belongs to the object.
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Row-major, true = object.
    pub object: Vec<bool>,
}

impl Mask {
    /// Builds a mask, rejecting a wrong size or a mask with no object pixel.
    pub fn new(width: u32, height: u32, object: Vec<bool>) -> Result<Self, CameraError> {
        check_len("mask", object.len(), width, height, 1)?;
        if !object.iter().any(|&b| b) {
            return Err(CameraError::EmptyMask);
        }
        Ok(Mask {
            width,
            height,
            object,
        })
    }

    /// True if pixel `(x, y)` is object.
    pub fn is_object(&self, x: u32, y: u32) -> bool {
        self.object[(y * self.width + x) as usize]
    }
}

/// An 8-bit RGB colour image (only carried through for visualisation).
#[derive(Debug, Clone, PartialEq)]
pub struct ColorImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Row-major RGB triples.
    pub rgb: Vec<u8>,
}

impl ColorImage {
    /// Builds a colour image, checking the buffer holds width × height × 3 bytes.
    pub fn new(width: u32, height: u32, rgb: Vec<u8>) -> Result<Self, CameraError> {
        check_len("colour", rgb.len(), width, height, 3)?;
        Ok(ColorImage { width, height, rgb })
    }
}

/// One 2-D keypoint detection in a colour image.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Keypoint2d {
    /// Semantic keypoint name (from the class definition).
    pub name: String,
    /// Column, pixels.
    pub u: f64,
    /// Row, pixels.
    pub v: f64,
    /// Detector confidence in [0, 1].
    pub confidence: f64,
}

/// One observation of the object: what a robot sends per view.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Camera intrinsics.
    pub intrinsics: Intrinsics,
    /// Depth, metres.
    pub depth: DepthImage,
    /// Object mask; `None` integrates every valid pixel.
    pub mask: Option<Mask>,
    /// Colour image, if sent.
    pub color: Option<ColorImage>,
    /// Camera optical frame in the world frame.
    pub world_from_camera: Isometry3,
    /// 2-D keypoint detections in this view.
    pub keypoints_2d: Vec<Keypoint2d>,
}

impl Frame {
    /// Checks that intrinsics are sane, every image matches them, and keypoints are finite.
    /// The pose is already validated when it is built from the wire (see `geometry::pose`).
    pub fn validate(&self) -> Result<(), CameraError> {
        let k = &self.intrinsics;
        k.validate()?;
        let sizes = [
            ("depth", Some((self.depth.width, self.depth.height))),
            ("mask", self.mask.as_ref().map(|m| (m.width, m.height))),
            ("colour", self.color.as_ref().map(|c| (c.width, c.height))),
        ];
        for (what, size) in sizes {
            if let Some((w, h)) = size {
                if (w, h) != (k.width, k.height) {
                    return Err(CameraError::SizeMismatch {
                        what,
                        got_width: w,
                        got_height: h,
                        width: k.width,
                        height: k.height,
                    });
                }
            }
        }
        for kp in &self.keypoints_2d {
            if !(kp.u.is_finite() && kp.v.is_finite()) {
                return Err(CameraError::BadKeypoint {
                    name: kp.name.clone(),
                    why: "pixel coordinates are not finite".into(),
                });
            }
            if !(0.0..=1.0).contains(&kp.confidence) {
                return Err(CameraError::BadKeypoint {
                    name: kp.name.clone(),
                    why: format!("confidence {} is outside [0, 1]", kp.confidence),
                });
            }
        }
        Ok(())
    }
}

fn check_len(
    what: &'static str,
    got: usize,
    width: u32,
    height: u32,
    channels: usize,
) -> Result<(), CameraError> {
    let expected = width as usize * height as usize * channels;
    if got != expected || expected == 0 {
        return Err(CameraError::BufferSize {
            what,
            got,
            width,
            height,
            expected,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::Intrinsics;

    #[test]
    fn scaled_d415_keeps_the_field_of_view() {
        let full = Intrinsics::d415_1280x720();
        let half = Intrinsics::d415_at_width(640);
        assert_eq!((half.width, half.height), (640, 360));
        assert!((half.fx - full.fx / 2.0).abs() < 1e-12);
        assert_eq!((half.cx, half.cy), (319.5, 179.5));
        let hfov = |k: &Intrinsics| 2.0 * (0.5 * k.width as f64 / k.fx).atan();
        assert!((hfov(&half) - hfov(&full)).abs() < 1e-12);
        assert!((hfov(&full) - 65.0f64.to_radians()).abs() < 1e-12);
    }
}
