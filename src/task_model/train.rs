//! Fitting a task model from exemplars (sec. III-C).
//!
//! Every exemplar grasp point is assigned to its nearest link (`keypoints::nearest_link`) and
//! encoded relative to both
//! keypoints of that link (eq. 6, see `encoding`). Per (link, keypoint) one mixture is
//! fitted: scikit-learn-style variational Dirichlet-process by default (the paper's choice,
//! it prunes the components the data does not need), EM with a fixed component count on
//! request. The reference density of each mixture is a low quantile of its density over its
//! own training points (see `model` for why).
//!
//! Departures: links that receive fewer than [`MIN_POINTS_PER_LINK`] grasp points, or less
//! than [`MIN_SHARE_PER_LINK`] of them, are left untrained (a few stray points next to a link,
//! e.g. head points of a hammer that happen to lie nearer the handle's link, are an accident of
//! the expert's marking,
//! not a demonstrated region, and cannot support a full-covariance mixture); at most
//! [`MAX_POINTS_PER_LINK`] points per link are kept, by a deterministic stride, which bounds
//! retraining time in the service without losing the region's shape.
//! Reproducibility: exemplars are processed in id order, so the same set of exemplars gives a
//! byte-identical model whatever order they were uploaded in.

use super::encoding::Encoding;
use super::exemplar::Exemplar;
use super::gmm::{fit_dp, fit_em, DpConfig, EmConfig, Gmm};
use super::model::{
    frame_at, FitSummary, KeypointDensity, LinkModel, TaskModel, TASK_MODEL_FORMAT,
};
use super::TaskModelError;
use crate::keypoints::{link_frame, nearest_link, ClassDef, KeypointFrame};

/// A link needs this many exemplar grasp points to get a model...
pub const MIN_POINTS_PER_LINK: usize = 12;
/// ...and at least this share of all the grasp points.
pub const MIN_SHARE_PER_LINK: f64 = 0.1;
/// At most this many grasp points per link are used for fitting.
pub const MAX_POINTS_PER_LINK: usize = 600;

/// Which mixture fit to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitMethod {
    /// Variational Dirichlet-process mixture (`fit_dp`), unused components pruned.
    DirichletProcess,
    /// Expectation maximisation (`fit_em`) with exactly `max_components` components.
    Em,
}

/// Settings of [`train_with`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    /// Mixture fit.
    pub method: FitMethod,
    /// Components the DP fit starts with, or EM's component count.
    pub max_components: usize,
    /// Added to covariance diagonals. In feature units (unit-vector components and ρ):
    /// 2e-3 is a standard deviation floor of ~0.045, i.e. ~2.5° of direction and 4.5 % of
    /// the link length, so an unseen instance's slightly different proportions still fall
    /// inside the demonstrated region instead of in an over-sharp mixture's tail.
    pub reg_covar: f64,
    /// Quantile of the training densities that maps to a score of 1.
    pub reference_quantile: f64,
    /// Iteration cap of the fit.
    pub max_iter: usize,
    /// Convergence tolerance on the fit's objective (DP: change of the lower bound in total
    /// nats; EM: change of the mean log-likelihood per point).
    pub tol: f64,
    /// Seed of the fit.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            method: FitMethod::DirichletProcess,
            max_components: 8,
            reg_covar: 2e-3,
            reference_quantile: 0.2,
            max_iter: 500,
            tol: 1e-3,
            seed: 7,
        }
    }
}

/// Trains with the default settings and the given seed. `previous_version` is the version
/// of the model this one replaces (0 if none); the result has `previous_version + 1`.
pub fn train(
    class: &ClassDef,
    task: &str,
    exemplars: &[Exemplar],
    previous_version: u64,
    seed: u64,
) -> Result<TaskModel, TaskModelError> {
    let config = TrainConfig {
        seed,
        ..TrainConfig::default()
    };
    train_with(class, task, exemplars, previous_version, &config)
}

