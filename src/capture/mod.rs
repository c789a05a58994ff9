//! Captures: the `keygrasp-capture/1` directory a robot records and keygrasp replays
//! (issue 2), with the optional top-level `keypoints_3d` of issue 3. The paper's four
//! masked RGB-D views (sec. III-D, IV-A) are what a capture holds.
//!
//! ```text
//! DIR/capture.json        format, object_class, depth_scale, table?, frames[], keypoints_3d?, ground_truth?
//! DIR/frames/NNN-*.png    16-bit depth (value × depth_scale = metres along the optical axis,
//!                         0 invalid), 8-bit mask (non-zero = object), 8-bit RGB colour
//! DIR/gt.ply              synthetic captures only: the true mesh, optionally a `part` per face
//! ```
//!
//! Loading validates everything and names the file and the field that is wrong. Two
//! departures from the bare format, both optional and ignored by older readers:
//! `ground_truth.parts` lists each part's density (`[{"name": "head", "density_kg_m3":
//! 7850}]`) so an evaluation can compute mass from a capture alone; and paths must stay
//! inside the capture directory (no absolute paths, no `..`, and no symlink out of it:
//! every path is canonicalised, see `paths.rs`), because a capture is data from outside and
//! must not make us read arbitrary files. Numbers must also be plausible, not merely
//! finite ([`plausible`]): a focal length of 1e-300 px or a camera 1e308 m away is an error
//! naming the field, not a capture that silently fuses into nothing.

mod json;
mod paths;
pub mod plausible;
mod png;
mod unmasked;

pub use json::FORMAT;
pub use png::{decode_color_png, decode_depth_png, decode_mask_png};

use crate::camera::{DepthImage, Frame, Mask};
use crate::geometry::ply::{self, PlyError};
use crate::geometry::Part;
use crate::geometry::{pose_from_parts, Plane, Point3, PoseJson, TriMesh, Vector3};
use json::{CaptureJson, FrameJson, GroundTruthJson, PartJson, TableJson};
use paths::CaptureDir;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The file inside a capture directory that describes it.
pub const CAPTURE_JSON: &str = "capture.json";

/// Why a capture could not be loaded or saved. Every variant names the file, and where it
/// applies the JSON field (`frames[2].world_from_camera`).
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// `capture.json` is not valid JSON or does not have the format's shape.
    #[error("{path}: malformed capture JSON: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// What serde found.
        source: serde_json::Error,
    },
    /// A field holds a value the format does not allow.
    #[error("{path}: field `{field}`: {why}")]
    Field {
        /// The file the value came from (capture.json or an image it names).
        path: PathBuf,
        /// The JSON field, e.g. `frames[0].intrinsics`.
        field: String,
        /// What is wrong.
        why: String,
    },
    /// The ground-truth mesh could not be read or written.
    #[error("field `ground_truth.mesh`: {0}")]
    Mesh(#[from] PlyError),
}

/// Ground truth of a synthetic capture (absent for real ones).
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    /// The true object surface, world frame, closed, outward winding.
    pub mesh: TriMesh,
    /// The part label of each triangle, if known.
    pub triangle_part: Option<Vec<String>>,
    /// The true 3-D semantic keypoints, world frame.
    pub keypoints: BTreeMap<String, Point3>,
    /// Density of each labelled part (empty if unknown).
    pub parts: Vec<Part>,
}

/// A recorded (or rendered) set of views of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct Capture {
    /// The object's class name, e.g. `cup`.
    pub object_class: String,
    /// The views, each validated.
    pub frames: Vec<Frame>,
    /// The support plane in world coordinates, if known.
    pub table: Option<Plane>,
    /// Keypoints given directly in 3-D (world frame), e.g. by a 3-D detector (issue 3).
    pub keypoints_3d: BTreeMap<String, Point3>,
    /// Ground truth, synthetic captures only.
    pub ground_truth: Option<GroundTruth>,
}

