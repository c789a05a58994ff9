//! 3-D keypoints from 2-D detections in calibrated views (sec. III-A: "we triangulate the 3D
//! positions of keypoints from multiple views"; issue 3, "Keypoints in 3-D").
//!
//! Per keypoint:
//! 1. one observation per frame (the most confident detection of that name; detections with
//!    a confidence below `min_confidence` or above 1, and frames with unusable intrinsics or
//!    pose, are ignored: a weight near 0 carries no information, and the others are invalid);
//! 2. **consensus**: every pair of views with enough parallax is triangulated (DLT, then LM on
//!    the pair); the hypothesis in front of its cameras whose reprojection errors are within
//!    `consensus_threshold_px` for the largest total confidence wins (ties: smaller truncated
//!    squared error). One wild detection cannot drag the first estimate, which a plain
//!    least-squares start would let it do;
//! 3. **refinement and rejection**: weighted DLT + Levenberg–Marquardt on the consensus set,
//!    then every observation is re-tested against `max(outlier_floor_px, k·1.4826·median)` of
//!    the inliers' errors (a MAD-style scale, capped by the consensus threshold) and in front
//!    of its camera (cheirality); repeat until the set is stable;
//! 4. the result needs ≥ 2 inlier views with at least `min_ray_angle_rad` of parallax,
//!    otherwise the keypoint is **missing** (with the reason), never guessed.
//!
//! Keypoints given in 3-D (a capture's `keypoints_3d`) are used as they are, ignoring any 2-D
//! detections of them; a non-finite given keypoint is ignored and triangulated instead.

use super::multiview::{dlt, max_ray_angle_rad, refine, Observation};
use super::view::KeypointSource;
use super::Keypoints3d;
use std::collections::BTreeMap;

/// Views considered when forming pair hypotheses (the most confident first); consensus is
/// still counted over every view. Bounds the work at O(n) per pair for long sessions.
const MAX_HYPOTHESIS_VIEWS: usize = 24;
/// Refinement/rejection rounds before the inlier set is taken as final.
const MAX_REJECTION_ROUNDS: usize = 6;

/// Parameters of [`triangulate`].
#[derive(Debug, Clone, PartialEq)]
pub struct TriangulationConfig {
    /// Detections with lower confidence are ignored.
    pub min_confidence: f64,
    /// Least angle between two views' rays for them to fix depth, radians.
    pub min_ray_angle_rad: f64,
    /// Reprojection error within which a view supports a pair hypothesis, pixels.
    pub consensus_threshold_px: f64,
    /// The rejection threshold never goes below this, pixels (detectors are not sub-pixel
    /// exact, so a tight fit must not reject honest observations).
    pub outlier_floor_px: f64,
    /// Multiple of the robust error scale (1.4826 · median) above which an observation is
    /// an outlier.
    pub outlier_scale_k: f64,
    /// Levenberg–Marquardt iterations per solve.
    pub max_iterations: usize,
}

impl Default for TriangulationConfig {
    fn default() -> Self {
        TriangulationConfig {
            min_confidence: 0.05,
            min_ray_angle_rad: 2.0f64.to_radians(),
            consensus_threshold_px: 12.0,
            outlier_floor_px: 3.0,
            outlier_scale_k: 3.0,
            max_iterations: 30,
        }
    }
}

/// The triangulated skeleton and what happened to each keypoint.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Triangulation {
    /// Keypoints placed in 3-D (triangulated or given), world frame.
    pub keypoints: Keypoints3d,
    /// Requested keypoints that could not be placed (sorted).
    pub missing: Vec<String>,
    /// Observations rejected as outliers or behind their camera: (keypoint, frame index).
    pub rejected: Vec<(String, usize)>,
    /// RMS reprojection error over the inlier views of each triangulated keypoint, pixels.
    pub rms_reprojection_px: BTreeMap<String, f64>,
    /// Why each missing keypoint is missing.
    pub missing_reason: BTreeMap<String, String>,
    /// Inlier views of each triangulated keypoint (frame indices, ascending).
    pub inlier_frames: BTreeMap<String, Vec<usize>>,
}