/// The encoded training points of one (link, keypoint).
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedSet {
    /// Index of the link in the class definition.
    pub link: usize,
    /// The keypoint the features are relative to.
    pub keypoint: String,
    /// Features per grasp point (see `encoding::Encoding`).
    pub features: Vec<Vec<f64>>,
}

/// Validates the exemplars, assigns their grasp points to links and encodes them: one
/// [`EncodedSet`] per keypoint of every link that received enough points
/// ([`MIN_POINTS_PER_LINK`], [`MIN_SHARE_PER_LINK`]), in link order.
pub fn encode_exemplars(
    class: &ClassDef,
    task: &str,
    exemplars: &[Exemplar],
) -> Result<Vec<EncodedSet>, TaskModelError> {
    let mut ordered: Vec<&Exemplar> = exemplars.iter().collect();
    ordered.sort_by_key(|e| stored_id(e));
    let mut per_link: Vec<[Vec<Vec<f64>>; 2]> = vec![[Vec::new(), Vec::new()]; class.links.len()];
    for exemplar in ordered {
        exemplar.validate(class)?;
        if exemplar.task != task {
            return Err(TaskModelError::Mismatch {
                what: "exemplar task".into(),
                expected: task.to_string(),
                got: exemplar.task.clone(),
            });
        }
        let kp = &exemplar.keypoints;
        let frames: Vec<KeypointFrame> = class
            .links
            .iter()
            .map(|link| link_frame(class, link, kp, exemplar.surface_points.as_deref()))
            .collect::<Result<_, _>>()?;
        for p in &exemplar.grasp_points {
            let Some((nearest, _)) = nearest_link(class, kp, p) else {
                continue;
            };
            let link = &class.links[nearest];
            let frame = &frames[nearest];
            for (slot, name) in [&link.from, &link.to].into_iter().enumerate() {
                let origin = kp[name];
                let features = Encoding::for_link(link).features(
                    p,
                    &frame_at(&frame.world_from_keypoint, &origin),
                    frame.link_length_m,
                );
                per_link[nearest][slot].push(features);
            }
        }
    }
    let total: usize = per_link.iter().map(|[from_set, _]| from_set.len()).sum();
    let needed = MIN_POINTS_PER_LINK.max((MIN_SHARE_PER_LINK * total as f64).ceil() as usize);
    let mut sets = Vec::new();
    for (i, [from_set, to_set]) in per_link.into_iter().enumerate() {
        if from_set.len() < needed {
            continue;
        }
        let link = &class.links[i];
        for (keypoint, features) in [(&link.from, from_set), (&link.to, to_set)] {
            sets.push(EncodedSet {
                link: i,
                keypoint: keypoint.clone(),
                features: stride_subsample(features, MAX_POINTS_PER_LINK),
            });
        }
    }
    if sets.is_empty() {
        return Err(TaskModelError::NoTrainingData {
            class: class.name.clone(),
            task: task.to_string(),
            why: format!(
                "no link received at least {MIN_POINTS_PER_LINK} grasp points from {} exemplar(s)",
                exemplars.len()
            ),
        });
    }
    Ok(sets)
}

