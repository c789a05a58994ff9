//! The volume samples of P4's mass estimate ([`super`]): the completed shape integrated in
//! vertical columns, and shell parts weighed by their surface times their wall. The module
//! header of [`super`] says how and why.

use super::super::support::ClosingMesh;
use crate::geometry::{Plane, Point3, Vector3};
use parry3d_f64::query::Ray;
use parry3d_f64::shape::CompositeShapeRef;

/// Columns the footprint is divided into, about; the cell side is clamped to
/// [`MIN_CELL_M`, `MAX_CELL_M`].
const TARGET_COLUMNS: f64 = 1024.0;
const MIN_CELL_M: f64 = 0.002;
const MAX_CELL_M: f64 = 0.008;

/// How far around a column the lowest seen side is looked for, metres.
const RIM_RADIUS_M: f64 = 0.02;

/// A side seen down to this height above the table rests on it, metres.
const RIM_ON_TABLE_M: f64 = 0.003;

/// Thinnest solid an open-bottomed column is given, metres (a fusion voxel).
const MIN_THICKNESS_M: f64 = 0.002;

/// Tallest solid piece of a column, metres (the fusion's default voxel).
const MAX_PIECE_M: f64 = 0.002;

/// How far below the table plane a column still looks for the object's own bottom face (a
/// closed mesh resting on the table), metres.
const BOTTOM_PROBE_M: f64 = 0.001;

/// Most surface crossings followed down one column.
const MAX_CROSSINGS: usize = 16;

/// A solid piece of the completed shape: the midpoint of a column's interval and its volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VolumeSample {
    /// Midpoint of the interval, world frame.
    pub point: Point3,
    /// Volume, m³.
    pub volume_m3: f64,
}

