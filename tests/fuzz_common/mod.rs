//! Shared by the fuzz tests (`tests/fuzz_*.rs`, proptest, ≥ 10⁴ inputs per target) and the
//! fuzz bench (`examples/fuzz_bench.rs`, ≥ 10⁶ inputs per target): valid seed inputs for
//! every decoder, the mutations applied to them, and one entry point per target that feeds
//! a mutated input to the decoder and throws the result away (an error is a pass; only a
//! panic, an abort or a hang fails).

#![allow(dead_code)]

use keygrasp::camera::{ColorImage, DepthImage, Frame, Intrinsics, Keypoint2d, Mask};
use keygrasp::capture::Capture;
use keygrasp::geometry::{ply, pose_from_parts, Plane, Point3, TriMesh, Vector3};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One mutation of a byte string: `(position, byte, kind)`; the position is taken modulo
/// the current length.
pub type Op = (usize, u8, u8);

/// Values that break naive numeric code, spliced into JSON number fields.
pub const EXTREME_NUMBERS: [&str; 12] = [
    "1e308",
    "-1e308",
    "1e-300",
    "0",
    "-0",
    "1e999",
    "-1",
    "4294967296",
    "18446744073709551616",
    "0.5",
    "65535",
    "-2147483649",
];

/// Applies `ops` to `seed`: overwrite, insert, delete, duplicate a slice, or splice an
/// extreme number.
pub fn mutate(seed: &[u8], ops: &[Op]) -> Vec<u8> {
    let mut out = seed.to_vec();
    for &(at, byte, kind) in ops {
        let len = out.len();
        let i = if len == 0 { 0 } else { at % len };
        match kind % 6 {
            0 if len > 0 => out[i] = byte,
            1 => out.insert(i.min(len), byte),
            2 if len > 0 => {
                out.remove(i);
            }
            3 if len > 0 => {
                let end = (i + 1 + byte as usize).min(len);
                let chunk = out[i..end].to_vec();
                let at = (i + byte as usize * 7) % (len + 1);
                out.splice(at..at, chunk);
            }
            4 => {
                let n = EXTREME_NUMBERS[byte as usize % EXTREME_NUMBERS.len()].as_bytes();
                out.splice(i.min(len)..i.min(len), n.iter().copied());
            }
            5 if len > 0 => out[i] ^= 1 << (byte % 8),
            _ => {}
        }
    }
    out
}

/// Replaces the JSON number values of `text` at the chosen positions (indices modulo the
/// count of numbers) with extreme numbers: structural fuzzing that keeps the JSON valid.
pub fn mutate_numbers(text: &str, picks: &[(usize, u8)]) -> String {
    let mut value: serde_json::Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(_) => return text.to_string(),
    };
    fn numbers<'a>(v: &'a mut serde_json::Value, out: &mut Vec<&'a mut serde_json::Value>) {
        match v {
            serde_json::Value::Number(_) => out.push(v),
            serde_json::Value::Array(items) => items.iter_mut().for_each(|i| numbers(i, out)),
            serde_json::Value::Object(map) => map.values_mut().for_each(|i| numbers(i, out)),
            _ => {}
        }
    }
    let mut slots = Vec::new();
    numbers(&mut value, &mut slots);
    let count = slots.len();
    if count == 0 {
        return text.to_string();
    }
    let mut chosen: Vec<(usize, u8)> = picks.iter().map(|&(i, b)| (i % count, b)).collect();
    chosen.sort();
    chosen.dedup_by_key(|c| c.0);
    for (i, b) in chosen.into_iter().rev() {
        let replacement = EXTREME_NUMBERS[b as usize % EXTREME_NUMBERS.len()];
        // Out-of-range literals (1e999) are not representable: use the largest finite.
        let parsed = serde_json::from_str(replacement).unwrap_or(serde_json::json!(f64::MAX));
        *slots.swap_remove(i) = parsed;
    }
    value.to_string()
}