impl Capture {
    /// Loads and validates the capture in `dir`. Every file it names, `capture.json`
    /// included, must resolve (after symlinks) inside `dir`.
    pub fn load(dir: &Path) -> Result<Capture, CaptureError> {
        let root = CaptureDir::open(dir)?;
        let json_path = root.shown(CAPTURE_JSON);
        let real_json = root.resolve(CAPTURE_JSON, &json_path, CAPTURE_JSON)?;
        let text = std::fs::read_to_string(&real_json).map_err(|source| CaptureError::Io {
            path: json_path.clone(),
            source,
        })?;
        Self::parse(&root, &json_path, &text)
    }

    /// Validates `text` as the `capture.json` of `dir` (the images it names are read from
    /// `dir`): [`Capture::load`] without reading the JSON from disk.
    pub fn from_json_str(dir: &Path, text: &str) -> Result<Capture, CaptureError> {
        let root = CaptureDir::open(dir)?;
        let json_path = root.shown(CAPTURE_JSON);
        Self::parse(&root, &json_path, text)
    }

    fn parse(root: &CaptureDir, json_path: &Path, text: &str) -> Result<Capture, CaptureError> {
        let json_path = json_path.to_path_buf();
        let raw: CaptureJson = serde_json::from_str(text).map_err(|source| CaptureError::Json {
            path: json_path.clone(),
            source,
        })?;
        let field = |field: &str, why: String| CaptureError::Field {
            path: json_path.clone(),
            field: field.to_string(),
            why,
        };
        if raw.format != FORMAT {
            return Err(field(
                "format",
                format!("is {:?}, expected {FORMAT:?}", raw.format),
            ));
        }
        if raw.object_class.trim().is_empty() {
            return Err(field("object_class", "is empty".into()));
        }
        plausible::depth_scale(raw.depth_scale).map_err(|why| field("depth_scale", why))?;
        let table = raw
            .table
            .as_ref()
            .map(|t| {
                let plane = Plane::new(Vector3::from(t.normal), t.offset).ok_or_else(|| {
                    field(
                        "table",
                        "normal must be non-zero and all values finite".into(),
                    )
                })?;
                plausible::plane_offset(t.offset).map_err(|why| field("table.offset", why))?;
                Ok::<Plane, CaptureError>(plane)
            })
            .transpose()?;
        if raw.frames.is_empty() {
            return Err(field("frames", "holds no frame".into()));
        }
        let frames = raw
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| load_frame(root, &json_path, i, f, raw.depth_scale))
            .collect::<Result<Vec<_>, _>>()?;
        let keypoints_3d = match &raw.keypoints_3d {
            Some(k) => points_from_json(k, "keypoints_3d").map_err(|(f, why)| field(&f, why))?,
            None => BTreeMap::new(),
        };
        let ground_truth = raw
            .ground_truth
            .as_ref()
            .map(|gt| load_ground_truth(root, &json_path, gt))
            .transpose()?;
        Ok(Capture {
            object_class: raw.object_class,
            frames,
            table,
            keypoints_3d,
            ground_truth,
        })
    }

    /// Saves into `dir` (created if needed) with a depth scale fine enough that 16-bit
    /// quantisation stays far below sensor noise: 0.1 mm units when the farthest depth
    /// fits (up to 6.5 m), coarser otherwise.
    pub fn save(&self, dir: &Path) -> Result<(), CaptureError> {
        let max_depth_m = self
            .frames
            .iter()
            .flat_map(|f| f.depth.depth_m.iter())
            .filter(|d| d.is_finite())
            .fold(0.0f64, |m, &d| m.max(d as f64));
        let depth_scale = [0.0001, 0.00025, 0.001, 0.01]
            .into_iter()
            .find(|s| max_depth_m / s < u16::MAX as f64)
            .unwrap_or(max_depth_m / u16::MAX as f64 * 1.001);
        self.save_with_depth_scale(dir, depth_scale)
    }

    /// Saves into `dir` (created if needed) with the given depth scale (metres per unit).
    /// `capture.json` is written last, so an interrupted save never looks complete.
    pub fn save_with_depth_scale(&self, dir: &Path, depth_scale: f64) -> Result<(), CaptureError> {
        let json_path = dir.join(CAPTURE_JSON);
        if !(depth_scale.is_finite() && depth_scale > 0.0) {
            return Err(CaptureError::Field {
                path: json_path,
                field: "depth_scale".into(),
                why: format!("must be positive and finite, got {depth_scale}"),
            });
        }
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| CaptureError::Io { path, source }
        };
        let frames_dir = dir.join("frames");
        std::fs::create_dir_all(&frames_dir).map_err(io(&frames_dir))?;
        let mut frames = Vec::with_capacity(self.frames.len());
        for (i, frame) in self.frames.iter().enumerate() {
            let depth = format!("frames/{i:03}-depth.png");
            png::write_depth(&dir.join(&depth), &frame.depth, depth_scale)?;
            let mask = match &frame.mask {
                Some(m) => {
                    let rel = format!("frames/{i:03}-mask.png");
                    png::write_mask(&dir.join(&rel), m)?;
                    Some(rel)
                }
                None => None,
            };
            let color = match &frame.color {
                Some(c) => {
                    let rel = format!("frames/{i:03}-color.png");
                    png::write_color(&dir.join(&rel), c)?;
                    Some(rel)
                }
                None => None,
            };
            frames.push(FrameJson {
                depth,
                mask,
                color,
                intrinsics: frame.intrinsics,
                world_from_camera: PoseJson::from_isometry(&frame.world_from_camera),
                keypoints_2d: (!frame.keypoints_2d.is_empty()).then(|| frame.keypoints_2d.clone()),
            });
        }
        let ground_truth = match &self.ground_truth {
            Some(gt) => {
                ply::write_mesh(&dir.join("gt.ply"), &gt.mesh, gt.triangle_part.as_deref())?;
                Some(GroundTruthJson {
                    mesh: "gt.ply".into(),
                    keypoints: points_to_json(&gt.keypoints),
                    parts: (!gt.parts.is_empty()).then(|| {
                        gt.parts
                            .iter()
                            .map(|p| PartJson {
                                name: p.name.clone(),
                                density_kg_m3: p.density_kg_m3,
                            })
                            .collect()
                    }),
                })
            }
            None => None,
        };
        let raw = CaptureJson {
            format: FORMAT.into(),
            object_class: self.object_class.clone(),
            depth_scale,
            table: self.table.map(|t| TableJson {
                normal: [t.normal.x, t.normal.y, t.normal.z],
                offset: t.offset_m,
            }),
            frames,
            keypoints_3d: (!self.keypoints_3d.is_empty())
                .then(|| points_to_json(&self.keypoints_3d)),
            ground_truth,
        };
        let text = serde_json::to_string_pretty(&raw).map_err(|source| CaptureError::Json {
            path: json_path.clone(),
            source,
        })?;
        std::fs::write(&json_path, text).map_err(io(&json_path))
    }
}

