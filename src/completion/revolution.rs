//! Surfaces of revolution: the axis from the keypoints (snapped upright on a support plane,
//! re-centred by a circle fit), the radius profile along it, and rotated copies of the
//! observed surface that lies on the profile.

use super::assemble::Assembler;
use super::{CompletionConfig, RevolutionAxis};
use crate::geometry::{Plane, Point3, TriMesh, UnitVector3, Vector3};
use crate::keypoints::{Keypoints3d, Symmetry};
use nalgebra::{Matrix3, Rotation3, Vector3 as V3};

/// A keypoint axis within this angle of the support plane's normal is taken as the normal.
pub const UPRIGHT_SNAP_RAD: f64 = 20.0 * std::f64::consts::PI / 180.0;
/// Observed surface up to this fraction of the link's length beyond either keypoint still
/// belongs to the body (a keypoint lifted from one view can sit short of the rim).
const AXIAL_MARGIN: f64 = 0.3;
/// Radius profile bins along the axis, per link length.
const PROFILE_BINS_PER_LINK: f64 = 20.0;
/// A vertex farther out than the profile by this fraction of its radius (plus two mesh
/// edges) is not on the body of revolution (a handle, a knob) and is not revolved.
const PROFILE_TOLERANCE: f64 = 0.1;
/// Trimming rounds of the circle fit, and the residual multiple of the median kept.
const FIT_ROUNDS: usize = 3;
const FIT_TRIM: f64 = 2.5;
/// Fewest points for a circle fit worth trusting.
const MIN_FIT_POINTS: usize = 12;
/// The observed normals re-aim the axis only within this angle of the keypoints' axis, and
/// only when they are clearly planar (smallest eigenvalue of their scatter below this
/// fraction of the middle one): the normals of a surface of revolution all meet its axis,
/// so on a cylinder-like body they are perpendicular to it. The limit is wide because a
/// keypoint lifted from one view can be far off the axis (a cup's `top` lands on the inner
/// back wall, its `bottom` on the front: 60° off on the PCL mug); the keypoints still give
/// the axis's sign and the body's extent.
const NORMAL_AXIS_MAX_RAD: f64 = 75.0 * std::f64::consts::PI / 180.0;
const NORMAL_AXIS_PLANARITY: f64 = 0.4;
/// Faces within this angle of the axis (a base, a cap) say nothing about its direction.
const CAP_FACE_RAD: f64 = 45.0 * std::f64::consts::PI / 180.0;

/// The direction least represented in the area-weighted normals of the faces whose corners
/// all satisfy `use_vertex`, ignoring faces facing along `d` (caps); `None` when the normals
/// do not pin it down or it is too far from `d`.
fn axis_from_normals(
    mesh: &TriMesh,
    use_vertex: &[bool],
    d: &Vector3,
) -> Result<(Vector3, f64), String> {
    let (first, _) = normal_scatter_axis(mesh, use_vertex, d, d)?;
    normal_scatter_axis(mesh, use_vertex, &first, d)
}

/// One pass of [`axis_from_normals`]: caps are judged against `cap_axis`, the angle and
/// sign against the keypoints' `d`.
fn normal_scatter_axis(
    mesh: &TriMesh,
    use_vertex: &[bool],
    cap_axis: &Vector3,
    d: &Vector3,
) -> Result<(Vector3, f64), String> {
    let mut scatter = Matrix3::zeros();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if !tri.iter().all(|&v| use_vertex[v as usize]) {
            continue;
        }
        let n = mesh.triangle_normal(t);
        if n.dot(cap_axis).abs() > CAP_FACE_RAD.cos() {
            continue;
        }
        scatter += n * n.transpose() * mesh.triangle_area_m2(t);
    }
    let eigen = nalgebra::SymmetricEigen::new(scatter);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let (small, middle) = (eigen.eigenvalues[order[0]], eigen.eigenvalues[order[1]]);
    if !(middle > 0.0 && small < NORMAL_AXIS_PLANARITY * middle) {
        return Err(format!(
            "observed normals not planar enough to re-aim the axis (eigenvalue ratio {:.2})",
            small / middle
        ));
    }
    let axis = eigen.eigenvectors.column(order[0]).into_owned().normalize();
    let axis = if axis.dot(d) < 0.0 { -axis } else { axis };
    let angle = axis.dot(d).clamp(-1.0, 1.0).acos();
    if angle > NORMAL_AXIS_MAX_RAD {
        return Err(format!(
            "observed normals point to an axis {:.0}° from the keypoints': kept the keypoints'",
            angle.to_degrees()
        ));
    }
    Ok((axis, angle))
}

/// Algebraic (Kåsa) circle fit: centre and radius of `xy`, least squares on
/// x² + y² + D x + E y + F = 0.
fn fit_circle(xy: &[(f64, f64)]) -> Option<((f64, f64), f64)> {
    if xy.len() < 3 {
        return None;
    }
    let mut ata = Matrix3::zeros();
    let mut atb = V3::zeros();
    for &(x, y) in xy {
        let row = V3::new(x, y, 1.0);
        ata += row * row.transpose();
        atb += row * -(x * x + y * y);
    }
    let solution = ata.lu().solve(&atb)?;
    let (cx, cy) = (-solution[0] / 2.0, -solution[1] / 2.0);
    let r2 = cx * cx + cy * cy - solution[2];
    (r2.is_finite() && r2 > 0.0).then(|| ((cx, cy), r2.sqrt()))
}