/// The valid inputs every target starts from, and a scratch directory.
pub struct Seeds {
    /// A saved capture (capture.json + PNGs) the JSON target resolves its images in.
    pub capture_dir: tempfile::TempDir,
    /// Its capture.json.
    pub capture_json: String,
    /// A binary PLY mesh with part labels, and the same mesh as ASCII.
    pub ply: Vec<Vec<u8>>,
    /// 16-bit depth, 8-bit mask and RGB colour PNGs.
    pub depth_png: Vec<u8>,
    /// See `depth_png`.
    pub mask_png: Vec<u8>,
    /// See `depth_png`.
    pub color_png: Vec<u8>,
    /// Where the PLY target writes its input (the reader takes a path).
    pub scratch: PathBuf,
}

fn frame() -> Frame {
    let (w, h) = (8, 6);
    let n = (w * h) as usize;
    Frame {
        intrinsics: Intrinsics {
            width: w,
            height: h,
            fx: 10.0,
            fy: 10.0,
            cx: 3.5,
            cy: 2.5,
        },
        depth: DepthImage::from_f32_m(w, h, (0..n).map(|i| 0.4 + i as f32 * 1e-3).collect())
            .unwrap(),
        mask: Some(Mask::new(w, h, (0..n).map(|i| i % 2 == 0).collect()).unwrap()),
        color: Some(ColorImage::new(w, h, (0..n * 3).map(|i| i as u8).collect()).unwrap()),
        world_from_camera: pose_from_parts([0.0, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0]).unwrap(),
        keypoints_2d: vec![Keypoint2d {
            name: "rim".into(),
            u: 2.0,
            v: 3.0,
            confidence: 0.9,
        }],
    }
}

fn tetrahedron() -> TriMesh {
    TriMesh::new(
        vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.05, 0.0, 0.0),
            Point3::new(0.0, 0.05, 0.0),
            Point3::new(0.0, 0.0, 0.05),
        ],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    )
    .unwrap()
}

impl Seeds {
    /// Writes the seed capture and reads back the seed files.
    pub fn new() -> Seeds {
        let capture_dir = tempfile::tempdir().unwrap();
        let mut keypoints_3d = BTreeMap::new();
        keypoints_3d.insert("rim".to_string(), Point3::new(0.0, 0.01, 0.02));
        let capture = Capture {
            object_class: "cup".into(),
            frames: vec![frame(), frame()],
            table: Plane::new(Vector3::z(), 0.0),
            keypoints_3d,
            ground_truth: None,
        };
        capture.save(capture_dir.path()).unwrap();
        let read = |rel: &str| std::fs::read(capture_dir.path().join(rel)).unwrap();
        let capture_json = String::from_utf8(read("capture.json")).unwrap();
        let (depth_png, mask_png, color_png) = (
            read("frames/000-depth.png"),
            read("frames/000-mask.png"),
            read("frames/000-color.png"),
        );
        let mesh_path = capture_dir.path().join("mesh.ply");
        let labels: Vec<String> = ["a", "b", "a", "c"].iter().map(|s| s.to_string()).collect();
        ply::write_mesh(&mesh_path, &tetrahedron(), Some(&labels)).unwrap();
        let binary = std::fs::read(&mesh_path).unwrap();
        let ascii = b"ply\nformat ascii 1.0\ncomment keygrasp-part 0 body\nelement vertex 4\n\
property float x\nproperty float y\nproperty float z\nproperty float score\n\
element face 2\nproperty list uchar int vertex_indices\nproperty int part\nend_header\n\
0 0 0 0.5\n1 0 0 0.25\n0 1 0 1\n0 0 1 0\n3 0 2 1 0\n4 0 1 3 2 0\n"
            .to_vec();
        let scratch = capture_dir.path().join("fuzz.ply");
        Seeds {
            capture_dir,
            capture_json,
            ply: vec![binary, ascii],
            depth_png,
            mask_png,
            color_png,
            scratch,
        }
    }

    /// Capture JSON target: byte mutations of capture.json, then validation and loading of
    /// the images it names.
    pub fn capture_json_bytes(&self, ops: &[Op]) {
        let bytes = mutate(self.capture_json.as_bytes(), ops);
        let text = String::from_utf8_lossy(&bytes);
        let _ = Capture::from_json_str(self.capture_dir.path(), &text);
    }