fn load_frame(
    root: &CaptureDir,
    json_path: &Path,
    i: usize,
    raw: &FrameJson,
    depth_scale: f64,
) -> Result<Frame, CaptureError> {
    let field = |name: &str, why: String| CaptureError::Field {
        path: json_path.to_path_buf(),
        field: format!("frames[{i}].{name}"),
        why,
    };
    let k = raw.intrinsics;
    k.validate()
        .map_err(|e| field("intrinsics", e.to_string()))?;
    plausible::intrinsics(&k).map_err(|(sub, why)| field(&format!("intrinsics.{sub}"), why))?;
    plausible::world_point(&raw.world_from_camera.translation)
        .map_err(|why| field("world_from_camera.translation", why))?;
    let world_from_camera = pose_from_parts(
        raw.world_from_camera.translation,
        raw.world_from_camera.rotation_xyzw,
    )
    .map_err(|e| field("world_from_camera", e.to_string()))?;

    let depth_path = root.resolve(&raw.depth, json_path, &format!("frames[{i}].depth"))?;
    let (width, height, units) = png::read_depth(&depth_path, &format!("frames[{i}].depth"))?;
    let size_error = |what: &str, path: &Path, w: u32, h: u32| CaptureError::Field {
        path: path.to_path_buf(),
        field: format!("frames[{i}].{what}"),
        why: format!(
            "image is {w}×{h} but frames[{i}].intrinsics say {}×{}",
            k.width, k.height
        ),
    };
    if (width, height) != (k.width, k.height) {
        return Err(size_error("depth", &depth_path, width, height));
    }
    let depth = DepthImage::from_u16(width, height, &units, depth_scale)
        .map_err(|e| field("depth", e.to_string()))?;

    let mask = match &raw.mask {
        Some(rel) => {
            let path = root.resolve(rel, json_path, &format!("frames[{i}].mask"))?;
            let (w, h, object) = png::read_mask(&path, &format!("frames[{i}].mask"))?;
            if (w, h) != (k.width, k.height) {
                return Err(size_error("mask", &path, w, h));
            }
            Some(Mask::new(w, h, object).map_err(|e| CaptureError::Field {
                path: path.clone(),
                field: format!("frames[{i}].mask"),
                why: e.to_string(),
            })?)
        }
        None => None,
    };
    let color = match &raw.color {
        Some(rel) => {
            let path = root.resolve(rel, json_path, &format!("frames[{i}].color"))?;
            let image = png::read_color(&path, &format!("frames[{i}].color"))?;
            if (image.width, image.height) != (k.width, k.height) {
                return Err(size_error("color", &path, image.width, image.height));
            }
            Some(image)
        }
        None => None,
    };
    let keypoints_2d = raw.keypoints_2d.clone().unwrap_or_default();
    for (j, kp) in keypoints_2d.iter().enumerate() {
        if kp.name.trim().is_empty() {
            return Err(field(&format!("keypoints_2d[{j}].name"), "is empty".into()));
        }
        plausible::keypoint_2d(kp, &k)
            .map_err(|(sub, why)| field(&format!("keypoints_2d[{j}].{sub}"), why))?;
    }
    let frame = Frame {
        intrinsics: k,
        depth,
        mask,
        color,
        world_from_camera,
        keypoints_2d,
    };
    frame
        .validate()
        .map_err(|e| field("keypoints_2d", e.to_string()))?;
    Ok(frame)
}

