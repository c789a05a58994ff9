//! The shipped default exemplars and models, generated from sim's training instance.
//!
//! The paper trains each class from one exemplar whose good grasp points an expert marked
//! on a real object (the blue points of Fig. 3 and 4). Here the "expert" is
//! `sim::task_region`: for the training instance (instance 0; instances 1–3 are kept for
//! evaluation and never seen here) the grasp points are uniform samples of the surface of
//! the task's grasp parts that are at least [`ExpertConfig::clearance_m`] from every
//! keep-clear part and above the table contact band (an expert does not mark the face the
//! object stands on: no finger reaches it). The keypoints are the instance's ground truth.

use super::ToolError;
use crate::geometry::Point3;
use crate::sim::{make_instance, task_region, SimObject, CLASSES, TRAINING_INSTANCE};
use crate::store::ModelStore;
use crate::task_model::exemplar::Exemplar;
use crate::task_model::registry::{exemplar_dir, model_path};
use crate::task_model::train::{train_with, TrainConfig};
use crate::task_model::{TaskModel, TaskModelError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// How the expert's marking is simulated.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpertConfig {
    /// Uniform surface samples drawn from the object.
    pub surface_samples: usize,
    /// At most this many grasp points are kept (deterministic stride).
    pub max_grasp_points: usize,
    /// At most this many object surface points are stored with the exemplar.
    pub max_surface_points: usize,
    /// Grasp points closer than this to a keep-clear part are dropped, metres.
    pub clearance_m: f64,
    /// Grasp points lower than this above the object's lowest point are dropped, metres.
    pub table_band_m: f64,
    /// Seed of the surface sampling.
    pub seed: u64,
}

impl Default for ExpertConfig {
    fn default() -> Self {
        ExpertConfig {
            surface_samples: 6000,
            max_grasp_points: 400,
            max_surface_points: 800,
            clearance_m: 0.012,
            table_band_m: 0.004,
            seed: 11,
        }
    }
}

/// The exemplar an expert would give for `task` on `object` (any frame: the keypoints and
/// points are taken in the object's current frame).
pub fn expert_exemplar(
    object: &SimObject,
    task: &str,
    config: &ExpertConfig,
) -> Result<Exemplar, TaskModelError> {
    let region = task_region(&object.class, task).ok_or_else(|| TaskModelError::UnknownTask {
        class: object.class.clone(),
        task: task.to_string(),
        supported: "see sim::task_region".into(),
    })?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let samples = object.mesh.sample_uniform(config.surface_samples, &mut rng);
    let lowest_m = object
        .mesh
        .vertices
        .iter()
        .map(|v| v.z)
        .fold(f64::INFINITY, f64::min);
    let in_parts = |parts: &[String], triangle: usize| {
        let name = object.part_name(triangle);
        parts.iter().any(|p| p == name)
    };
    let keep_clear: Vec<Point3> = samples
        .iter()
        .filter(|(_, t)| in_parts(&region.keep_clear_parts, *t))
        .map(|(p, _)| *p)
        .collect();
    let clearance2 = config.clearance_m * config.clearance_m;
    let grasp: Vec<Point3> = samples
        .iter()
        .filter(|(p, t)| in_parts(&region.grasp_parts, *t) && p.z >= lowest_m + config.table_band_m)
        .map(|(p, _)| *p)
        .filter(|p| {
            keep_clear
                .iter()
                .all(|q| (p - q).norm_squared() >= clearance2)
        })
        .collect();
    if grasp.is_empty() {
        return Err(TaskModelError::NoTrainingData {
            class: object.class.clone(),
            task: task.to_string(),
            why: format!(
                "no surface sample of the grasp parts {:?} is {} mm clear of {:?}",
                region.grasp_parts,
                config.clearance_m * 1e3,
                region.keep_clear_parts
            ),
        });
    }
    let surface: Vec<Point3> = samples.iter().map(|(p, _)| *p).collect();
    Ok(Exemplar {
        id: String::new(),
        class: object.class.clone(),
        task: task.to_string(),
        keypoints: object.keypoints.clone(),
        grasp_points: stride(grasp, config.max_grasp_points),
        surface_points: Some(stride(surface, config.max_surface_points)),
    }
    .with_id())
}

