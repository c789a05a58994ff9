//! Mirror symmetry about the x–y plane of a link's keypoint frame.

use super::assemble::Assembler;
use crate::geometry::{Point3, TriMesh};
use crate::keypoints::{link_frame, nearest_link, ClassDef, Keypoints3d, Symmetry};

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