/// Places each keypoint of `names` in 3-D: taken from `given_3d` if it is there, else
/// triangulated from the frames' 2-D detections as described in the module header.
/// Never fails: what cannot be placed is listed in `missing` with a reason.
pub fn triangulate<V: KeypointSource>(
    frames: &[V],
    names: &[String],
    given_3d: &Keypoints3d,
    config: &TriangulationConfig,
) -> Triangulation {
    let mut result = Triangulation::default();
    for name in names {
        if result.keypoints.contains_key(name) || result.missing.contains(name) {
            continue;
        }
        let mut note = String::new();
        if let Some(p) = given_3d.get(name) {
            if p.coords.iter().all(|c| c.is_finite()) {
                result.keypoints.insert(name.clone(), *p);
                continue;
            }
            note = "the given 3-D position is not finite; ".into();
        }
        let observations = collect(frames, name, config);
        match solve(&observations, config) {
            Ok(solved) => {
                result.keypoints.insert(name.clone(), solved.point);
                result
                    .rms_reprojection_px
                    .insert(name.clone(), solved.rms_px);
                result.inlier_frames.insert(name.clone(), solved.inliers);
                result
                    .rejected
                    .extend(solved.rejected.into_iter().map(|f| (name.clone(), f)));
            }
            Err(why) => {
                result.missing.push(name.clone());
                result.missing_reason.insert(name.clone(), note + &why);
            }
        }
    }
    result.missing.sort();
    result
}

/// The most confident usable detection of `name` in each frame.
fn collect<V: KeypointSource>(
    frames: &[V],
    name: &str,
    config: &TriangulationConfig,
) -> Vec<Observation> {
    frames
        .iter()
        .enumerate()
        .filter_map(|(i, frame)| {
            frame
                .keypoints_2d()
                .iter()
                .filter(|k| k.name == name && k.confidence >= config.min_confidence)
                .filter(|k| k.confidence <= 1.0)
                .max_by(|a, b| a.confidence.total_cmp(&b.confidence))
                .and_then(|k| Observation::new(i, frame, k))
        })
        .collect()
}

struct Solved {
    point: crate::geometry::Point3,
    rms_px: f64,
    inliers: Vec<usize>,
    rejected: Vec<usize>,
}

fn solve(observations: &[Observation], config: &TriangulationConfig) -> Result<Solved, String> {
    if observations.len() < 2 {
        return Err(format!(
            "seen in {} usable view(s), need at least 2",
            observations.len()
        ));
    }
    let mut inliers = consensus(observations, config)?;
    let mut point = refine_on(observations, &inliers, None, config)
        .ok_or("the consensus views do not triangulate")?;
    for _ in 0..MAX_REJECTION_ROUNDS {
        let mut errors: Vec<f64> = inliers
            .iter()
            .filter_map(|&i| observations[i].residual_px(&point))
            .collect();
        errors.sort_by(f64::total_cmp);
        let median = errors.get(errors.len() / 2).copied().unwrap_or(0.0);
        let threshold = (config.outlier_scale_k * 1.4826 * median)
            .max(config.outlier_floor_px)
            .min(config.consensus_threshold_px.max(config.outlier_floor_px));
        let next: Vec<usize> = (0..observations.len())
            .filter(|&i| matches!(observations[i].residual_px(&point), Some(r) if r <= threshold))
            .collect();
        if next.len() < 2 {
            return Err(format!(
                "only {} view(s) agree within {threshold:.1} px",
                next.len()
            ));
        }
        if next == inliers {
            break;
        }
        inliers = next;
        point = refine_on(observations, &inliers, Some(point), config)
            .ok_or("the inlier views do not triangulate")?;
    }
    let chosen: Vec<&Observation> = inliers.iter().map(|&i| &observations[i]).collect();
    let parallax = max_ray_angle_rad(&chosen);
    if parallax < config.min_ray_angle_rad {
        return Err(format!(
            "the agreeing views are {:.2}° apart, need {:.2}° to fix depth",
            parallax.to_degrees(),
            config.min_ray_angle_rad.to_degrees()
        ));
    }
    if !chosen.iter().all(|o| o.in_front(&point)) {
        return Err("the solution lies behind an inlier camera".into());
    }
    let squared: f64 = chosen
        .iter()
        .filter_map(|o| o.residual_px(&point))
        .map(|r| r * r)
        .sum();
    let rms_px = (squared / chosen.len() as f64).sqrt();
    let rejected = (0..observations.len())
        .filter(|i| !inliers.contains(i))
        .map(|i| observations[i].frame)
        .collect();
    Ok(Solved {
        point,
        rms_px,
        inliers: chosen.iter().map(|o| o.frame).collect(),
        rejected,
    })
}

