//! Segmentation without a mask: the object of a tabletop RGB-D frame found from depth alone.
//!
//! The paper (sec. III-D, IV-A) fuses masked views and says nothing of where masks come
//! from. A robot controller often has depth and keypoints but no segmentation network, so
//! this module makes the mask itself, the classic tabletop pipeline:
//!
//! 1. the table: the dominant plane of the frame's depth points by RANSAC, refitted by
//!    least squares on its inliers ([`plane`]);
//! 2. the points above it (higher than the larger of [`SegmentConfig::min_height_m`] and three
//!    times the plane's residual, lower than [`SegmentConfig::max_height_m`]), grouped by
//!    Euclidean clustering ([`cluster`]);
//! 3. the object: the cluster under the frame's 2-D keypoints or, without keypoints, the one
//!    whose pixels' centroid is nearest the image centre.
//!
//! It never guesses: keypoints on two clusters, no plane, nothing above the plane are errors
//! that say so. It is a departure from the paper (which assumes masks are given), and it
//! assumes what a tabletop scene offers: one dominant plane under the object.

pub mod cluster;
pub mod plane;

pub use plane::{fit_table_plane, CameraPlane};

use crate::camera::{Frame, Mask};
use crate::geometry::{Isometry3, Plane, Point3, Vector3};
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion};
use std::collections::BTreeMap;

/// Why a frame could not be segmented.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SegmentError {
    /// A configuration value is out of range.
    #[error("segmentation config: {0}")]
    Config(String),
    /// No table plane was found in the depth.
    #[error("no table plane found in the depth: {0}")]
    NoPlane(String),
    /// Nothing stands on the plane.
    #[error("nothing stands above the table plane: {0}")]
    NothingAbove(String),
    /// The keypoints fall on more than one cluster.
    #[error("the keypoints fall on {count} different clusters ({detail}): not guessing which one is the object")]
    KeypointsOnSeveralClusters {
        /// How many clusters the keypoints touch.
        count: usize,
        /// Which keypoints fall on which cluster.
        detail: String,
    },
    /// The frame has keypoints but none of them falls on a cluster.
    #[error("none of the keypoints ({0}) falls on an object above the table")]
    KeypointsOnNoCluster(String),
}

/// Settings of [`segment_frame`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentConfig {
    /// RANSAC draws of three points.
    pub ransac_iterations: usize,
    /// A point within this distance of a plane is its inlier, metres.
    pub plane_inlier_m: f64,
    /// Fewest inliers a table has, as a fraction of the valid depth pixels sampled.
    pub min_plane_fraction: f64,
    /// Pixel stride of the points the plane is fitted to and clustered.
    pub stride: u32,
    /// Lowest height above the plane that counts as object, metres (raised to three times
    /// the plane's residual when that is larger).
    pub min_height_m: f64,
    /// Highest, metres.
    pub max_height_m: f64,
    /// Two points closer than this are in the same cluster, metres.
    pub cluster_tolerance_m: f64,
    /// Smaller clusters (of strided points) are dropped as speckle.
    pub min_cluster_points: usize,
    /// A keypoint looks for cluster pixels this many pixels around it.
    pub keypoint_window_px: u32,
    /// Seed of the RANSAC draws.
    pub seed: u64,
}

impl Default for SegmentConfig {
    /// 300 draws find a plane holding a third of the points with a miss chance below 1e-4;
    /// 8 mm inliers cover stereo and structured-light noise at a metre; a table is at least
    /// a tenth of the view. 5 mm above the plane is clear of its noise band; 1 cm clusters at
    /// stride 2 bridge the few-millimetre pixel spacing at a metre or two without joining
    /// objects a gripper could pass between.
    fn default() -> Self {
        SegmentConfig {
            ransac_iterations: 300,
            plane_inlier_m: 0.008,
            min_plane_fraction: 0.1,
            stride: 2,
            min_height_m: 0.005,
            max_height_m: 0.5,
            cluster_tolerance_m: 0.01,
            min_cluster_points: 100,
            keypoint_window_px: 3,
            seed: 0,
        }
    }
}