/// Regenerates `exemplars/` and `task_models/` of every class and owned task in the store
/// from sim's training instance: old exemplars of those (class, task) pairs are removed, one
/// expert exemplar is written per pair and its model trained (version 1). Borrowed tasks
/// get no files of their own. Returns the models written.
pub fn make_defaults(
    store: &ModelStore,
    expert: &ExpertConfig,
    train: &TrainConfig,
) -> Result<Vec<TaskModel>, ToolError> {
    let classes = store.classes()?;
    let mut written = Vec::new();
    for class_name in CLASSES {
        let class = classes
            .get(class_name)
            .ok_or_else(|| TaskModelError::UnknownClass(class_name.to_string()))?;
        let object = make_instance(class_name, TRAINING_INSTANCE)?;
        for task in &class.tasks {
            if class.borrow.contains_key(task) {
                continue;
            }
            let exemplar = expert_exemplar(&object, task, expert)?;
            let dir = exemplar_dir(class_name, task);
            if store.root().join(&dir).is_dir() {
                for old in store.list(&dir)? {
                    if let Some(name) = old.file_name() {
                        store.remove(&dir.join(name))?;
                    }
                }
            }
            let rel = dir.join(format!("{}.json", exemplar.id));
            store.write_json(&rel, &exemplar)?;
            // Train on the exemplar as stored, so `keygrasp train` refits the same bytes.
            let stored: Exemplar = store.read_json(&rel)?;
            let model = train_with(class, task, std::slice::from_ref(&stored), 0, train)?;
            store.write_json(&model_path(class_name, task), &model)?;
            written.push(model);
        }
    }
    Ok(written)
}

fn stride<T>(items: Vec<T>, max: usize) -> Vec<T> {
    if items.len() <= max || max == 0 {
        return items;
    }
    let step = items.len().div_ceil(max);
    items.into_iter().step_by(step).collect()
}

/// Mean scores over a task's expert region and its keep-clear region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionContrast {
    /// Mean `T_i` over points of the grasp parts clear of the keep-clear parts.
    pub grasp_mean: f64,
    /// Mean `T_i` over points of the keep-clear parts.
    pub keep_clear_mean: f64,
    /// Points in the grasp region.
    pub grasp_points: usize,
    /// Points in the keep-clear region.
    pub keep_clear_points: usize,
}

impl RegionContrast {
    /// `grasp_mean / keep_clear_mean` (infinite when the keep-clear region scores 0).
    pub fn ratio(&self) -> f64 {
        if self.keep_clear_mean > 0.0 {
            self.grasp_mean / self.keep_clear_mean
        } else if self.grasp_mean > 0.0 {
            f64::INFINITY
        } else {
            0.0
        }
    }
}

/// Splits labelled points into the task's expert region (grasp parts, at least
/// `clearance_m` from every keep-clear point) and its keep-clear region, and averages the
/// scores over each. `parts[i]` is the part name of `points[i]`.
pub fn region_contrast(
    class: &str,
    task: &str,
    points: &[Point3],
    parts: &[&str],
    scores: &[f64],
    clearance_m: f64,
) -> Result<RegionContrast, TaskModelError> {
    let region = task_region(class, task).ok_or_else(|| TaskModelError::UnknownTask {
        class: class.to_string(),
        task: task.to_string(),
        supported: "see sim::task_region".into(),
    })?;
    let is_in = |list: &[String], part: &str| list.iter().any(|p| p == part);
    let keep_clear: Vec<usize> = (0..points.len())
        .filter(|&i| is_in(&region.keep_clear_parts, parts[i]))
        .collect();
    let clearance2 = clearance_m * clearance_m;
    let grasp: Vec<usize> = (0..points.len())
        .filter(|&i| is_in(&region.grasp_parts, parts[i]))
        .filter(|&i| {
            keep_clear
                .iter()
                .all(|&k| (points[i] - points[k]).norm_squared() >= clearance2)
        })
        .collect();
    let mean = |idx: &[usize]| {
        if idx.is_empty() {
            0.0
        } else {
            idx.iter().map(|&i| scores[i]).sum::<f64>() / idx.len() as f64
        }
    };
    Ok(RegionContrast {
        grasp_mean: mean(&grasp),
        keep_clear_mean: mean(&keep_clear),
        grasp_points: grasp.len(),
        keep_clear_points: keep_clear.len(),
    })
}
