//! The surface under a finger pad (sec. III-B's contact normal, eq. 3): a plane fitted to
//! the recovered points under the pad's whole footprint, weighted by 1/c_i. Departure from
//! the paper, which takes one point's normal: a single pSDF normal is tens of degrees noisy
//! where the views were grazing, and the pad presses on its whole patch, not one point.
//!
//! [`crest_patch`] finds the patch a closed pad rests on from the recovered points under the
//! pad's rectangle (the ones nearest its plane), since the pad's five closing rays, 7 mm
//! apart, touch a 10 mm handle on its flank; the planner's cone test takes the pad's own
//! normal where that crest lies inside the pad's face (a flat pad on a convex surface pushes
//! along its own normal, as the evaluation's judge models it). Departure from the paper,
//! whose friction cone is about the surface normal at the contact point.

use super::gripper::PadSpec;
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{Isometry3, Point3, Surface, Vector3};

/// Surface points within this distance of a contact along the push are under the pad: the
/// pad's 1 mm compliance and the noise of the recovered surface, metres.
const PATCH_DEPTH_M: f64 = 0.001;

/// Fewest points under a pad for a fitted normal.
const PATCH_MIN_POINTS: usize = 5;

/// Standard deviation of the patch's second principal axis below which the patch is a strip
/// and its plane is not fitted, metres.
const PATCH_MIN_SPREAD_M: f64 = 0.0015;

/// Floor of c_i in the patch weights 1/c_i, metres.
const MIN_SIGMA_M: f64 = 1e-4;

/// Points whose normal is within 60° of facing the pad belong to its patch; the far side of
/// a thin wall faces away.
const FACING_COS: f64 = 0.5;

/// The normal of the surface under the whole pad at `contact`: a plane fitted to the
/// recovered points inside the pad's footprint (its width along the TCP's x, its height
/// along z) within [`PATCH_DEPTH_M`] of the contact along the push, weighted by 1/c_i so
/// that well-observed points decide, oriented against the push. Where the patch is a
/// strip too thin to fix a plane (a 6 mm shaft), the weighted mean normal of its points.
/// `None` when fewer than [`PATCH_MIN_POINTS`] points face the pad.
pub(crate) fn patch_normal(
    index: &PointIndex,
    surface: &Surface,
    pad: &PadSpec,
    contact: &Point3,
    push: &Vector3,
    tcp: &Isometry3,
) -> Option<Vector3> {
    let x = tcp.rotation * Vector3::x();
    let z = tcp.rotation * Vector3::z();
    let reach_m = 0.5 * pad.width_m.hypot(pad.height_m) + PATCH_DEPTH_M;
    let mut weight_sum = 0.0;
    let mut centroid = Vector3::zeros();
    let mut mean_normal = Vector3::zeros();
    let mut members = Vec::new();
    for (j, _) in index.within(contact, reach_m) {
        let d = surface.points[j] - contact;
        let n = surface.normals[j];
        if d.dot(&x).abs() > pad.width_m / 2.0
            || d.dot(&z).abs() > pad.height_m / 2.0
            || d.dot(push).abs() > PATCH_DEPTH_M
            || n.dot(push) >= -FACING_COS
        {
            continue;
        }
        let w = 1.0 / surface.uncertainty_m[j].max(MIN_SIGMA_M);
        weight_sum += w;
        centroid += d * w;
        mean_normal += n * w;
        members.push((d, w));
    }
    if members.len() < PATCH_MIN_POINTS {
        return None;
    }
    centroid /= weight_sum;
    let mut covariance = nalgebra::Matrix3::zeros();
    for (d, w) in &members {
        let r = d - centroid;
        covariance += r * r.transpose() * (*w / weight_sum);
    }
    let eigen = covariance.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let spread_m2 = eigen.eigenvalues[order[1]];
    let fitted = if spread_m2 >= PATCH_MIN_SPREAD_M * PATCH_MIN_SPREAD_M {
        let n: Vector3 = eigen.eigenvectors.column(order[0]).clone_owned();
        if n.dot(push) > 0.0 {
            -n
        } else {
            n
        }
    } else {
        mean_normal
    };
    fitted.try_normalize(1e-9)
}

