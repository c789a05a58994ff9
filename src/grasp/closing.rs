//! Finger closing (sec. III-D): both pads move inward along the TCP's y axis from the full
//! opening until each touches the mesh (the table-completed reconstruction, see
//! `support`). Pad rays that meet a surface from behind tell an object wider than the
//! opening from an open mesh.

use super::gripper::Gripper;
use super::support::ClosingMesh;
use super::unknown::UnknownProbe;
use crate::geometry::{Isometry3, Point3, Vector3};
use nalgebra::Translation3;
use parry3d_f64::query::Ray;
use parry3d_f64::shape::CompositeShapeRef;

/// Smallest gap between the pads that still counts as a second contact, metres. Below it the
/// second "contact" is the first surface seen from behind through an open mesh.
const MIN_CONTACT_GAP_M: f64 = 0.002;

/// Why closing failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloseFailure {
    /// A finger swept its whole travel without touching the mesh.
    NoContact,
    /// The object is wider than the opening along the closing axis (a pad started inside
    /// it, or no room for clearance).
    TooWide,
    /// The contacts are closer than the gripper's smallest opening.
    TooNarrow,
}

/// A closed grasp: the TCP re-centred between the contacts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosedGrasp {
    /// TCP pose with its origin midway between the pads along y.
    pub world_from_tcp: Isometry3,
    /// Distance between the pads at contact, metres.
    pub contact_width_m: f64,
    /// Opening before closing: contact width plus clearance on each side, capped by the
    /// gripper's range, metres.
    pub opening_m: f64,
    /// Contact points of the +y and −y fingers, world frame.
    pub contact_points: [Point3; 2],
    /// Whether each contact is on observed surface (not a wall of the table completion),
    /// same order.
    pub contacts_observed: [bool; 2],
    /// Outward normal of the triangle each pad touched, same order.
    pub touched_normals: [Vector3; 2],
}

/// Width of the object along `y` at `point`, metres: the distance from `point` back to the
/// first outside surface a finger moving along +y from the full opening (`travel_m` behind
/// `point`) meets, among the parts the fingers close on (`known_space` as in
/// `ClosingMesh::closing_parts`: the completed back of a single view is where that finger
/// lands).
pub(crate) fn first_front_hit_width(
    mesh: &ClosingMesh,
    known_space: bool,
    point: &Point3,
    y: &Vector3,
    travel_m: f64,
) -> Result<f64, CloseFailure> {
    let start = point - y * travel_m;
    // Cast past `point` so that a pad starting inside the object (object wider than the
    // travel) is recognised: it meets the surface at `point` from behind.
    match first_hit(mesh, known_space, &start, y, travel_m + MIN_CONTACT_GAP_M) {
        Some(Hit {
            toi_m, front: true, ..
        }) if toi_m <= travel_m - MIN_CONTACT_GAP_M => Ok(travel_m - toi_m),
        // The only surface across the whole opening is the back of the sampled point's own
        // wall: nothing of the object's far side lies within the opening, so the object is
        // wider than the hand along this axis (a mug 78 mm across in an 80 mm hand).
        Some(Hit {
            toi_m,
            front: false,
            ..
        }) if toi_m >= travel_m - MIN_CONTACT_GAP_M => Err(CloseFailure::TooWide),
        Some(Hit { front: false, .. }) => Err(inside_or_open(mesh, known_space, &start, y)),
        _ => Err(CloseFailure::NoContact),
    }
}

/// How far back a ray looks to tell "the pad starts inside the object" from "the mesh is
/// open here", metres (larger than any graspable object).
const INSIDE_PROBE_M: f64 = 0.5;