/// DLT (or `start`) then LM on the selected observations; `None` if the DLT has no finite
/// solution.
fn refine_on(
    observations: &[Observation],
    selected: &[usize],
    start: Option<crate::geometry::Point3>,
    config: &TriangulationConfig,
) -> Option<crate::geometry::Point3> {
    let chosen: Vec<&Observation> = selected.iter().map(|&i| &observations[i]).collect();
    let linear = dlt(&chosen);
    // Prefer the DLT unless it is behind a camera and the previous estimate is not.
    let start = match (linear, start) {
        (Some(p), _) if chosen.iter().all(|o| o.in_front(&p)) => p,
        (_, Some(previous)) => previous,
        (Some(p), None) => p,
        (None, None) => return None,
    };
    Some(refine(&chosen, start, config.max_iterations))
}

/// Indices of the largest-support set found by triangulating pairs of views.
fn consensus(
    observations: &[Observation],
    config: &TriangulationConfig,
) -> Result<Vec<usize>, String> {
    let mut candidates: Vec<usize> = (0..observations.len()).collect();
    // Most confident first, frame order breaking ties, so the choice is deterministic.
    candidates.sort_by(|&a, &b| {
        observations[b]
            .weight
            .total_cmp(&observations[a].weight)
            .then(a.cmp(&b))
    });
    candidates.truncate(MAX_HYPOTHESIS_VIEWS);
    let threshold = config.consensus_threshold_px;
    let mut best: Option<(f64, f64, Vec<usize>)> = None;
    let mut parallel_pairs = 0usize;
    for (n, &a) in candidates.iter().enumerate() {
        for &b in &candidates[n + 1..] {
            let pair = [&observations[a], &observations[b]];
            if pair[0].ray_angle_rad(pair[1]) < config.min_ray_angle_rad {
                parallel_pairs += 1;
                continue;
            }
            let Some(linear) = dlt(&pair) else { continue };
            let point = refine(&pair, linear, config.max_iterations);
            if !(pair[0].in_front(&point) && pair[1].in_front(&point)) {
                continue;
            }
            let mut support = 0.0;
            let mut truncated_error = 0.0;
            let mut members = Vec::new();
            for (i, obs) in observations.iter().enumerate() {
                match obs.residual_px(&point) {
                    Some(r) if r <= threshold => {
                        support += obs.weight;
                        truncated_error += r * r;
                        members.push(i);
                    }
                    _ => truncated_error += threshold * threshold,
                }
            }
            if members.len() < 2 {
                continue;
            }
            let better = match &best {
                None => true,
                Some((s, e, _)) => {
                    support > *s + 1e-12 || (support > *s - 1e-12 && truncated_error < *e)
                }
            };
            if better {
                best = Some((support, truncated_error, members));
            }
        }
    }
    match best {
        Some((_, _, members)) => Ok(members),
        None if parallel_pairs > 0 => Err(format!(
            "no two views are {:.2}° apart (too little parallax)",
            config.min_ray_angle_rad.to_degrees()
        )),
        None => Err(format!(
            "no two views agree within {threshold:.1} px in front of their cameras"
        )),
    }
}