/// Fits a model with explicit settings.
pub fn train_with(
    class: &ClassDef,
    task: &str,
    exemplars: &[Exemplar],
    previous_version: u64,
    config: &TrainConfig,
) -> Result<TaskModel, TaskModelError> {
    if exemplars.is_empty() {
        return Err(TaskModelError::NoTrainingData {
            class: class.name.clone(),
            task: task.to_string(),
            why: "no exemplars".into(),
        });
    }
    let sets = encode_exemplars(class, task, exemplars)?;
    let mut links: Vec<LinkModel> = class
        .links
        .iter()
        .map(|l| LinkModel {
            from: l.from.clone(),
            to: l.to.clone(),
            training_points: 0,
            encoding: Encoding::for_link(l),
            densities: Vec::new(),
        })
        .collect();
    for set in &sets {
        let link = &class.links[set.link];
        let gmm = fit(&set.features, config).map_err(|source| TaskModelError::Fit {
            link: format!("{}->{}", link.from, link.to),
            keypoint: set.keypoint.clone(),
            source,
        })?;
        let log_reference_density = reference_log_density(&gmm, &set.features, config);
        let entry = &mut links[set.link];
        entry.training_points = set.features.len();
        entry.densities.push(KeypointDensity {
            keypoint: set.keypoint.clone(),
            gmm,
            log_reference_density,
        });
    }
    let mut exemplar_ids: Vec<String> = exemplars.iter().map(stored_id).collect();
    exemplar_ids.sort();
    exemplar_ids.dedup();
    let mut keypoints: Vec<String> = class
        .links
        .iter()
        .flat_map(|l| [l.from.clone(), l.to.clone()])
        .chain(class.keypoints.iter().cloned())
        .collect();
    keypoints.sort();
    keypoints.dedup();
    Ok(TaskModel {
        format: TASK_MODEL_FORMAT.to_string(),
        class: class.name.clone(),
        task: task.to_string(),
        version: previous_version + 1,
        exemplar_ids,
        keypoints,
        fit: FitSummary {
            method: match config.method {
                FitMethod::DirichletProcess => "dirichlet_process".into(),
                FitMethod::Em => "em".into(),
            },
            max_components: config.max_components,
            reg_covar: config.reg_covar,
            reference_quantile: config.reference_quantile,
            seed: config.seed,
        },
        links,
    })
}

fn fit(data: &[Vec<f64>], config: &TrainConfig) -> Result<Gmm, super::gmm::GmmError> {
    // Never ask for more components than a handful of points per component can support.
    let components = config.max_components.min((data.len() / 5).max(1));
    match config.method {
        FitMethod::DirichletProcess => fit_dp(
            data,
            &DpConfig {
                max_components: components,
                weight_concentration_prior: None,
                mean_precision_prior: None,
                degrees_of_freedom_prior: None,
                max_iter: config.max_iter,
                tol: config.tol,
                reg_covar: config.reg_covar,
                prune_weight: 1e-3,
                seed: config.seed,
            },
        ),
        FitMethod::Em => fit_em(
            data,
            &EmConfig {
                components,
                max_iter: config.max_iter,
                tol: config.tol,
                reg_covar: config.reg_covar,
                n_init: 1,
                seed: config.seed,
            },
        ),
    }
}

/// The `reference_quantile` quantile of the mixture's log density over its training points.
fn reference_log_density(gmm: &Gmm, data: &[Vec<f64>], config: &TrainConfig) -> f64 {
    let mut logs: Vec<f64> = data
        .iter()
        .map(|x| gmm.log_pdf(x))
        .filter(|v| v.is_finite())
        .collect();
    if logs.is_empty() {
        return f64::INFINITY;
    }
    logs.sort_by(f64::total_cmp);
    let q = config.reference_quantile.clamp(0.0, 1.0);
    let index = ((logs.len() - 1) as f64 * q).round() as usize;
    logs[index]
}

/// The id an exemplar is stored under: its own, or its content hash if it has none. (The
/// stored id is kept rather than rehashed, because JSON text need not round-trip the last bit
/// of every coordinate.)
fn stored_id(exemplar: &Exemplar) -> String {
    if exemplar.id.is_empty() {
        exemplar.content_id()
    } else {
        exemplar.id.clone()
    }
}

/// Every k-th element so that at most `max` remain, keeping the first.
fn stride_subsample<T>(items: Vec<T>, max: usize) -> Vec<T> {
    if items.len() <= max || max == 0 {
        return items;
    }
    let stride = items.len().div_ceil(max);
    items.into_iter().step_by(stride).collect()
}
