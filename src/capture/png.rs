//! PNG reading and writing for captures: 16-bit depth, 8-bit masks, 8-bit RGB colour.
//! Decoding goes by content, not extension, and refuses bit depths the format does not allow
//! rather than silently rescaling them (an 8-bit "depth" would be off by orders of magnitude).

use super::CaptureError;
use crate::camera::{ColorImage, DepthImage, Mask};
use image::{DynamicImage, ImageBuffer, ImageReader, Limits, Luma, Rgb};
use std::io::Cursor;
use std::path::Path;

/// Largest width or height a capture image may declare. Checked from the header before any
/// pixel buffer is allocated, so a 20-byte file claiming 10⁶ × 10⁶ pixels costs nothing.
pub const MAX_IMAGE_SIDE_PX: u32 = 8192;

/// Largest allocation the decoder may make for one image (a 8192² RGB image is 192 MiB).
const MAX_DECODE_BYTES: u64 = 256 << 20;

fn decode_bytes(bytes: &[u8], source: &Path, field: &str) -> Result<DynamicImage, CaptureError> {
    let fail = |why: String| CaptureError::Field {
        path: source.to_path_buf(),
        field: field.to_string(),
        why,
    };
    let mut reader = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| fail(format!("cannot read image: {e}")))?;
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE_PX);
    limits.max_image_height = Some(MAX_IMAGE_SIDE_PX);
    limits.max_alloc = Some(MAX_DECODE_BYTES);
    reader.limits(limits);
    reader
        .decode()
        .map_err(|e| fail(format!("cannot decode image: {e}")))
}

fn read_file(path: &Path) -> Result<Vec<u8>, CaptureError> {
    std::fs::read(path).map_err(|source| CaptureError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Decodes a 16-bit greyscale depth PNG: `(width, height, raw units)`. `source` and
/// `field` only name the image in errors.
pub fn decode_depth_png(
    bytes: &[u8],
    source: &Path,
    field: &str,
) -> Result<(u32, u32, Vec<u16>), CaptureError> {
    match decode_bytes(bytes, source, field)? {
        DynamicImage::ImageLuma16(image) => Ok((image.width(), image.height(), image.into_raw())),
        other => Err(CaptureError::Field {
            path: source.to_path_buf(),
            field: field.to_string(),
            why: format!(
                "depth must be a 16-bit greyscale PNG, found {:?}",
                other.color()
            ),
        }),
    }
}

/// Reads a 16-bit greyscale depth PNG file.
pub(super) fn read_depth(path: &Path, field: &str) -> Result<(u32, u32, Vec<u16>), CaptureError> {
    decode_depth_png(&read_file(path)?, path, field)
}

/// Decodes an 8-bit greyscale mask PNG: `(width, height, object flags)`, non-zero = object.
pub fn decode_mask_png(
    bytes: &[u8],
    source: &Path,
    field: &str,
) -> Result<(u32, u32, Vec<bool>), CaptureError> {
    match decode_bytes(bytes, source, field)? {
        DynamicImage::ImageLuma8(image) => Ok((
            image.width(),
            image.height(),
            image.as_raw().iter().map(|&v| v != 0).collect(),
        )),
        other => Err(CaptureError::Field {
            path: source.to_path_buf(),
            field: field.to_string(),
            why: format!(
                "mask must be an 8-bit greyscale PNG, found {:?}",
                other.color()
            ),
        }),
    }
}

/// Reads an 8-bit greyscale mask PNG file.
pub(super) fn read_mask(path: &Path, field: &str) -> Result<(u32, u32, Vec<bool>), CaptureError> {
    decode_mask_png(&read_file(path)?, path, field)
}

/// Decodes an 8-bit RGB (or RGBA, alpha dropped) colour PNG.
pub fn decode_color_png(
    bytes: &[u8],
    source: &Path,
    field: &str,
) -> Result<ColorImage, CaptureError> {
    let rgb = match decode_bytes(bytes, source, field)? {
        DynamicImage::ImageRgb8(image) => image,
        DynamicImage::ImageRgba8(image) => DynamicImage::ImageRgba8(image).into_rgb8(),
        other => {
            return Err(CaptureError::Field {
                path: source.to_path_buf(),
                field: field.to_string(),
                why: format!("colour must be an 8-bit RGB PNG, found {:?}", other.color()),
            })
        }
    };
    let (width, height) = rgb.dimensions();
    ColorImage::new(width, height, rgb.into_raw()).map_err(|e| CaptureError::Field {
        path: source.to_path_buf(),
        field: field.to_string(),
        why: e.to_string(),
    })
}

/// Reads an 8-bit RGB (or RGBA) colour PNG file.
pub(super) fn read_color(path: &Path, field: &str) -> Result<ColorImage, CaptureError> {
    decode_color_png(&read_file(path)?, path, field)
}

fn save_error(path: &Path, e: image::ImageError) -> CaptureError {
    CaptureError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    }
}

fn buffer_error(path: &Path, what: &str) -> CaptureError {
    CaptureError::Field {
        path: path.to_path_buf(),
        field: what.to_string(),
        why: "buffer size does not match the image size".into(),
    }
}

/// Writes depth as 16-bit units of `depth_scale` metres (0 = invalid or out of range).
pub(super) fn write_depth(
    path: &Path,
    depth: &DepthImage,
    depth_scale: f64,
) -> Result<(), CaptureError> {
    let image: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(depth.width, depth.height, depth.to_u16(depth_scale))
            .ok_or_else(|| buffer_error(path, "depth"))?;
    image.save(path).map_err(|e| save_error(path, e))
}

/// Writes a mask as 8-bit, 255 = object.
pub(super) fn write_mask(path: &Path, mask: &Mask) -> Result<(), CaptureError> {
    let raw = mask
        .object
        .iter()
        .map(|&b| if b { 255 } else { 0 })
        .collect();
    let image: ImageBuffer<Luma<u8>, Vec<u8>> = ImageBuffer::from_raw(mask.width, mask.height, raw)
        .ok_or_else(|| buffer_error(path, "mask"))?;
    image.save(path).map_err(|e| save_error(path, e))
}

/// Writes an RGB colour image.
pub(super) fn write_color(path: &Path, color: &ColorImage) -> Result<(), CaptureError> {
    let image: ImageBuffer<Rgb<u8>, Vec<u8>> =
        ImageBuffer::from_raw(color.width, color.height, color.rgb.clone())
            .ok_or_else(|| buffer_error(path, "color"))?;
    image.save(path).map_err(|e| save_error(path, e))
}