/// How far ahead of the pad's stop (towards where it came from) a recovered point may lie and
/// still be under the pad, metres: the closing rays are 7 mm apart and can miss the crest of
/// a bar between them, so the pad really stops up to a bar's sagitta earlier.
const CREST_AHEAD_M: f64 = 0.004;

/// How far beyond the pad's stop a recovered point may lie and still be considered, metres.
const CREST_BEHIND_M: f64 = 0.003;

/// Points before the crest that are ignored as outliers (a lone noisy point in front of the
/// surface would otherwise set the pad's plane).
const CREST_OUTLIERS: usize = 2;

/// The part of the surface a closed pad rests on, from the recovered points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PadPatch {
    /// Centre of the points within the pad's compliance of the nearest ones, weighted by
    /// 1/c_i, world frame.
    pub point: Point3,
    /// Outward normal of those points (plane fit, or their mean on a strip).
    pub normal: Vector3,
    /// True when the nearest point lies inside the pad's face, not within 1 mm of its rim.
    pub crest_inside: bool,
    /// The pad's outward normal (against its motion).
    pub pad_normal: Vector3,
}

/// The patch a closed pad rests on, judged from the recovered points rather than the pad's
/// five closing rays: among the points inside the pad's rectangle (TCP x and z) that face it,
/// those nearest the pad's plane along its motion (the crest of a bar, the flat of a face),
/// within `band_m`. On a bar that the rays touched only on its flank this is the line the pad
/// actually presses on, where the surface is parallel to the pad; the mean over the footprint
/// or a band around a flank hit leans by the bar's curvature.
///
/// `pad_y_m` is the pad face's TCP y after closing, `motion` ±1 the sign of its travel
/// along TCP y (−1 for the +y finger). `None` when fewer than [`PATCH_MIN_POINTS`] points
/// are in the band.
pub(crate) fn crest_patch(
    index: &PointIndex,
    surface: &Surface,
    pad: &PadSpec,
    tcp: &Isometry3,
    pad_y_m: f64,
    motion: f64,
    band_m: f64,
) -> Option<PadPatch> {
    let dir = tcp.rotation * (Vector3::y() * motion);
    let centre = tcp * Point3::new(0.0, pad_y_m, 0.0);
    let reach_m = 0.5 * pad.width_m.hypot(pad.height_m) + CREST_AHEAD_M.max(CREST_BEHIND_M);
    // (index, depth beyond the pad's plane along its motion)
    let mut under: Vec<(usize, f64)> = index
        .within(&centre, reach_m)
        .into_iter()
        .filter_map(|(j, _)| {
            let local = tcp.inverse_transform_point(&surface.points[j]);
            let depth_m = (local.y - pad_y_m) * motion;
            let inside = local.x.abs() <= pad.width_m / 2.0
                && local.z.abs() <= pad.height_m / 2.0
                && (-CREST_AHEAD_M..=CREST_BEHIND_M).contains(&depth_m)
                && surface.normals[j].dot(&dir) < -FACING_COS;
            inside.then_some((j, depth_m))
        })
        .collect();
    if under.len() < PATCH_MIN_POINTS {
        return None;
    }
    under.sort_by(|a, b| a.1.total_cmp(&b.1));
    let crest_j = under[CREST_OUTLIERS.min(under.len() - 1)];
    let crest_m = crest_j.1;
    let crest_local = tcp.inverse_transform_point(&surface.points[crest_j.0]);
    let crest_inside = crest_local.x.abs() < pad.width_m / 2.0 - 0.001
        && crest_local.z.abs() < pad.height_m / 2.0 - 0.001;
    let band: Vec<usize> = under
        .iter()
        .take_while(|(_, d)| *d <= crest_m + band_m)
        .map(|&(j, _)| j)
        .collect();
    if band.len() < PATCH_MIN_POINTS {
        return None;
    }
    let mut weight_sum = 0.0;
    let mut centroid = Vector3::zeros();
    let mut mean_normal = Vector3::zeros();
    for &j in &band {
        let w = 1.0 / surface.uncertainty_m[j].max(MIN_SIGMA_M);
        weight_sum += w;
        centroid += surface.points[j].coords * w;
        mean_normal += surface.normals[j] * w;
    }
    centroid /= weight_sum;
    let mut covariance = nalgebra::Matrix3::zeros();
    for &j in &band {
        let r = surface.points[j].coords - centroid;
        let w = 1.0 / surface.uncertainty_m[j].max(MIN_SIGMA_M);
        covariance += r * r.transpose() * (w / weight_sum);
    }
    let eigen = covariance.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let spread_m2 = eigen.eigenvalues[order[1]];
    let normal = if spread_m2 >= PATCH_MIN_SPREAD_M * PATCH_MIN_SPREAD_M {
        let n: Vector3 = eigen.eigenvectors.column(order[0]).clone_owned();
        if n.dot(&dir) > 0.0 {
            -n
        } else {
            n
        }
    } else {
        mean_normal
    };
    Some(PadPatch {
        point: Point3::from(centroid),
        normal: normal.try_normalize(1e-9)?,
        crest_inside,
        pad_normal: -dir,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::UnitQuaternion;

    const PAD: PadSpec = PadSpec {
        width_m: 0.018,
        height_m: 0.018,
        friction_coefficient: 0.5,
        torsion_radius_m: 0.004,
    };

    /// A round bar of radius `r` along world x through (0, 0, z0), sampled every 0.5 mm along
    /// it and every 2.9° round it, its normals radial, seen from above only: its underside
    /// (more than 17° below the level) is missing, as on a lying handle. The pad closes along
    /// world −y (TCP y = world y, TCP z = −world z: the hand comes from above).
    fn bar(r: f64, z0: f64) -> Surface {
        let mut points = Vec::new();
        let mut normals = Vec::new();
        for i in -30..=30 {
            for k in 0..126 {
                let a = k as f64 * std::f64::consts::TAU / 126.0;
                let n = Vector3::new(0.0, a.cos(), a.sin());
                if n.z < -0.3 {
                    continue;
                }
                points.push(Point3::new(i as f64 * 0.0005, 0.0, z0) + n * r);
                normals.push(n);
            }
        }
        let len = points.len();
        Surface::observed(points, normals, vec![0.0005; len], vec![0.0; len])
    }

    fn hand_from_above() -> Isometry3 {
        // TCP x = −world x, y = world y, z = −world z (a rotation of π about y).
        Isometry3::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI),
        )
    }

    #[test]
    fn a_bar_touched_off_its_crest_gives_the_crest_normal() {
        // The bar's axis 3.6 mm below the pad's centre: the pad's centre ray meets the bar on
        // its upper flank, 46° round from the crest; the pad itself rests on the crest, whose
        // band (1 mm deep) is seen from 17° below it to 37° above, so it leans by about 10°.
        let r = 0.005;
        let surface = bar(r, -0.0036);
        let index = PointIndex::new(&surface.points);
        let tcp = hand_from_above();
        // The +y finger stops on the crest at y = r and moves along −y.
        let patch = crest_patch(&index, &surface, &PAD, &tcp, r, -1.0, PATCH_DEPTH_M)
            .expect("a patch on the bar");
        assert!(patch.normal.dot(&Vector3::y()) > 0.97, "{:?}", patch.normal);
        assert!((patch.point.z + 0.0036).abs() < 0.0015, "{:?}", patch.point);
        assert!(patch.crest_inside);
        // The footprint's patch around the flank point the centre ray hits leans with it.
        let flank = Point3::new(0.0, (r * r - 0.0036f64.powi(2)).sqrt(), 0.0);
        let old = patch_normal(&index, &surface, &PAD, &flank, &-Vector3::y(), &tcp).unwrap();
        assert!(old.dot(&Vector3::y()) < 0.9, "{old:?}");
    }

    #[test]
    fn no_patch_where_the_pad_meets_nothing() {
        let surface = bar(0.005, 0.05);
        let index = PointIndex::new(&surface.points);
        assert!(crest_patch(
            &index,
            &surface,
            &PAD,
            &hand_from_above(),
            0.005,
            -1.0,
            0.001
        )
        .is_none());
    }
}
