//! From the fused grid to what the planner reads: the marching-cubes mesh, then a uniformly
//! sampled point cloud on it with, per point, the outward normal (a weighted fit of the field
//! around the point, see `normals.rs`; the trilinear gradient, then the face, where the fit
//! has too few voxels), the uncertainty `c_i` (√ of the trilinearly interpolated fused variance) and the
//! surface variation `u_i` (eq. 4) of its k nearest neighbours (`variation.rs`).

use super::grid::PsdfGrid;
use super::marching::march;
use super::space::SpaceMap;
use super::variation::surface_variation_sampled;
use super::FusionError;
use crate::geometry::{Point3, Surface, TriMesh, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Upper bound on the number of sampled surface points, so a huge grid cannot exhaust
/// memory downstream (at 3 mm spacing this is 1.8 m² of surface).
const MAX_POINTS: usize = 200_000;

/// How the surface point cloud is sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtractConfig {
    /// Mean spacing between surface points, metres: `area / spacing²` points are drawn.
    pub point_spacing_m: f64,
    /// Neighbours used for the surface variation `u_i`.
    pub variation_k: usize,
    /// Seed of the area-weighted sampling.
    pub seed: u64,
}

impl Default for ExtractConfig {
    /// 3 mm spacing (finer than a fingertip pad, ≈ 7 k points on a mug) and k = 20: at 3 mm
    /// the 20 neighbours span a disc of ≈ 7 mm radius, the size of a Panda fingertip
    /// contact, and 20 samples keep the covariance's noise on a flat patch small.
    fn default() -> Self {
        ExtractConfig {
            point_spacing_m: 0.003,
            variation_k: 20,
            seed: 0,
        }
    }
}

/// The extracted surface.
#[derive(Debug, Clone, PartialEq)]
pub struct Extraction {
    /// Marching-cubes mesh, world frame, outward winding; closed where observed.
    pub mesh: TriMesh,
    /// Fused standard deviation at each mesh vertex, metres.
    pub vertex_sigma_m: Vec<f64>,
    /// Uniformly sampled points with normals, `c_i` and `u_i`.
    pub surface: Surface,
    /// Known (free or occupied) and unknown space of the grid it came from.
    pub space: SpaceMap,
}