impl SegmentConfig {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), SegmentError> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SegmentError::Config(format!(
                    "{name} = {v} must be positive"
                )))
            }
        };
        positive("plane_inlier_m", self.plane_inlier_m)?;
        positive("min_height_m", self.min_height_m)?;
        positive("max_height_m", self.max_height_m)?;
        positive("cluster_tolerance_m", self.cluster_tolerance_m)?;
        if !(self.min_plane_fraction > 0.0 && self.min_plane_fraction < 1.0) {
            return Err(SegmentError::Config(format!(
                "min_plane_fraction = {} must be in (0, 1)",
                self.min_plane_fraction
            )));
        }
        if self.max_height_m <= self.min_height_m {
            return Err(SegmentError::Config(
                "max_height_m must exceed min_height_m".into(),
            ));
        }
        if self.ransac_iterations == 0 || self.stride == 0 || self.min_cluster_points == 0 {
            return Err(SegmentError::Config(
                "ransac_iterations, stride and min_cluster_points must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// One cluster above the table.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterSummary {
    /// Full-resolution pixels in it.
    pub pixel_count: usize,
    /// Mean pixel (column, row).
    pub centroid_px: [f64; 2],
}

/// The object found in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    /// The object's pixels.
    pub mask: Mask,
    /// The fitted table in the camera frame.
    pub table_in_camera: CameraPlane,
    /// The same plane in the world frame (through the frame's `world_from_camera`).
    pub table: Plane,
    /// Every cluster above the table, largest first.
    pub clusters: Vec<ClusterSummary>,
    /// Index of the chosen cluster in `clusters`.
    pub chosen: usize,
    /// Why it was chosen.
    pub reason: String,
}

impl Segmentation {
    /// Pixels of the chosen cluster.
    pub fn pixel_count(&self) -> usize {
        self.clusters[self.chosen].pixel_count
    }
}

/// Segments `frame`'s object from its depth (its mask, if any, is ignored).
pub fn segment_frame(frame: &Frame, config: &SegmentConfig) -> Result<Segmentation, SegmentError> {
    config.validate()?;
    let k = &frame.intrinsics;
    let (width, height) = (k.width, k.height);
    let point_at = |x: u32, y: u32| {
        frame
            .depth
            .get_m(x, y)
            .filter(|d| d.is_finite() && *d > 0.0)
            .map(|d| k.backproject(x as f64, y as f64, d as f64))
    };
    let mut sampled: Vec<(u32, u32, Point3)> = Vec::new();
    for y in (0..height).step_by(config.stride as usize) {
        for x in (0..width).step_by(config.stride as usize) {
            if let Some(p) = point_at(x, y) {
                sampled.push((x, y, p));
            }
        }
    }
    let points: Vec<Point3> = sampled.iter().map(|s| s.2).collect();
    let min_inliers = ((points.len() as f64 * config.min_plane_fraction) as usize).max(50);
    let table_in_camera = fit_table_plane(
        &points,
        config.plane_inlier_m,
        config.ransac_iterations,
        min_inliers,
        config.seed,
    )?;
    let min_height_m = config.min_height_m.max(3.0 * table_in_camera.rms_m);
    let above: Vec<usize> = (0..points.len())
        .filter(|&i| {
            let h = table_in_camera.height_m(&points[i]);
            h >= min_height_m && h <= config.max_height_m
        })
        .collect();
    let above_points: Vec<Point3> = above.iter().map(|&i| points[i]).collect();
    let (labels, sizes) = cluster::euclidean_clusters(
        &above_points,
        config.cluster_tolerance_m,
        config.min_cluster_points,
    );
    if sizes.is_empty() {
        return Err(SegmentError::NothingAbove(format!(
            "{} sampled points between {:.1} mm and {:.0} mm above it, no cluster of {} or more",
            above_points.len(),
            min_height_m * 1e3,
            config.max_height_m * 1e3,
            config.min_cluster_points
        )));
    }
    // Full resolution: a pixel above the plane takes the label of the nearest strided point
    // within the tolerance.
    let index = crate::geometry::neighbours::PointIndex::new(&above_points);
    let mut pixel_label: Vec<Option<usize>> = vec![None; (width * height) as usize];
    let mut counts = vec![0usize; sizes.len()];
    let mut sums = vec![[0.0f64; 2]; sizes.len()];
    for y in 0..height {
        for x in 0..width {
            let Some(p) = point_at(x, y) else { continue };
            let h = table_in_camera.height_m(&p);
            if !(h >= min_height_m && h <= config.max_height_m) {
                continue;
            }
            let label = index
                .nearest(&p)
                .filter(|&(_, d)| d <= config.cluster_tolerance_m)
                .and_then(|(j, _)| labels[j]);
            if let Some(c) = label {
                pixel_label[(y * width + x) as usize] = Some(c);
                counts[c] += 1;
                sums[c][0] += x as f64;
                sums[c][1] += y as f64;
            }
        }
    }
    let clusters: Vec<ClusterSummary> = counts
        .iter()
        .zip(&sums)
        .map(|(&n, s)| ClusterSummary {
            pixel_count: n,
            centroid_px: [s[0] / n.max(1) as f64, s[1] / n.max(1) as f64],
        })
        .collect();
    let (chosen, reason) = choose(frame, &pixel_label, &clusters, config)?;
    let object: Vec<bool> = pixel_label.iter().map(|l| *l == Some(chosen)).collect();
    let mask = Mask::new(width, height, object)
        .map_err(|e| SegmentError::NothingAbove(format!("the chosen cluster: {e}")))?;
    let table = plane_in_world(&table_in_camera, &frame.world_from_camera);
    Ok(Segmentation {
        mask,
        table_in_camera,
        table,
        clusters,
        chosen,
        reason,
    })
}

/// The cluster under the keypoints, or nearest the image centre without keypoints.
fn choose(
    frame: &Frame,
    pixel_label: &[Option<usize>],
    clusters: &[ClusterSummary],
    config: &SegmentConfig,
) -> Result<(usize, String), SegmentError> {
    let k = &frame.intrinsics;
    if frame.keypoints_2d.is_empty() {
        let (cx, cy) = ((k.width as f64 - 1.0) / 2.0, (k.height as f64 - 1.0) / 2.0);
        let distance = |c: &ClusterSummary| (c.centroid_px[0] - cx).hypot(c.centroid_px[1] - cy);
        let chosen = (0..clusters.len())
            .min_by(|&a, &b| distance(&clusters[a]).total_cmp(&distance(&clusters[b])))
            .unwrap_or(0);
        return Ok((
            chosen,
            format!(
                "no keypoints: the cluster nearest the image centre ({:.0} px from it) of {}",
                distance(&clusters[chosen]),
                clusters.len()
            ),
        ));
    }
    let w = config.keypoint_window_px as i64;
    let mut on: BTreeMap<usize, Vec<String>> = BTreeMap::new();
    let mut off: Vec<String> = Vec::new();
    for kp in &frame.keypoints_2d {
        let (u, v) = (kp.u.round() as i64, kp.v.round() as i64);
        let mut votes = vec![0usize; clusters.len()];
        for y in (v - w)..=(v + w) {
            for x in (u - w)..=(u + w) {
                if x < 0 || y < 0 || x >= k.width as i64 || y >= k.height as i64 {
                    continue;
                }
                if let Some(c) = pixel_label[(y as u32 * k.width + x as u32) as usize] {
                    votes[c] += 1;
                }
            }
        }
        match (0..votes.len())
            .filter(|&c| votes[c] > 0)
            .max_by_key(|&c| votes[c])
        {
            Some(c) => on.entry(c).or_default().push(kp.name.clone()),
            None => off.push(kp.name.clone()),
        }
    }
    let describe = |c: &usize, names: &Vec<String>| {
        format!(
            "{} on cluster {c} ({} px)",
            names.join(", "),
            clusters[*c].pixel_count
        )
    };
    match on.len() {
        0 => Err(SegmentError::KeypointsOnNoCluster(off.join(", "))),
        1 => {
            let (c, names) = on
                .iter()
                .next()
                .map(|(c, n)| (*c, n.clone()))
                .unwrap_or_default();
            let mut reason = format!(
                "holds keypoints {} of {} clusters",
                names.join(", "),
                clusters.len()
            );
            if !off.is_empty() {
                reason.push_str(&format!("; {} fell on no cluster", off.join(", ")));
            }
            Ok((c, reason))
        }
        count => Err(SegmentError::KeypointsOnSeveralClusters {
            count,
            detail: on
                .iter()
                .map(|(c, n)| describe(c, n))
                .collect::<Vec<_>>()
                .join("; "),
        }),
    }
}

/// `plane` (camera frame) in the world frame of `world_from_camera`.
pub fn plane_in_world(plane: &CameraPlane, world_from_camera: &Isometry3) -> Plane {
    let normal = world_from_camera.rotation * plane.normal_in_camera;
    let on = world_from_camera * Point3::from(plane.normal_in_camera * plane.offset_m);
    Plane::new(normal, normal.dot(&on.coords)).unwrap_or_default()
}

/// A world frame for a view that came without a pose: z along the table's normal (up), the
/// table at z = 0, x the camera's x laid onto the table, the origin under `origin_in_camera`.
/// Returns `world_from_camera`.
pub fn table_world_from_camera(plane: &CameraPlane, origin_in_camera: &Point3) -> Isometry3 {
    let up = plane.normal_in_camera;
    let origin = origin_in_camera - up * plane.height_m(origin_in_camera);
    let x = (Vector3::x() - up * Vector3::x().dot(&up))
        .try_normalize(1e-9)
        .unwrap_or_else(|| up.cross(&Vector3::y()).normalize());
    let y = up.cross(&x);
    let camera_from_world = Isometry3::from_parts(
        Translation3::from(origin.coords),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::from_columns(&[x, y, up]),
        )),
    );
    camera_from_world.inverse()
}