/// A pad ray from `origin` along `dir` met a surface from behind. If the ray the other way
/// also leaves through a surface from behind, `origin` is inside the object: the object is
/// wider than the travel. Otherwise the mesh is open there (an unobserved side) and the pad
/// simply found no contact.
fn inside_or_open(
    mesh: &ClosingMesh,
    known_space: bool,
    origin: &Point3,
    dir: &Vector3,
) -> CloseFailure {
    match first_hit(mesh, known_space, origin, &-dir, INSIDE_PROBE_M) {
        Some(Hit { front: false, .. }) => CloseFailure::TooWide,
        _ => CloseFailure::NoContact,
    }
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    toi_m: f64,
    /// Outward normal of the triangle hit.
    normal: Vector3,
    /// True when the ray met a wall of the table completion or possibly-solid unknown
    /// space, not a surface that was observed or completed.
    on_wall: bool,
    /// True when the ray met the outside of the surface (triangle normal against the ray).
    front: bool,
}

/// The first surface the ray meets among `mesh`'s closing parts (see
/// `ClosingMesh::closing_parts` for `known_space`).
fn first_hit(
    mesh: &ClosingMesh,
    known_space: bool,
    origin: &Point3,
    dir: &Vector3,
    max_m: f64,
) -> Option<Hit> {
    if max_m <= 0.0 {
        return None;
    }
    let ray = Ray::new(*origin, *dir);
    mesh.closing_parts(known_space)
        .filter_map(|(part, on_wall)| {
            let (triangle, hit) =
                CompositeShapeRef(part).cast_local_ray_and_get_normal(&ray, max_m, false)?;
            let normal = part
                .triangle(triangle)
                .normal()
                .map(|n| n.into_inner())
                .unwrap_or(-dir);
            Some(Hit {
                toi_m: hit.time_of_impact,
                normal,
                front: normal.dot(dir) < 0.0,
                on_wall,
            })
        })
        .min_by(|a, b| a.toi_m.total_cmp(&b.toi_m))
}

/// How much deeper than the first touch another pad ray may touch and still be part of the
/// contact (the pad's rubber), metres.
const PAD_COMPLIANCE_M: f64 = 0.001;

/// One finger's touch: the earliest hit over its pad rays, and the contact patch of every ray
/// that touches within the pad's compliance (1 mm of rubber): (first toi, patch centroid,
/// observed?, normal of a touched triangle), or why there is none. The centroid, not the
/// first ray, is where the pad pushes: on a concave wall (a cup's inside) the pad's edges
/// touch first. The patch is the observed hits when there are any; only when the pad rests
/// on the table completion alone is the contact unobserved.
fn pad_hit(
    mesh: &ClosingMesh,
    unknown: Option<&UnknownProbe<'_>>,
    world_from_tcp: &Isometry3,
    pad_y_m: f64,
    dir_tcp: &Vector3,
    max_m: f64,
    rays: &[(f64, f64)],
) -> Result<(f64, Point3, bool, Vector3), CloseFailure> {
    let dir = world_from_tcp.rotation * dir_tcp;
    let known_space = unknown.is_some();
    // A ray touching later than the earliest touch so far plus the compliance can neither
    // stop the finger nor join its patch, so each ray is cast only that far: the same
    // answer as casting every ray its whole travel, for less BVH traversal.
    let mut limit_m = max_m;
    let mut hits: Vec<(Point3, Hit)> = Vec::with_capacity(rays.len());
    for &(dx, dz) in rays {
        let origin = world_from_tcp * Point3::new(dx, pad_y_m, dz);
        let surface = first_hit(mesh, known_space, &origin, &dir, limit_m);
        // Unknown space that may be solid stops the ray before the surface behind it.
        let blocked = unknown.and_then(|u| {
            u.first_blocked(&origin, &dir, surface.map_or(limit_m, |h| h.toi_m))
                .map(|toi_m| Hit {
                    toi_m,
                    normal: -dir,
                    on_wall: true,
                    front: true,
                })
        });
        if let Some(hit) = blocked.or(surface) {
            limit_m = limit_m.min(hit.toi_m + PAD_COMPLIANCE_M);
            hits.push((origin, hit));
        }
    }
    let Some(&(origin, first)) = hits.iter().min_by(|a, b| a.1.toi_m.total_cmp(&b.1.toi_m)) else {
        return Err(CloseFailure::NoContact);
    };
    if !first.front {
        return Err(inside_or_open(mesh, known_space, &origin, &dir));
    }
    let patch: Vec<&(Point3, Hit)> = hits
        .iter()
        .filter(|(_, h)| h.front && h.toi_m <= first.toi_m + PAD_COMPLIANCE_M)
        .collect();
    let seen: Vec<&(Point3, Hit)> = patch.iter().copied().filter(|(_, h)| !h.on_wall).collect();
    let (touching, observed) = if seen.is_empty() {
        (patch, false)
    } else {
        (seen, true)
    };
    let centroid = touching.iter().fold(Vector3::zeros(), |acc, (o, h)| {
        acc + (o + dir * h.toi_m).coords
    }) / touching.len() as f64;
    Ok((
        first.toi_m,
        Point3::from(centroid),
        observed,
        touching[0].1.normal,
    ))
}