fn load_ground_truth(
    root: &CaptureDir,
    json_path: &Path,
    raw: &GroundTruthJson,
) -> Result<GroundTruth, CaptureError> {
    let field = |name: &str, why: String| CaptureError::Field {
        path: json_path.to_path_buf(),
        field: name.to_string(),
        why,
    };
    let mesh_path = root.resolve(&raw.mesh, json_path, "ground_truth.mesh")?;
    let (mesh, triangle_part) = ply::read_mesh(&mesh_path)?;
    let keypoints = points_from_json(&raw.keypoints, "ground_truth.keypoints")
        .map_err(|(f, why)| field(&f, why))?;
    let mut parts = Vec::new();
    for (j, p) in raw.parts.iter().flatten().enumerate() {
        if p.name.trim().is_empty() {
            return Err(field(
                &format!("ground_truth.parts[{j}].name"),
                "is empty".into(),
            ));
        }
        plausible::density(p.density_kg_m3)
            .map_err(|why| field(&format!("ground_truth.parts[{j}].density_kg_m3"), why))?;
        parts.push(Part {
            name: p.name.clone(),
            density_kg_m3: p.density_kg_m3,
        });
    }
    if let (Some(labels), false) = (&triangle_part, parts.is_empty()) {
        if let Some(label) = labels.iter().find(|l| !parts.iter().any(|p| &p.name == *l)) {
            return Err(field(
                "ground_truth.parts",
                format!("gives no density for the mesh's part {label:?}"),
            ));
        }
    }
    Ok(GroundTruth {
        mesh,
        triangle_part,
        keypoints,
        parts,
    })
}

fn points_from_json(
    raw: &BTreeMap<String, [f64; 3]>,
    what: &str,
) -> Result<BTreeMap<String, Point3>, (String, String)> {
    raw.iter()
        .map(|(name, p)| {
            if name.trim().is_empty() {
                return Err((what.to_string(), "has an empty keypoint name".into()));
            }
            if !p.iter().all(|c| c.is_finite()) {
                return Err((format!("{what}.{name}"), "is not finite".into()));
            }
            plausible::world_point(p).map_err(|why| (format!("{what}.{name}"), why))?;
            Ok((name.clone(), Point3::from(*p)))
        })
        .collect()
}

fn points_to_json(points: &BTreeMap<String, Point3>) -> BTreeMap<String, [f64; 3]> {
    points
        .iter()
        .map(|(name, p)| (name.clone(), [p.x, p.y, p.z]))
        .collect()
}