/// The completed shape as solid column pieces.
pub fn volume_samples(mesh: &ClosingMesh, table: &Plane) -> Vec<VolumeSample> {
    let up = table.normal.into_inner();
    let (e1, e2) = horizontal_basis(&up);
    let vertices = mesh.observed.vertices();
    if vertices.is_empty() {
        return Vec::new();
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let mut top_m = f64::NEG_INFINITY;
    for v in vertices {
        let uv = [v.coords.dot(&e1), v.coords.dot(&e2)];
        for k in 0..2 {
            lo[k] = lo[k].min(uv[k]);
            hi[k] = hi[k].max(uv[k]);
        }
        top_m = top_m.max(table.signed_distance_m(v));
    }
    if top_m <= 0.0 {
        return Vec::new();
    }
    let area_m2 = (hi[0] - lo[0]) * (hi[1] - lo[1]);
    let cell_m = (area_m2 / TARGET_COLUMNS)
        .sqrt()
        .clamp(MIN_CELL_M, MAX_CELL_M);
    let cells = |k: usize| (((hi[k] - lo[k]) / cell_m).ceil() as usize).max(1);
    let (nu, nv) = (cells(0), cells(1));
    // A point of the table plane, from which column origins are offset.
    let on_table = Point3::from(up * -table.offset_m);
    let start_m = top_m + 0.01;
    // The lowest observed surface over each cell: how far down the sides were seen.
    let cell_of = |x: f64, k: usize, n: usize| (((x - lo[k]) / cell_m) as usize).min(n - 1);
    let mut seen_low_m = vec![f64::INFINITY; nu * nv];
    let mut mark = |p: &Point3| {
        let (iu, iv) = (
            cell_of(p.coords.dot(&e1), 0, nu),
            cell_of(p.coords.dot(&e2), 1, nv),
        );
        let h = table.signed_distance_m(p).max(0.0);
        seen_low_m[iu * nv + iv] = seen_low_m[iu * nv + iv].min(h);
    };
    // Along every edge, not only at the vertices: a coarse mesh's side faces reach down
    // between vertices centimetres apart.
    for tri in mesh.observed.indices() {
        for k in 0..3 {
            let (a, b) = (
                vertices[tri[k] as usize],
                vertices[tri[(k + 1) % 3] as usize],
            );
            let steps = ((b - a).norm() / (cell_m / 2.0)).ceil().max(1.0) as usize;
            for i in 0..=steps {
                mark(&(a + (b - a) * (i as f64 / steps as f64)));
            }
        }
    }
    let reach = (RIM_RADIUS_M / cell_m).ceil() as usize;
    let local_low_m = |iu: usize, iv: usize| {
        let mut low = f64::INFINITY;
        for a in iu.saturating_sub(reach)..(iu + reach + 1).min(nu) {
            for b in iv.saturating_sub(reach)..(iv + reach + 1).min(nv) {
                low = low.min(seen_low_m[a * nv + b]);
            }
        }
        low
    };
    let mut samples = Vec::new();
    for iu in 0..nu {
        for iv in 0..nv {
            let u = lo[0] + (iu as f64 + 0.5) * cell_m;
            let v = lo[1] + (iv as f64 + 0.5) * cell_m;
            let foot = on_table
                + e1 * (u - on_table.coords.dot(&e1))
                + e2 * (v - on_table.coords.dot(&e2));
            for (low_m, high_m, open_bottom) in column_intervals(mesh, &foot, &up, start_m) {
                // Nothing was seen under an open bottom: the part reaches down as far as
                // its sides were seen nearby, not to the table (a blade or a handle lying
                // raised on its ends), and is at least a voxel thick.
                let low_m = if open_bottom {
                    let rim_m = local_low_m(iu, iv);
                    if rim_m <= RIM_ON_TABLE_M {
                        low_m
                    } else {
                        rim_m.min(high_m - MIN_THICKNESS_M).max(low_m)
                    }
                } else {
                    low_m
                };
                if high_m <= low_m {
                    continue;
                }
                // Pieces no taller than the fusion's voxels, so that the ones in space a
                // camera saw through can be carved away (`PlanningScene::carve_free_space`).
                let pieces = ((high_m - low_m) / MAX_PIECE_M).ceil().max(1.0);
                let piece_m = (high_m - low_m) / pieces;
                for k in 0..pieces as usize {
                    samples.push(VolumeSample {
                        point: foot + up * (low_m + (k as f64 + 0.5) * piece_m),
                        volume_m3: cell_m * cell_m * piece_m,
                    });
                }
            }
        }
    }
    samples
}

/// A shell's two seen sides closer than this many wall thicknesses are one wall seen from
/// both sides; farther apart, a side is a wall of the class's thickness seen from one.
const TWO_SIDED_REACH: f64 = 2.0;

/// How far behind a triangle the inward ray starts, metres (off its own plane).
const SHELL_RAY_START_M: f64 = 1e-4;

/// The solid of the shell parts: each triangle of the observed and the completed mesh
/// whose part is a shell (`thickness_at` its centroid gives its wall thickness t) stands
/// for the wall behind it. Where a ray inward meets the wall's other side within
/// [`TWO_SIDED_REACH`]·t, both sides were seen and each weighs half the wall between them;
/// otherwise it weighs t (a cup seen from outside only, a plate lying on the table).
///
/// A shell's columns overcount what a camera cannot see inside (a bowl seen from above is
/// filled to the table) and undercount what it cannot see into (the bottom of a deep cup),
/// while its surface is what the fusion and the completion recover best.
pub fn shell_samples(
    mesh: &ClosingMesh,
    thickness_at: impl Fn(&Point3) -> Option<f64>,
) -> Vec<VolumeSample> {
    let surfaces: Vec<&parry3d_f64::shape::TriMesh> = std::iter::once(&mesh.observed)
        .chain(mesh.completed.iter())
        .collect();
    let mut samples = Vec::new();
    for part in &surfaces {
        for i in 0..part.indices().len() {
            let tri = part.triangle(i as u32);
            let Some(normal) = tri.normal().map(|n| n.into_inner()) else {
                continue;
            };
            let centroid = tri.center();
            let Some(wall_m) = thickness_at(&centroid) else {
                continue;
            };
            let area_m2 = tri.area();
            let inward = -normal;
            let ray = Ray::new(centroid + inward * SHELL_RAY_START_M, inward);
            let reach_m = TWO_SIDED_REACH * wall_m;
            let other_side_m = surfaces
                .iter()
                .filter_map(|m| {
                    CompositeShapeRef(*m)
                        .cast_local_ray_and_get_normal(&ray, reach_m, false)
                        .map(|(_, h)| h.time_of_impact + SHELL_RAY_START_M)
                })
                .min_by(f64::total_cmp);
            let (depth_m, share) = match other_side_m {
                Some(d) => (d, 0.5),
                None => (wall_m, 1.0),
            };
            samples.push(VolumeSample {
                point: centroid + inward * (depth_m / 2.0),
                volume_m3: area_m2 * depth_m * share,
            });
        }
    }
    samples
}

/// Solid intervals (low, high heights above the table, open bottom) of the column over
/// `foot`; an open bottom is an interval still inside the shape when it reached the table.
fn column_intervals(
    mesh: &ClosingMesh,
    foot: &Point3,
    up: &Vector3,
    start_m: f64,
) -> Vec<(f64, f64, bool)> {
    let down = -up;
    let mut intervals: Vec<(f64, f64, bool)> = Vec::new();
    let mut height_m = start_m;
    let mut entered_at: Option<f64> = None;
    for _ in 0..MAX_CROSSINGS {
        if height_m <= 0.0 {
            break;
        }
        let ray = Ray::new(foot + up * height_m, down);
        let hit = mesh
            .parts()
            .filter_map(|(part, _)| {
                let (t, h) = CompositeShapeRef(part).cast_local_ray_and_get_normal(
                    &ray,
                    height_m + BOTTOM_PROBE_M,
                    false,
                )?;
                let n = part.triangle(t).normal().map(|n| n.into_inner())?;
                Some((h.time_of_impact, n.dot(&down) < 0.0))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((toi_m, entering)) = hit else {
            break;
        };
        let at_m = height_m - toi_m;
        match (entering, entered_at) {
            (true, None) => entered_at = Some(at_m),
            (false, Some(top)) => {
                intervals.push((at_m.max(0.0), top, false));
                entered_at = None;
            }
            // Two entries in a row (an inner shell) or an exit never entered (a hole in
            // the top): keep the outermost reading.
            _ => {}
        }
        height_m = at_m - 1e-6;
    }
    if let Some(top) = entered_at {
        intervals.push((0.0, top, true));
    }
    intervals.retain(|(low, high, _)| high > low);
    intervals
}

fn horizontal_basis(up: &Vector3) -> (Vector3, Vector3) {
    let seed = if up.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = (seed - up * up.dot(&seed)).normalize();
    (e1, up.cross(&e1))
}