/// Closes both pads from the full opening at `world_from_tcp` until they touch `mesh`, and
/// re-centres the TCP between them. `clearance_m` is the approach gap left on each side in
/// the opening before closing; at least `min_clearance_m` must fit in the opening range.
///
/// The pads' five rays close first. Only where a finger finds nothing with them is the
/// closing repeated with the fingertip's ray added: a part lying flat, lower than the
/// corner rays, is then pinched at the fingertips, and every other grasp is closed as before.
pub fn close_fingers(
    world_from_tcp: &Isometry3,
    mesh: &ClosingMesh,
    unknown: Option<&UnknownProbe<'_>>,
    gripper: &Gripper,
    clearance_m: f64,
    min_clearance_m: f64,
) -> Result<ClosedGrasp, CloseFailure> {
    let pad = gripper.pad_ray_offsets();
    match close_with(
        world_from_tcp,
        mesh,
        unknown,
        gripper,
        clearance_m,
        min_clearance_m,
        &pad,
    ) {
        Err(CloseFailure::NoContact) => close_with(
            world_from_tcp,
            mesh,
            unknown,
            gripper,
            clearance_m,
            min_clearance_m,
            &gripper.fingertip_ray_offsets(),
        ),
        other => other,
    }
}

fn close_with(
    world_from_tcp: &Isometry3,
    mesh: &ClosingMesh,
    unknown: Option<&UnknownProbe<'_>>,
    gripper: &Gripper,
    clearance_m: f64,
    min_clearance_m: f64,
    rays: &[(f64, f64)],
) -> Result<ClosedGrasp, CloseFailure> {
    let full_m = gripper.opening_max_m;
    let (t_plus, c_plus, seen_plus, n_plus) = pad_hit(
        mesh,
        unknown,
        world_from_tcp,
        full_m / 2.0,
        &-Vector3::y(),
        full_m,
        rays,
    )?;
    let (t_minus, c_minus, seen_minus, n_minus) = pad_hit(
        mesh,
        unknown,
        world_from_tcp,
        -full_m / 2.0,
        &Vector3::y(),
        full_m - t_plus - MIN_CONTACT_GAP_M,
        rays,
    )?;
    let contact_width_m = full_m - t_plus - t_minus;
    if contact_width_m < gripper.opening_min_m {
        return Err(CloseFailure::TooNarrow);
    }
    if contact_width_m + 2.0 * min_clearance_m > full_m {
        return Err(CloseFailure::TooWide);
    }
    // Pad positions along the TCP's y after closing; the centre moves to their midpoint.
    let y_plus = full_m / 2.0 - t_plus;
    let y_minus = -full_m / 2.0 + t_minus;
    let shift = world_from_tcp.rotation * Vector3::y() * ((y_plus + y_minus) / 2.0);
    let recentred = Isometry3::from_parts(
        Translation3::from(world_from_tcp.translation.vector + shift),
        world_from_tcp.rotation,
    );
    Ok(ClosedGrasp {
        world_from_tcp: recentred,
        contact_width_m,
        opening_m: (contact_width_m + 2.0 * clearance_m).min(full_m),
        contact_points: [c_plus, c_minus],
        contacts_observed: [seen_plus, seen_minus],
        touched_normals: [n_plus, n_minus],
    })
}
