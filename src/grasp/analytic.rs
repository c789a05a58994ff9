//! Analytic objects (boxes and cylinders standing on the table) with their exact meshes and
//! sampled surfaces: known geometry for the planner's tests and benchmarks, where the right
//! contacts and widths can be worked out by hand.

use crate::geometry::{Point3, Surface, TriMesh, Vector3};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A closed box with outward winding: `size_m` along x, y, z, standing on z = 0, centred on
/// `centre_xy_m`.
pub fn box_on_table(size_m: [f64; 3], centre_xy_m: [f64; 2]) -> TriMesh {
    let [sx, sy, sz] = size_m;
    let (cx, cy) = (centre_xy_m[0], centre_xy_m[1]);
    let mut vertices = Vec::with_capacity(8);
    for k in 0..8 {
        vertices.push(Point3::new(
            cx + if k & 1 == 0 { -sx / 2.0 } else { sx / 2.0 },
            cy + if k & 2 == 0 { -sy / 2.0 } else { sy / 2.0 },
            if k & 4 == 0 { 0.0 } else { sz },
        ));
    }
    // Quads as (a, b, c, d) counter-clockwise seen from outside.
    let quads = [
        [0, 2, 3, 1], // bottom (−z)
        [4, 5, 7, 6], // top (+z)
        [0, 1, 5, 4], // −y
        [2, 6, 7, 3], // +y
        [0, 4, 6, 2], // −x
        [1, 3, 7, 5], // +x
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh {
        vertices,
        triangles,
    }
}

/// A closed vertical cylinder of `radius_m` and `height_m` on z = 0 at the origin, with
/// `segments` facets around.
pub fn cylinder_on_table(radius_m: f64, height_m: f64, segments: u32) -> TriMesh {
    let n = segments.max(3);
    let mut vertices = Vec::with_capacity(2 * n as usize + 2);
    for k in 0..n {
        let a = std::f64::consts::TAU * k as f64 / n as f64;
        vertices.push(Point3::new(radius_m * a.cos(), radius_m * a.sin(), 0.0));
        vertices.push(Point3::new(
            radius_m * a.cos(),
            radius_m * a.sin(),
            height_m,
        ));
    }
    let bottom = 2 * n;
    let top = 2 * n + 1;
    vertices.push(Point3::new(0.0, 0.0, 0.0));
    vertices.push(Point3::new(0.0, 0.0, height_m));
    let mut triangles = Vec::with_capacity(4 * n as usize);
    for k in 0..n {
        let (b0, t0) = (2 * k, 2 * k + 1);
        let (b1, t1) = (2 * ((k + 1) % n), 2 * ((k + 1) % n) + 1);
        triangles.push([b0, b1, t1]);
        triangles.push([b0, t1, t0]);
        triangles.push([bottom, b1, b0]);
        triangles.push([top, t0, t1]);
    }
    TriMesh {
        vertices,
        triangles,
    }
}

/// `count` points sampled uniformly on `mesh` (seeded), with the triangles' normals, a
/// uniform uncertainty `sigma_m` and zero variation (the faces are flat).
pub fn sampled_surface(mesh: &TriMesh, count: usize, sigma_m: f64, seed: u64) -> Surface {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let samples = mesh.sample_uniform(count, &mut rng);
    let normals: Vec<Vector3> = samples
        .iter()
        .map(|&(_, t)| mesh.triangle_normal(t))
        .collect();
    let n = normals.len();
    Surface::observed(
        samples.iter().map(|&(p, _)| p).collect(),
        normals,
        vec![sigma_m; n],
        vec![0.0; n],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_are_closed_with_the_right_volume() {
        let b = box_on_table([0.04, 0.06, 0.1], [0.0, 0.0]);
        assert!(b.is_closed());
        assert!((b.signed_volume_m3() - 0.04 * 0.06 * 0.1).abs() < 1e-12);
        let c = cylinder_on_table(0.03, 0.1, 64);
        assert!(c.is_closed());
        let prism = 0.5 * 64.0 * 0.03f64.powi(2) * (std::f64::consts::TAU / 64.0).sin() * 0.1;
        assert!((c.signed_volume_m3() - prism).abs() < 1e-12);
    }
}
