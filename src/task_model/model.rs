//! A fitted task model and how it scores a surface (sec. III-C, eq. 5).
//!
//! For each surface point: its nearest link (Euclidean distance to the link's segment, ties
//! to the link listed first: `keypoints::nearest_link`), and
//! the product over that link's keypoints of the *normalised* mixture density of the point's
//! encoding relative to the keypoint. Departures from the paper, and why:
//!
//! - **Normalisation.** A mixture density is not a probability (it can exceed 1 and has
//!   units). Each keypoint's density is divided by a reference density and clamped to 1:
//!   `t_k = min(1, p_k(x) / p_ref,k)`, where `p_ref,k` is the [`TrainConfig::reference_quantile`]
//!   quantile (default 0.2) of `p_k` over the model's own training points for that link. So
//!   at least 80 % of the exemplar's grasp points score exactly 1 per keypoint, the rest of
//!   the demonstrated region close to 1, and regions the exemplar never touched fall off with
//!   the Gaussian tails to ~0. `T_i` is the product over the link's keypoints.
//! - **Links without exemplar points** score 0: the expert demonstrated no grasp near them,
//!   which is exactly the information "keep this part clear".
//! - **Frames per keypoint.** Both keypoints of a link use the link's frame orientation
//!   (`keypoints::link_frame`), each with its origin moved to that keypoint.
//!
//! [`TrainConfig::reference_quantile`]: super::TrainConfig::reference_quantile

use super::encoding::Encoding;
use super::gmm::Gmm;
use super::TaskModelError;
use crate::geometry::{Isometry3, Point3};
use crate::keypoints::{link_frame, nearest_link, ClassDef, Keypoints3d, Link};
use nalgebra::Translation3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Format tag written into every model file.
pub const TASK_MODEL_FORMAT: &str = "keygrasp-task-model/1";

/// One keypoint's mixture on one link.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct KeypointDensity {
    /// The keypoint the encoding is relative to.
    pub keypoint: String,
    /// The mixture over the link's features (see `encoding::Encoding`).
    pub gmm: Gmm,
    /// `ln p_ref`: the log density that maps to a score of 1.
    pub log_reference_density: f64,
}

/// What the model knows about one skeleton link.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LinkModel {
    /// Reference keypoint (origin of the link frame).
    pub from: String,
    /// Keypoint the x axis points at.
    pub to: String,
    /// Exemplar grasp points whose nearest link this is (after subsampling).
    pub training_points: usize,
    /// Features the densities are over (axial when the link has no third keypoint).
    #[serde(default)]
    pub encoding: Encoding,
    /// One density per keypoint of the link; empty when no exemplar point was nearest this
    /// link, in which case every surface point nearest it scores 0.
    pub densities: Vec<KeypointDensity>,
}

/// How a model was fitted (kept in the file so a model says where it came from).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    /// `"dirichlet_process"` or `"em"`.
    pub method: String,
    /// Upper bound on mixture components per keypoint.
    pub max_components: usize,
    /// Diagonal covariance regularisation.
    pub reg_covar: f64,
    /// Quantile of the training densities that maps to a score of 1.
    pub reference_quantile: f64,
    /// Seed of the fit.
    pub seed: u64,
}

/// A trained (class, task) model: serde JSON in `models/task_models/<class>/<task>.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TaskModel {
    /// Always [`TASK_MODEL_FORMAT`].
    pub format: String,
    /// Object class.
    pub class: String,
    /// Task.
    pub task: String,
    /// Increases by one every time the model is refitted with different content.
    pub version: u64,
    /// Ids of the exemplars it was fitted from, sorted.
    pub exemplar_ids: Vec<String>,
    /// Keypoints scoring needs (every keypoint the class's links use).
    pub keypoints: Vec<String>,
    /// How it was fitted.
    pub fit: FitSummary,
    /// One entry per link of the class, in the class definition's order.
    pub links: Vec<LinkModel>,
}

impl TaskModel {
    /// `"<class>/<task>"`, the id the service reports with the version.
    pub fn id(&self) -> String {
        format!("{}/{}", self.class, self.task)
    }

    /// The keypoints [`TaskModel::score`] needs.
    pub fn required_keypoints(&self) -> Vec<String> {
        self.keypoints.clone()
    }

    /// The names in `required_keypoints` that `keypoints` lacks.
    pub fn missing_keypoints(&self, keypoints: &Keypoints3d) -> Vec<String> {
        self.keypoints
            .iter()
            .filter(|k| !keypoints.contains_key(*k))
            .cloned()
            .collect()
    }

