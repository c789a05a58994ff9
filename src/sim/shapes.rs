//! Closed, outward-wound solids built from stacks of rings: surfaces of revolution (cup
//! bodies, screwdriver handles, spoon bowls), tubes swept along a path (cup handles, tool
//! handles) and extruded polygons (hammer heads, dustpan walls). Every solid carries a part
//! index per triangle.
//!
//! A stack is a sequence of rings, each a closed loop of `n` points or a single pole;
//! consecutive rings are stitched into quads (or fans at a pole). If the loops turn
//! counter-clockwise about the stack's direction of travel, the winding faces outward.

use crate::geometry::{Point3, TriMesh, Vector3};

/// One ring of a stack.
#[derive(Debug, Clone)]
pub(super) enum Ring {
    /// A closing point (the centre of a cap, or the axis of a surface of revolution).
    Pole(Point3),
    /// A loop of points, counter-clockwise about the direction of travel.
    Loop(Vec<Point3>),
}

/// A solid with a part index per triangle.
#[derive(Debug, Clone, Default)]
pub(super) struct Solid {
    pub mesh: TriMesh,
    pub labels: Vec<u16>,
}

/// Stitches rings into a closed solid; `band_labels[i]` labels the band between ring `i`
/// and ring `i + 1`. The first and last rings must be poles, every loop the same length.
pub(super) fn stitch(rings: &[Ring], band_labels: &[u16]) -> Solid {
    debug_assert_eq!(band_labels.len() + 1, rings.len());
    let mut vertices = Vec::new();
    let mut starts = Vec::with_capacity(rings.len());
    for ring in rings {
        starts.push(vertices.len() as u32);
        match ring {
            Ring::Pole(p) => vertices.push(*p),
            Ring::Loop(points) => vertices.extend_from_slice(points),
        }
    }
    let n = rings
        .iter()
        .find_map(|r| match r {
            Ring::Loop(p) => Some(p.len() as u32),
            Ring::Pole(_) => None,
        })
        .unwrap_or(0);
    let mut triangles = Vec::new();
    let mut labels = Vec::new();
    for i in 0..rings.len() - 1 {
        let (a0, b0) = (starts[i], starts[i + 1]);
        for j in 0..n {
            let k = (j + 1) % n;
            match (&rings[i], &rings[i + 1]) {
                (Ring::Loop(_), Ring::Loop(_)) => {
                    triangles.push([a0 + j, a0 + k, b0 + k]);
                    triangles.push([a0 + j, b0 + k, b0 + j]);
                    labels.extend([band_labels[i]; 2]);
                }
                (Ring::Pole(_), Ring::Loop(_)) => {
                    triangles.push([a0, b0 + k, b0 + j]);
                    labels.push(band_labels[i]);
                }
                (Ring::Loop(_), Ring::Pole(_)) => {
                    triangles.push([a0 + j, a0 + k, b0]);
                    labels.push(band_labels[i]);
                }
                (Ring::Pole(_), Ring::Pole(_)) => {}
            }
        }
    }
    Solid {
        mesh: TriMesh {
            vertices,
            triangles,
        },
        labels,
    }
}

/// A surface of revolution about the z axis. `profile` lists `(radius, z, label)` from the
/// bottom pole (radius 0) to the top pole (radius 0), counter-clockwise in the (r, z)
/// half-plane (out along the bottom, up the outside, back in at the top); each point's
/// label applies to the band that ends at it. Long edges are split to `max_edge_m`.
pub(super) fn lathe(profile: &[(f64, f64, u16)], segments: usize, max_edge_m: f64) -> Solid {
    let fine = subdivide(profile, max_edge_m);
    let rings: Vec<Ring> = fine
        .iter()
        .map(|&(r, z, _)| {
            if r <= 0.0 {
                Ring::Pole(Point3::new(0.0, 0.0, z))
            } else {
                Ring::Loop(circle(segments, |c, s| Point3::new(r * c, r * s, z)))
            }
        })
        .collect();
    let labels: Vec<u16> = fine[1..].iter().map(|p| p.2).collect();
    stitch(&rings, &labels)
}

/// Splits every profile edge longer than `max_edge_m` into equal pieces.
fn subdivide(profile: &[(f64, f64, u16)], max_edge_m: f64) -> Vec<(f64, f64, u16)> {
    let mut out = vec![profile[0]];
    for pair in profile.windows(2) {
        let ((r0, z0, _), (r1, z1, label)) = (pair[0], pair[1]);
        let length = ((r1 - r0).powi(2) + (z1 - z0).powi(2)).sqrt();
        let pieces = (length / max_edge_m).ceil().max(1.0) as usize;
        for p in 1..=pieces {
            let t = p as f64 / pieces as f64;
            out.push((r0 + (r1 - r0) * t, z0 + (z1 - z0) * t, label));
        }
    }
    out
}

fn circle(segments: usize, point: impl Fn(f64, f64) -> Point3) -> Vec<Point3> {
    (0..segments)
        .map(|j| {
            let phi = std::f64::consts::TAU * j as f64 / segments as f64;
            point(phi.cos(), phi.sin())
        })
        .collect()
}