    /// Capture JSON target, structural: extreme values in the number fields.
    pub fn capture_json_numbers(&self, picks: &[(usize, u8)]) {
        let text = mutate_numbers(&self.capture_json, picks);
        let _ = Capture::from_json_str(self.capture_dir.path(), &text);
    }

    /// PLY target: a mutated mesh file read as a mesh and as vertex properties.
    pub fn ply(&self, which: usize, ops: &[Op]) {
        let bytes = mutate(&self.ply[which % self.ply.len()], ops);
        std::fs::write(&self.scratch, &bytes).unwrap();
        let _ = ply::read_mesh(&self.scratch);
        let _ = ply::read_vertex_properties(&self.scratch);
    }

    /// PNG target: a mutated depth, mask or colour image decoded as each kind; with
    /// `fix_crc`, chunk checksums are recomputed so the mutation reaches the decoder
    /// instead of stopping at the CRC check.
    pub fn png(&self, which: usize, ops: &[Op], fix_crc: bool) {
        let seed = [&self.depth_png, &self.mask_png, &self.color_png][which % 3];
        let mut bytes = mutate(seed, ops);
        if fix_crc {
            fix_png_crcs(&mut bytes);
        }
        let path = Path::new("fuzz.png");
        let _ = keygrasp::capture::decode_depth_png(&bytes, path, "depth");
        let _ = keygrasp::capture::decode_mask_png(&bytes, path, "mask");
        let _ = keygrasp::capture::decode_color_png(&bytes, path, "color");
    }
}

/// The proto → domain target: a wire frame encoded from [`frame`], mutated as bytes,
/// decoded with prost and converted as the service does (size check first).
pub struct ProtoSeed {
    /// The encoded `keygrasp.v1.Frame`.
    pub frame: Vec<u8>,
}

impl ProtoSeed {
    /// Encodes the seed frame (16-bit depth and float depth alternatives are both reached by
    /// mutation of the oneof tag).
    pub fn new() -> ProtoSeed {
        use prost::Message;
        let mut keypoints_3d = BTreeMap::new();
        keypoints_3d.insert("rim".to_string(), Point3::new(0.0, 0.01, 0.02));
        let wire = keygrasp::service::convert::frame_to_pb(&frame(), &keypoints_3d, true);
        ProtoSeed {
            frame: wire.encode_to_vec(),
        }
    }

    /// Decodes and converts one mutated frame.
    pub fn frame(&self, ops: &[Op]) {
        use prost::Message;
        let bytes = mutate(&self.frame, ops);
        let Ok(frame) = keygrasp::service::proto::v1::Frame::decode(bytes.as_slice()) else {
            return;
        };
        // As the service does: the declared size is checked before any buffer is used.
        if keygrasp::service::convert::check_frame_size(&frame, 1920 * 1080).is_ok() {
            let _ = keygrasp::service::convert::frame_from_pb(&frame);
        }
    }
}

impl Default for ProtoSeed {
    fn default() -> Self {
        ProtoSeed::new()
    }
}

impl Default for Seeds {
    fn default() -> Self {
        Seeds::new()
    }
}

/// CRC-32 (IEEE) as PNG chunks use it.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Rewrites the CRC of every whole chunk after the 8-byte signature.
fn fix_png_crcs(bytes: &mut [u8]) {
    let mut at = 8;
    while at + 12 <= bytes.len() {
        let len =
            u32::from_be_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]) as usize;
        let Some(end) = (at + 8).checked_add(len) else {
            return;
        };
        if end + 4 > bytes.len() {
            return;
        }
        let crc = crc32(&bytes[at + 4..end]);
        bytes[end..end + 4].copy_from_slice(&crc.to_be_bytes());
        at = end + 4;
    }
}

#[test]
fn the_crc_matches_the_png_specification_example() {
    // The IEND chunk's CRC is fixed by the standard.
    assert_eq!(crc32(b"IEND"), 0xae42_6082);
}
