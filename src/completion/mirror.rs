//! Mirror symmetry about the x–y plane of a link's keypoint frame, or, for an appendage of
//! a body of revolution (a cup's handle), about the plane through the body's fitted axis.

use super::assemble::Assembler;
use super::RevolutionAxis;
use crate::geometry::{Point3, TriMesh, Vector3};
use crate::keypoints::{link_frame, nearest_link, ClassDef, Keypoints3d, Symmetry};

/// The observed face's normal replaces the keypoint plane's only within this angle of it,
/// and only faces within it count as the face.
const FACE_NORMAL_MAX_RAD: f64 = 30.0 * std::f64::consts::PI / 180.0;

/// Reflects `appendage` (observed triangles off a revolution's profile) about the plane
/// that contains `axis` and the link's keypoint farthest from it. One view sees one face of
/// a flat appendage, and that keypoint sits on the face, not on the mid-plane: the plane
/// through it would mirror the face onto itself. So the plane is turned about the axis to be
/// parallel to the observed face (the area-weighted normal of the faces within
/// [`FACE_NORMAL_MAX_RAD`] of the keypoint plane's normal), which keeps it through the axis,
/// where a symmetric appendage's mid-plane is. Returns (triangles added, note).
pub(super) fn reflect_about_axis(
    assembler: &mut Assembler,
    appendage: &[[Point3; 3]],
    keypoints: &Keypoints3d,
    symmetry: &Symmetry,
    axis: &RevolutionAxis,
) -> (usize, String) {
    let d = axis.direction;
    let off_axis = |p: &Point3| {
        let v = p - axis.point;
        v - d * v.dot(&d)
    };
    let Some(radial) = [&symmetry.from, &symmetry.to]
        .iter()
        .filter_map(|k| keypoints.get(*k))
        .map(off_axis)
        .max_by(|a, b| a.norm().total_cmp(&b.norm()))
        .filter(|r| r.norm() > 1e-3)
    else {
        return (
            0,
            "no keypoint of the link off the axis: no mirror plane".into(),
        );
    };
    let keypoint_normal = d.cross(&radial).normalize();
    let side: Vec<&[Point3; 3]> = appendage
        .iter()
        .filter(|t| off_axis(&centroid(t)).dot(&radial) > 0.0)
        .collect();
    let mut face = Vector3::zeros();
    for t in &side {
        let n = (t[1] - t[0]).cross(&(t[2] - t[0]));
        let area2 = n.norm();
        if area2 <= 0.0 {
            continue;
        }
        let n = n / area2;
        let cos = n.dot(&keypoint_normal);
        if cos.abs() >= FACE_NORMAL_MAX_RAD.cos() {
            face += n * cos.signum() * area2;
        }
    }
    let face = face - d * face.dot(&d);
    let (normal, how) = match face.try_normalize(1e-12) {
        Some(f) if f.dot(&keypoint_normal) >= FACE_NORMAL_MAX_RAD.cos() => (
            f,
            format!(
                "turned {:.1}° about the axis to the observed face",
                f.dot(&keypoint_normal).clamp(-1.0, 1.0).acos().to_degrees()
            ),
        ),
        _ => (
            keypoint_normal,
            "through the keypoint (no usable face)".into(),
        ),
    };
    let mirror = |p: &Point3| p - normal * (2.0 * (p - axis.point).dot(&normal));
    let batch: Vec<[Point3; 3]> = side
        .iter()
        .map(|tri| [mirror(&tri[0]), mirror(&tri[2]), mirror(&tri[1])])
        .collect();
    let added = assembler.offer(&batch);
    (
        added,
        format!(
            "plane through the fitted axis, {how}; {} of {} off-profile triangles reflected",
            batch.len(),
            appendage.len()
        ),
    )
}

fn centroid(t: &[Point3; 3]) -> Point3 {
    Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0)
}

/// Adds the reflection of the observed triangles nearest the link; returns (triangles
/// added, note).
pub(super) fn reflect(
    assembler: &mut Assembler,
    observed: &TriMesh,
    object_points: &[Point3],
    keypoints: &Keypoints3d,
    class: &ClassDef,
    symmetry: &Symmetry,
) -> (usize, String) {
    let Some(link) = class.symmetry_link(symmetry) else {
        return (0, "the symmetry is not on one of the class's links".into());
    };
    let Some(link_index) = class.links.iter().position(|l| l == link) else {
        return (0, "the symmetry is not on one of the class's links".into());
    };
    let frame = match link_frame(class, link, keypoints, Some(object_points)) {
        Ok(frame) => frame,
        Err(e) => return (0, format!("no mirror plane: {e}")),
    };
    let [_, _, normal] = frame.axes();
    let origin = Point3::from(frame.world_from_keypoint.translation.vector);
    let mirror = |p: &Point3| p - normal * (2.0 * (p - origin).dot(&normal));
    let batch: Vec<[Point3; 3]> = observed
        .triangles
        .iter()
        .map(|t| t.map(|v| observed.vertices[v as usize]))
        .filter(|tri| {
            let centroid = Point3::from((tri[0].coords + tri[1].coords + tri[2].coords) / 3.0);
            nearest_link(class, keypoints, &centroid).is_some_and(|(i, _)| i == link_index)
        })
        // A reflection reverses orientation: swapping two corners keeps the normals outward.
        .map(|tri| [mirror(&tri[0]), mirror(&tri[2]), mirror(&tri[1])])
        .collect();
    let offered = batch.len();
    let added = assembler.offer(&batch);
    (
        added,
        format!(
            "plane through {:?} with normal [{:.3}, {:.3}, {:.3}] ({:?}); {offered} observed triangles reflected",
            link.from, normal.x, normal.y, normal.z, frame.basis
        ),
    )
}