/// Circle fit with trimming of outliers (a handle, the inside of a base).
fn robust_circle(xy: &[(f64, f64)], floor_m: f64) -> Option<((f64, f64), f64, usize)> {
    let mut kept: Vec<(f64, f64)> = xy.to_vec();
    let mut fit = fit_circle(&kept)?;
    for _ in 0..FIT_ROUNDS {
        let residual = |p: &(f64, f64)| ((p.0 - fit.0 .0).hypot(p.1 - fit.0 .1) - fit.1).abs();
        let mut residuals: Vec<f64> = xy.iter().map(residual).collect();
        let mid = residuals.len() / 2;
        let (_, median, _) = residuals.select_nth_unstable_by(mid, f64::total_cmp);
        let limit = (FIT_TRIM * *median).max(floor_m);
        kept = xy
            .iter()
            .copied()
            .filter(|p| residual(p) <= limit)
            .collect();
        if kept.len() < MIN_FIT_POINTS {
            return None;
        }
        fit = fit_circle(&kept)?;
    }
    Some((fit.0, fit.1, kept.len()))
}

/// Two unit vectors completing `d` to a right-handed orthonormal basis.
fn perpendicular_basis(d: &Vector3) -> (Vector3, Vector3) {
    let helper = if d.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = d.cross(&helper).normalize();
    let e2 = d.cross(&e1);
    (e1, e2)
}

/// What a revolution did: triangles added, a note, the axis used, and the observed
/// triangles within the link's range that stand off the radius profile (a handle).
pub(super) struct Revolved {
    pub added: usize,
    pub note: String,
    pub axis: Option<RevolutionAxis>,
    pub appendage: Vec<[Point3; 3]>,
}

/// Adds the rotated copies of the body's observed surface.
pub(super) fn revolve(
    assembler: &mut Assembler,
    observed: &TriMesh,
    keypoints: &Keypoints3d,
    symmetry: &Symmetry,
    support: Option<&Plane>,
    config: &CompletionConfig,
) -> Revolved {
    let (added, note, axis, appendage) =
        revolve_inner(assembler, observed, keypoints, symmetry, support, config);
    Revolved {
        added,
        note,
        axis,
        appendage,
    }
}

type RevolveResult = (usize, String, Option<RevolutionAxis>, Vec<[Point3; 3]>);