impl PsdfGrid {
    /// Extracts the mesh and the sampled surface. Fails when nothing was observed well
    /// enough to produce a single face, or on a bad configuration.
    pub fn extract(&self, config: &ExtractConfig) -> Result<Extraction, FusionError> {
        let spacing = config.point_spacing_m;
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(FusionError::Config(format!(
                "point_spacing_m = {spacing} must be positive"
            )));
        }
        if config.variation_k < 3 {
            return Err(FusionError::Config(format!(
                "variation_k = {} must be at least 3 (a covariance needs three points)",
                config.variation_k
            )));
        }
        let raw = march(self);
        if raw.triangles.is_empty() {
            return Err(FusionError::EmptySurface(format!(
                "{} frames fused into {} blocks, but no cell with all eight corners observed \
                 crosses the surface",
                self.frames_integrated(),
                self.block_count()
            )));
        }
        let mesh = TriMesh::new(raw.vertices, raw.triangles)
            .map_err(|e| FusionError::EmptySurface(format!("marching cubes mesh: {e}")))?;
        let area = mesh.area_m2();
        let count = ((area / (spacing * spacing)).ceil() as usize).clamp(1, MAX_POINTS);
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let samples = mesh.sample_uniform(count, &mut rng);
        if samples.is_empty() {
            return Err(FusionError::EmptySurface(
                "the extracted mesh has zero area".into(),
            ));
        }
        let per_point: Vec<(Point3, Vector3, f64)> = samples
            .par_iter()
            .map(|&(p, t)| {
                let (gradient, variance) = self.trilinear(&p);
                let face = mesh.triangle_normal(t);
                // A normal against the face means the neighbourhood is too noisy to trust.
                let facing = |n: &Vector3| n.dot(&face) > 0.0;
                let normal = self
                    .fitted_normal(&p)
                    .filter(facing)
                    .or_else(|| gradient.and_then(|g| g.try_normalize(1e-12)).filter(facing))
                    .unwrap_or(face);
                let sigma = match variance {
                    Some(v) => v.max(0.0).sqrt(),
                    None => barycentric_sigma(&mesh, &raw.vertex_sigma_m, t, &p),
                };
                (p, normal, sigma)
            })
            .collect();
        let points: Vec<Point3> = per_point.iter().map(|s| s.0).collect();
        let variation = surface_variation_sampled(&points, config.variation_k, spacing);
        let surface = Surface::observed(
            points,
            per_point.iter().map(|s| s.1).collect(),
            per_point.iter().map(|s| s.2).collect(),
            variation,
        );
        Ok(Extraction {
            mesh,
            vertex_sigma_m: raw.vertex_sigma_m,
            surface,
            space: self.space_map(),
        })
    }

    /// Gradient of the trilinear interpolant of d̄ and the interpolated σ² at `p`; `None`
    /// when a corner of the cell was never observed.
    pub(crate) fn trilinear(&self, p: &Point3) -> (Option<Vector3>, Option<f64>) {
        let v = self.config().voxel_size_m;
        let q = p.coords / v;
        let base = [q.x.floor(), q.y.floor(), q.z.floor()];
        let f = [q.x - base[0], q.y - base[1], q.z - base[2]];
        let g = [base[0] as i32, base[1] as i32, base[2] as i32];
        let mut d = [0.0f64; 8];
        let mut var = [0.0f64; 8];
        for c in 0..8 {
            let o = [(c & 1) as i32, ((c >> 1) & 1) as i32, ((c >> 2) & 1) as i32];
            match self.voxel([g[0] + o[0], g[1] + o[1], g[2] + o[2]]) {
                Some(voxel) if voxel.count > 0 => {
                    d[c] = voxel.mean_m as f64;
                    var[c] = voxel.variance_m2 as f64;
                }
                _ => return (None, None),
            }
        }
        let weight = |c: usize, axis: usize| {
            if (c >> axis) & 1 == 1 {
                f[axis]
            } else {
                1.0 - f[axis]
            }
        };
        let dweight = |c: usize, axis: usize| if (c >> axis) & 1 == 1 { 1.0 } else { -1.0 };
        let mut gradient = Vector3::zeros();
        let mut variance = 0.0;
        for c in 0..8 {
            let w = [weight(c, 0), weight(c, 1), weight(c, 2)];
            variance += w[0] * w[1] * w[2] * var[c];
            gradient.x += dweight(c, 0) * w[1] * w[2] * d[c];
            gradient.y += w[0] * dweight(c, 1) * w[2] * d[c];
            gradient.z += w[0] * w[1] * dweight(c, 2) * d[c];
        }
        (Some(gradient / v), Some(variance))
    }
}

/// σ at `p` interpolated from the vertices of triangle `t`.
fn barycentric_sigma(mesh: &TriMesh, sigma: &[f64], t: usize, p: &Point3) -> f64 {
    let [a, b, c] = mesh.corners(t);
    let tri = mesh.triangles[t];
    let area = |x: &Point3, y: &Point3, z: &Point3| (y - x).cross(&(z - x)).norm();
    let total = area(&a, &b, &c);
    if total <= 0.0 {
        return (sigma[tri[0] as usize] + sigma[tri[1] as usize] + sigma[tri[2] as usize]) / 3.0;
    }
    let wa = area(p, &b, &c) / total;
    let wb = area(&a, p, &c) / total;
    let wc = (1.0 - wa - wb).max(0.0);
    wa * sigma[tri[0] as usize] + wb * sigma[tri[1] as usize] + wc * sigma[tri[2] as usize]
}