    /// `T_i ∈ [0, 1]` for every surface point (world frame), given the object's keypoints
    /// (world frame). `class` must be the class this model was trained for; the surface
    /// points also serve as the object's points for eigenvector link frames.
    pub fn score(
        &self,
        class: &ClassDef,
        surface_points: &[Point3],
        keypoints: &Keypoints3d,
    ) -> Result<Vec<f64>, TaskModelError> {
        if class.name != self.class {
            return Err(TaskModelError::Mismatch {
                what: "class of the task model".into(),
                expected: self.class.clone(),
                got: class.name.clone(),
            });
        }
        if surface_points.is_empty() {
            return Err(TaskModelError::EmptySurface);
        }
        let missing = self.missing_keypoints(keypoints);
        if !missing.is_empty() {
            return Err(TaskModelError::MissingKeypoints {
                class: self.class.clone(),
                task: self.task.clone(),
                missing,
            });
        }
        for (name, p) in keypoints {
            if !p.coords.iter().all(|c| c.is_finite()) {
                return Err(TaskModelError::NotFinite(format!("keypoint {name:?}")));
            }
        }
        let links = self.matched_links(class)?;
        let prepared = links
            .iter()
            .map(|(link, model)| PreparedLink::new(class, link, model, keypoints, surface_points))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(surface_points
            .par_iter()
            .map(|p| nearest_link(class, keypoints, p).map_or(0.0, |(i, _)| prepared[i].score(p)))
            .collect())
    }

    /// Pairs each link of `class` with this model's entry for it, failing if they differ.
    fn matched_links<'a>(
        &'a self,
        class: &'a ClassDef,
    ) -> Result<Vec<(&'a Link, &'a LinkModel)>, TaskModelError> {
        let describe = |links: &mut dyn Iterator<Item = (&String, &String)>| {
            links
                .map(|(a, b)| format!("{a}->{b}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let same = class.links.len() == self.links.len()
            && class
                .links
                .iter()
                .zip(&self.links)
                .all(|(l, m)| l.from == m.from && l.to == m.to);
        if !same {
            return Err(TaskModelError::Mismatch {
                what: format!("links of class {:?} and its task model", class.name),
                expected: describe(&mut self.links.iter().map(|m| (&m.from, &m.to))),
                got: describe(&mut class.links.iter().map(|l| (&l.from, &l.to))),
            });
        }
        Ok(class.links.iter().zip(&self.links).collect())
    }
}

/// A link's keypoint frames, computed once per `score` call.
struct PreparedLink<'a> {
    link_length_m: f64,
    encoding: Encoding,
    frames: Vec<(Isometry3, &'a KeypointDensity)>,
}

impl<'a> PreparedLink<'a> {
    fn new(
        class: &ClassDef,
        link: &Link,
        model: &'a LinkModel,
        keypoints: &Keypoints3d,
        surface_points: &[Point3],
    ) -> Result<Self, TaskModelError> {
        let frame = link_frame(class, link, keypoints, Some(surface_points))?;
        let frames = model
            .densities
            .iter()
            .map(|d| {
                let origin = keypoint_or_missing(keypoints, &d.keypoint, class, "")?;
                Ok((frame_at(&frame.world_from_keypoint, &origin), d))
            })
            .collect::<Result<Vec<_>, TaskModelError>>()?;
        Ok(PreparedLink {
            encoding: model.encoding,
            link_length_m: frame.link_length_m,
            frames,
        })
    }

    fn score(&self, p: &Point3) -> f64 {
        if self.frames.is_empty() {
            return 0.0;
        }
        self.frames
            .iter()
            .map(|(world_from_keypoint, density)| {
                let features = self
                    .encoding
                    .features(p, world_from_keypoint, self.link_length_m);
                normalised_density(density, &features)
            })
            .product()
    }
}

/// `min(1, p(x) / p_ref)`, computed in log space so tiny densities do not underflow to NaN.
pub(crate) fn normalised_density(density: &KeypointDensity, features: &[f64]) -> f64 {
    let log_ratio = density.gmm.log_pdf(features) - density.log_reference_density;
    if log_ratio.is_nan() {
        0.0
    } else {
        log_ratio.min(0.0).exp()
    }
}

/// The link frame's orientation with its origin moved to `origin`.
pub(crate) fn frame_at(world_from_link: &Isometry3, origin: &Point3) -> Isometry3 {
    Isometry3::from_parts(Translation3::from(origin.coords), world_from_link.rotation)
}

fn keypoint_or_missing(
    keypoints: &Keypoints3d,
    name: &str,
    class: &ClassDef,
    task: &str,
) -> Result<Point3, TaskModelError> {
    keypoints
        .get(name)
        .copied()
        .ok_or_else(|| TaskModelError::MissingKeypoints {
            class: class.name.clone(),
            task: task.to_string(),
            missing: vec![name.to_string()],
        })
}
