//! The support plane: each patch where the object touches the table is closed by a base on
//! the plane, facing down.
//!
//! A patch is a cluster of the observed (and revolved) points within the contact band, linked when closer than
//! [`PATCH_LINK_M`], and its base is the cluster's convex hull. One hull over every contact
//! would bridge the gaps under an arched object (a spatula touching the table with its blade
//! and its handle's end) with a base that is not there.

use super::assemble::Assembler;
use crate::geometry::{Plane, Point3, TriMesh, Vector3};
use std::collections::HashMap;

/// Points up to this many covered radii above the plane are touching it.
const CONTACT_BAND_RADII: f64 = 2.0;

/// Contact points closer than this belong to one patch, metres: wide enough to join a cup's
/// base ring seen from a few views, narrower than the gap under an arched handle.
const PATCH_LINK_M: f64 = 0.015;

/// Clusters 2-D points whose grid cells (side `link_m`) touch, 8-connected.
fn patches(points: &[(f64, f64)], link_m: f64) -> Vec<Vec<(f64, f64)>> {
    let key = |p: &(f64, f64)| ((p.0 / link_m).floor() as i64, (p.1 / link_m).floor() as i64);
    let mut cells: HashMap<(i64, i64), Vec<(f64, f64)>> = HashMap::new();
    for p in points {
        cells.entry(key(p)).or_default().push(*p);
    }
    let mut label: HashMap<(i64, i64), usize> = HashMap::new();
    let mut clusters: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut keys: Vec<(i64, i64)> = cells.keys().copied().collect();
    keys.sort_unstable();
    for start in keys {
        if label.contains_key(&start) {
            continue;
        }
        let id = clusters.len();
        clusters.push(Vec::new());
        label.insert(start, id);
        let mut stack = vec![start];
        while let Some((x, y)) = stack.pop() {
            clusters[id].extend_from_slice(&cells[&(x, y)]);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let next = (x + dx, y + dy);
                    if cells.contains_key(&next) && !label.contains_key(&next) {
                        label.insert(next, id);
                        stack.push(next);
                    }
                }
            }
        }
    }
    clusters
}

/// Andrew's monotone chain: the convex hull of 2-D points, counter-clockwise.
fn convex_hull(mut points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * points.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

fn inside_convex(hull: &[(f64, f64)], p: (f64, f64)) -> bool {
    let n = hull.len();
    (0..n).all(|i| {
        let (a, b) = (hull[i], hull[(i + 1) % n]);
        (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0) >= 0.0
    })
}

/// Closes the footprint of `observed` and the `revolved` completion on `plane`; returns
/// (triangles added, note).
pub(super) fn close_base(
    assembler: &mut Assembler,
    observed: &TriMesh,
    revolved: &[Point3],
    plane: &Plane,
) -> (usize, String) {
    let band = CONTACT_BAND_RADII * assembler.covered_radius_m();
    // What a camera saw near the table is a contact, and so is a revolved wall's foot (a
    // cup's base ring from one view). A mirrored underside is not: it lands near the plane
    // wherever the mirror plane is a few millimetres low (under a hammer's raised handle), and
    // a footprint from it put a base up to a centimetre below the true surface.
    let all: Vec<Point3> = observed.vertices.iter().chain(revolved).copied().collect();
    let lowest = all
        .iter()
        .map(|p| plane.signed_distance_m(p))
        .fold(f64::INFINITY, f64::min);
    let n: Vector3 = plane.normal.into_inner();
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = n.cross(&helper).normalize();
    let e2 = n.cross(&e1);
    let origin = Point3::from(n * plane.offset_m);
    let footprint: Vec<(f64, f64)> = all
        .iter()
        .filter(|p| plane.signed_distance_m(p) <= band)
        .map(|p| {
            let v = p - origin;
            (v.dot(&e1), v.dot(&e2))
        })
        .collect();
    if footprint.len() < 3 {
        return (
            0,
            format!(
                "the object does not touch the support plane (lowest point {:.1} mm above it): no base",
                lowest * 1e3
            ),
        );
    }
    let cell = assembler.covered_radius_m();
    let at = |u: f64, v: f64| origin + e1 * u + e2 * v;
    let mut batch = Vec::new();
    let mut hulls = 0;
    for patch in patches(&footprint, PATCH_LINK_M) {
        let hull = convex_hull(patch);
        if hull.len() < 3 {
            continue;
        }
        hulls += 1;
        base_cells(&hull, cell, &at, &mut batch);
    }
    if hulls == 0 {
        return (
            0,
            "the footprint on the support plane is degenerate: no base".into(),
        );
    }
    let offered = batch.len();
    let added = assembler.offer(&batch);
    (
        added,
        format!("{hulls} contact patches closed on the plane ({offered} triangles offered)"),
    )
}

/// Squares of side `cell` that lie wholly inside `hull`, as two triangles each facing into
/// the table.
fn base_cells(
    hull: &[(f64, f64)],
    cell: f64,
    at: &impl Fn(f64, f64) -> Point3,
    batch: &mut Vec<[Point3; 3]>,
) {
    let (min_u, max_u) = hull
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.0), hi.max(p.0))
        });
    let (min_v, max_v) = hull
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1), hi.max(p.1))
        });
    let (nu, nv) = (
        ((max_u - min_u) / cell).ceil() as usize,
        ((max_v - min_v) / cell).ceil() as usize,
    );
    for i in 0..nu {
        for j in 0..nv {
            let (u0, v0) = (min_u + i as f64 * cell, min_v + j as f64 * cell);
            let (u1, v1) = (u0 + cell, v0 + cell);
            if ![(u0, v0), (u1, v0), (u0, v1), (u1, v1)]
                .iter()
                .all(|&c| inside_convex(hull, c))
            {
                continue;
            }
            // e1 × e2 = n, so (00, 11, 10) winds to face -n, into the table.
            batch.push([at(u0, v0), at(u1, v1), at(u1, v0)]);
            batch.push([at(u0, v0), at(u0, v1), at(u1, v1)]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_square_with_inner_points_is_its_corners() {
        let points = vec![
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 1.0),
            (0.0, 1.0),
            (0.5, 0.5),
            (0.2, 0.7),
        ];
        let hull = convex_hull(points);
        assert_eq!(hull.len(), 4);
        assert!(inside_convex(&hull, (0.5, 0.5)));
        assert!(!inside_convex(&hull, (1.5, 0.5)));
    }

    #[test]
    fn contacts_far_apart_are_separate_patches_and_a_ring_is_one() {
        // Two blobs 10 cm apart (a blade and a handle's end).
        let mut points: Vec<(f64, f64)> = (0..20).map(|i| (0.001 * i as f64, 0.0)).collect();
        points.extend((0..20).map(|i| (0.1 + 0.001 * i as f64, 0.002)));
        assert_eq!(patches(&points, PATCH_LINK_M).len(), 2);
        // A ring of radius 3 cm sampled every 5 mm.
        let ring: Vec<(f64, f64)> = (0..38)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 38.0;
                (0.03 * a.cos(), 0.03 * a.sin())
            })
            .collect();
        let rings = patches(&ring, PATCH_LINK_M);
        assert_eq!(rings.len(), 1);
        assert_eq!(rings[0].len(), 38);
    }
}