/// A tube swept along a polyline with an elliptical cross-section and flat end caps.
/// `half_axes[i] = (a, b)`: `b` is the half-height along `up` (made perpendicular to the
/// path), `a` the half-width across it. `up` must never be parallel to the path.
pub(super) fn sweep(
    path: &[Point3],
    half_axes: &[(f64, f64)],
    up: Vector3,
    segments: usize,
    label: u16,
) -> Solid {
    let mut rings = vec![Ring::Pole(path[0])];
    for (i, p) in path.iter().enumerate() {
        let tangent = if i == 0 {
            path[1] - path[0]
        } else if i == path.len() - 1 {
            path[i] - path[i - 1]
        } else {
            path[i + 1] - path[i - 1]
        }
        .normalize();
        // n × b = tangent keeps the loop counter-clockwise about the direction of travel.
        let b = (up - tangent * up.dot(&tangent)).normalize();
        let n = b.cross(&tangent);
        let (ha, hb) = half_axes[i];
        rings.push(Ring::Loop(circle(segments, |c, s| {
            p + n * (ha * c) + b * (hb * s)
        })));
    }
    rings.push(Ring::Pole(path[path.len() - 1]));
    let labels = vec![label; rings.len() - 1];
    stitch(&rings, &labels)
}

/// A convex polygon in the x-z plane, listed counter-clockwise with x to the right and z
/// up, extruded along y from `y0` to `y1 > y0`. Convex because the caps are fans from the
/// centroid.
pub(super) fn extrude_y(polygon_xz: &[(f64, f64)], y0: f64, y1: f64, label: u16) -> Solid {
    let centroid = polygon_xz
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, z)| (a + x, b + z));
    let k = polygon_xz.len() as f64;
    let (cx, cz) = (centroid.0 / k, centroid.1 / k);
    // Loops must turn counter-clockwise about the travel direction +y; in (x, z) seen from
    // +y that is clockwise, so walk the polygon backwards.
    let ring = |y: f64| {
        Ring::Loop(
            polygon_xz
                .iter()
                .rev()
                .map(|&(x, z)| Point3::new(x, y, z))
                .collect(),
        )
    };
    // Side faces are split every ≤ 4 mm along y so no triangle is much longer than the
    // object's other features (sampling and nearest-part lookups stay local).
    let pieces = ((y1 - y0) / 0.004).ceil().max(1.0) as usize;
    let mut rings = vec![Ring::Pole(Point3::new(cx, y0, cz))];
    rings.extend((0..=pieces).map(|i| ring(y0 + (y1 - y0) * i as f64 / pieces as f64)));
    rings.push(Ring::Pole(Point3::new(cx, y1, cz)));
    let labels = vec![label; rings.len() - 1];
    stitch(&rings, &labels)
}

/// An axis-aligned box `[min, max]`.
pub(super) fn cuboid(min: Point3, max: Point3, label: u16) -> Solid {
    let square = [
        (min.x, min.z),
        (max.x, min.z),
        (max.x, max.z),
        (min.x, max.z),
    ];
    extrude_y(&square, min.y, max.y, label)
}

/// Many solids gathered into one mesh (vertices are not merged across solids, so each
/// stays a closed component).
#[derive(Debug, Default)]
pub(super) struct Assembly {
    pub mesh: TriMesh,
    pub labels: Vec<u16>,
}

impl Assembly {
    /// Adds a solid.
    pub fn add(&mut self, solid: Solid) {
        self.mesh.append(&solid.mesh);
        self.labels.extend(solid.labels);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_are_closed_with_analytic_volumes() {
        let cyl = lathe(
            &[(0.0, 0.0, 0), (0.02, 0.0, 0), (0.02, 0.1, 1), (0.0, 0.1, 2)],
            256,
            0.01,
        );
        assert!(cyl.mesh.is_closed());
        assert_eq!(cyl.labels.len(), cyl.mesh.triangles.len());
        let v = std::f64::consts::PI * 0.02f64.powi(2) * 0.1;
        assert!((cyl.mesh.signed_volume_m3() / v - 1.0).abs() < 1e-3);

        let b = cuboid(Point3::new(0.0, 0.0, 0.0), Point3::new(0.1, 0.2, 0.3), 0);
        assert!(b.mesh.is_closed());
        assert!((b.mesh.signed_volume_m3() - 0.006).abs() < 1e-12);

        let path: Vec<Point3> = (0..5)
            .map(|i| Point3::new(0.02 * i as f64, 0.0, 0.01))
            .collect();
        let tube = sweep(&path, &[(0.01, 0.005); 5], Vector3::z(), 256, 0);
        assert!(tube.mesh.is_closed());
        let v = std::f64::consts::PI * 0.01 * 0.005 * 0.08;
        assert!((tube.mesh.signed_volume_m3() / v - 1.0).abs() < 1e-3);
        let (lo, hi) = tube.mesh.bounds().unwrap();
        assert!((hi.z - 0.015).abs() < 1e-9 && (lo.y + 0.01).abs() < 1e-9);
    }
}