fn revolve_inner(
    assembler: &mut Assembler,
    observed: &TriMesh,
    keypoints: &Keypoints3d,
    symmetry: &Symmetry,
    support: Option<&Plane>,
    config: &CompletionConfig,
) -> RevolveResult {
    let (Some(a), Some(b)) = (keypoints.get(&symmetry.from), keypoints.get(&symmetry.to)) else {
        return (
            0,
            "a keypoint of the axis is missing: nothing revolved".into(),
            None,
            Vec::new(),
        );
    };
    let length = (b - a).norm();
    if !(length.is_finite() && length > 1e-3) {
        return (
            0,
            format!("the axis keypoints are {length:.4} m apart: no axis"),
            None,
            Vec::new(),
        );
    }
    let mut d = (b - a) / length;
    let mut notes = Vec::new();
    // A ball around the link, not a slab along it: the keypoints' direction may be off.
    let middle = a + (b - a) * 0.5;
    let near_link: Vec<bool> = observed
        .vertices
        .iter()
        .map(|p| (p - middle).norm() <= (0.5 + AXIAL_MARGIN) * length)
        .collect();
    match axis_from_normals(observed, &near_link, &d) {
        Ok((axis, angle)) => {
            notes.push(format!(
                "axis re-aimed by the observed normals ({:.1}° from the keypoints')",
                angle.to_degrees()
            ));
            d = axis;
        }
        Err(why) => notes.push(why),
    }
    if let Some(plane) = support {
        let cos = d.dot(&plane.normal);
        if cos.abs() >= UPRIGHT_SNAP_RAD.cos() {
            notes.push(format!(
                "axis snapped to the support normal ({:.1}° off)",
                cos.abs().clamp(-1.0, 1.0).acos().to_degrees()
            ));
            d = plane.normal.into_inner() * cos.signum();
        }
    }
    let (e1, e2) = perpendicular_basis(&d);
    let axial = |p: &Point3| (p - a).dot(&d);
    let in_range = |t: f64| t >= -AXIAL_MARGIN * length && t <= (1.0 + AXIAL_MARGIN) * length;
    let candidates: Vec<usize> = (0..observed.vertices.len())
        .filter(|&i| in_range(axial(&observed.vertices[i])))
        .collect();
    let xy: Vec<(f64, f64)> = candidates
        .iter()
        .map(|&i| {
            let v = observed.vertices[i] - a;
            (v.dot(&e1), v.dot(&e2))
        })
        .collect();
    let floor = 2.0 * assembler.edge_m;
    let mut fitted_radius_m = None;
    let centre = match robust_circle(&xy, floor) {
        Some(((cx, cy), r, n)) if (cx.hypot(cy)) <= length => {
            fitted_radius_m = Some(r);
            notes.push(format!(
                "re-centred by a circle fit: radius {:.1} mm over {n} points, {:.1} mm from the keypoint line",
                r * 1e3,
                cx.hypot(cy) * 1e3
            ));
            a + e1 * cx + e2 * cy
        }
        _ => {
            notes.push("circle fit not usable: axis through the keypoints".into());
            *a
        }
    };
    let radius = |p: &Point3| {
        let v = p - centre;
        (v - d * v.dot(&d)).norm()
    };
    let bins = PROFILE_BINS_PER_LINK;
    let bin_of = |t: f64| ((t / length + AXIAL_MARGIN) * bins).floor().max(0.0) as usize;
    let bin_count = ((1.0 + 2.0 * AXIAL_MARGIN) * bins).ceil() as usize + 1;
    let mut per_bin: Vec<Vec<f64>> = vec![Vec::new(); bin_count];
    for &i in &candidates {
        let p = &observed.vertices[i];
        per_bin[bin_of(axial(p)).min(bin_count - 1)].push(radius(p));
    }
    let profile: Vec<Option<f64>> = per_bin
        .iter_mut()
        .map(|r| {
            if r.len() < 5 {
                return None;
            }
            let mid = r.len() / 2;
            let (_, median, _) = r.select_nth_unstable_by(mid, f64::total_cmp);
            Some(*median)
        })
        .collect();
    let mut on_body = vec![false; observed.vertices.len()];
    let mut off_body = vec![false; observed.vertices.len()];
    for &i in &candidates {
        let p = &observed.vertices[i];
        if let Some(reference) = profile[bin_of(axial(p)).min(bin_count - 1)] {
            on_body[i] = radius(p) <= reference * (1.0 + PROFILE_TOLERANCE) + floor;
            off_body[i] = !on_body[i];
        }
    }
    let appendage: Vec<[Point3; 3]> = observed
        .triangles
        .iter()
        .filter(|t| t.iter().all(|&v| off_body[v as usize]))
        .map(|t| t.map(|v| observed.vertices[v as usize]))
        .collect();
    let body: Vec<[Point3; 3]> = observed
        .triangles
        .iter()
        .filter(|t| t.iter().all(|&v| on_body[v as usize]))
        .map(|t| t.map(|v| observed.vertices[v as usize]))
        .collect();
    let centroids: Vec<Point3> = body
        .iter()
        .map(|t| Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0))
        .collect();
    let axis = UnitVector3::new_unchecked(d);
    let steps = config.revolution_steps;
    let mut order = Vec::with_capacity(steps);
    for k in 1..=steps / 2 {
        order.push(k);
        if steps - k != k {
            order.push(steps - k);
        }
    }
    let mut added = 0;
    for k in order {
        let angle = std::f64::consts::TAU * k as f64 / steps as f64;
        let rotation = Rotation3::from_axis_angle(&axis, angle);
        added += assembler.offer_rotated(&body, &centroids, &centre, &rotation);
    }
    notes.push(format!(
        "{} of {} observed triangles on the body revolved in {steps} steps",
        body.len(),
        observed.triangles.len()
    ));
    let used = RevolutionAxis {
        point: centre,
        direction: d,
        fitted_radius_m,
    };
    (added, notes.join("; "), Some(used), appendage)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observed_normals_re_aim_a_tilted_keypoint_axis() {
        // Only the half of a cylinder facing +x, as one view sees it.
        let full = crate::grasp::analytic::cylinder_on_table(0.04, 0.1, 64);
        let half: Vec<bool> = full.vertices.iter().map(|p| p.x > -1e-9).collect();
        let tilted = Vector3::new(0.42, 0.0, 0.91).normalize();
        let (axis, angle) = axis_from_normals(&full, &half, &tilted).expect("re-aimed");
        assert!(angle < NORMAL_AXIS_MAX_RAD);
        assert!(
            axis.z > 0.0 && axis.dot(&Vector3::z()) > 0.1f64.to_radians().cos(),
            "{axis:?}"
        );
        assert!((angle - tilted.z.acos()).abs() < 1e-3);
    }

    #[test]
    fn circle_fit_recovers_centre_and_radius_from_a_half_arc_with_outliers() {
        let mut xy: Vec<(f64, f64)> = (0..60)
            .map(|i| {
                let t = std::f64::consts::PI * i as f64 / 59.0;
                (0.01 + 0.04 * t.cos(), -0.02 + 0.04 * t.sin())
            })
            .collect();
        // A handle sticking out on one side.
        xy.extend((0..8).map(|i| (0.07 + 0.002 * i as f64, -0.02)));
        let ((cx, cy), r, _) = robust_circle(&xy, 0.001).expect("fit");
        assert!((cx - 0.01).abs() < 1e-4, "cx {cx}");
        assert!((cy + 0.02).abs() < 1e-4, "cy {cy}");
        assert!((r - 0.04).abs() < 1e-4, "r {r}");
    }
}
