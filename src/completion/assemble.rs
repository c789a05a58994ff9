//! Collects predicted triangles: keeps those that add surface where nothing is yet (observed
//! or predicted), above the support plane and outside observed free space; then samples the
//! completed points with their uncertainty.

use super::{CompletionConfig, FreeSpace};
use crate::geometry::neighbours::PointIndex;
use crate::geometry::variation::surface_variation;
use crate::geometry::{Plane, Point3, PointOrigin, Surface, TriMesh};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rustc_hash::FxHashMap;

/// Most completed points sampled, as for the observed surface (`fusion::extract`).
const MAX_POINTS: usize = 200_000;
/// A predicted vertex this far below the support plane means the prediction went through
/// the table (more than the fused surface's own noise there), metres.
const BELOW_TABLE_TOLERANCE_M: f64 = 0.001;

/// Points on a hash grid whose cell is the covered radius, so "is anything within r" looks at
/// 27 cells.
struct Occupancy {
    radius_m: f64,
    cells: FxHashMap<[i64; 3], Vec<Point3>>,
}

impl Occupancy {
    fn new(radius_m: f64) -> Self {
        Occupancy {
            radius_m,
            cells: FxHashMap::default(),
        }
    }

    fn key(&self, p: &Point3) -> [i64; 3] {
        [
            (p.x / self.radius_m).floor() as i64,
            (p.y / self.radius_m).floor() as i64,
            (p.z / self.radius_m).floor() as i64,
        ]
    }

    fn insert(&mut self, p: Point3) {
        let key = self.key(&p);
        self.cells.entry(key).or_default().push(p);
    }

    fn covered(&self, p: &Point3) -> bool {
        let [x, y, z] = self.key(p);
        let r2 = self.radius_m * self.radius_m;
        // Nearest cells first: a covered point is most often covered from its own cell.
        NEIGHBOUR_CELLS.iter().any(|[dx, dy, dz]| {
            self.cells
                .get(&[x + dx, y + dy, z + dz])
                .is_some_and(|cell| cell.iter().any(|q| (q - p).norm_squared() <= r2))
        })
    }
}

/// The 27 cells around a cell, ordered by distance: itself, its faces, edges, corners.
const NEIGHBOUR_CELLS: [[i64; 3]; 27] = {
    let mut cells = [[0i64; 3]; 27];
    let mut n = 0;
    let mut rank = 0;
    while rank <= 3 {
        let mut i = 0;
        while i < 27 {
            let d = [i as i64 / 9 - 1, (i as i64 / 3) % 3 - 1, i as i64 % 3 - 1];
            if d[0].abs() + d[1].abs() + d[2].abs() == rank {
                cells[n] = d;
                n += 1;
            }
            i += 1;
        }
        rank += 1;
    }
    cells
};

/// The growing completed mesh.
pub(super) struct Assembler<'a> {
    occupancy: Occupancy,
    support: Option<&'a Plane>,
    free_space: Option<&'a dyn FreeSpace>,
    vertices: Vec<Point3>,
    triangles: Vec<[u32; 3]>,
    /// Median edge length of the observed mesh, metres: the scale of "nearby".
    pub edge_m: f64,
}

impl<'a> Assembler<'a> {
    /// Starts with every observed vertex as occupied.
    pub fn new(
        observed: &TriMesh,
        support: Option<&'a Plane>,
        free_space: Option<&'a dyn FreeSpace>,
        config: &CompletionConfig,
    ) -> Self {
        let edge_m = median_edge_m(observed);
        let mut occupancy = Occupancy::new(config.covered_factor * edge_m);
        for v in &observed.vertices {
            occupancy.insert(*v);
        }
        Assembler {
            occupancy,
            support,
            free_space,
            vertices: Vec::new(),
            triangles: Vec::new(),
            edge_m,
        }
    }

    /// The covered radius, metres.
    pub fn covered_radius_m(&self) -> f64 {
        self.occupancy.radius_m
    }

    /// Offers a batch of predicted triangles (outward winding); keeps and returns how many
    /// add surface. The batch is tested against what was there before it, so a copy's own
    /// triangles do not hide each other.
    pub fn offer(&mut self, batch: &[[Point3; 3]]) -> usize {
        let keep: Vec<&[Point3; 3]> = batch
            .iter()
            .filter(|tri| {
                let centroid = Point3::from((tri[0].coords + tri[1].coords + tri[2].coords) / 3.0);
                let finite = || tri.iter().all(|p| p.coords.iter().all(|c| c.is_finite()));
                let above = || {
                    self.support.is_none_or(|plane| {
                        tri.iter()
                            .all(|p| plane.signed_distance_m(p) >= -BELOW_TABLE_TOLERANCE_M)
                    })
                };
                let free = || {
                    self.free_space
                        .is_some_and(|space| space.is_observed_free(&centroid))
                };
                // Cheapest test first: most rotated copies land on surface already there.
                finite() && above() && !self.occupancy.covered(&centroid) && !free()
            })
            .collect();
        for tri in &keep {
            let base = self.vertices.len() as u32;
            self.vertices.extend_from_slice(&tri[..]);
            self.triangles.push([base, base + 1, base + 2]);
            let centroid = Point3::from((tri[0].coords + tri[1].coords + tri[2].coords) / 3.0);
            self.occupancy.insert(centroid);
            for p in tri.iter() {
                self.occupancy.insert(*p);
            }
        }
        keep.len()
    }

    /// Number of completed vertices so far.
    pub fn vertex_count(&self) -> usize {
        self.vertices.len()
    }

    /// The completed vertices added since the count was `start`.
    pub fn vertices_since(&self, start: usize) -> &[Point3] {
        self.vertices.get(start..).unwrap_or(&[])
    }

    /// The completed mesh (unshared vertices: each predicted triangle is its own).
    pub fn into_mesh(self) -> TriMesh {
        TriMesh {
            vertices: self.vertices,
            triangles: self.triangles,
        }
    }
}

/// Median edge length of a mesh, metres (1 mm if it has no usable edge).
fn median_edge_m(mesh: &TriMesh) -> f64 {
    let mut edges: Vec<f64> = mesh
        .triangles
        .iter()
        .filter_map(|t| {
            let a = mesh.vertices.get(t[0] as usize)?;
            let b = mesh.vertices.get(t[1] as usize)?;
            let d = (b - a).norm();
            d.is_finite().then_some(d)
        })
        .filter(|d| *d > 0.0)
        .collect();
    if edges.is_empty() {
        return 0.001;
    }
    let mid = edges.len() / 2;
    let (_, median, _) = edges.select_nth_unstable_by(mid, f64::total_cmp);
    median.max(1e-4)
}

/// `c_i` of a completed point at `distance_m` from observed surface: `0.5 c_max` next to
/// it, growing linearly to `0.9 c_max` at the saturation distance.
pub(super) fn completed_uncertainty_m(distance_m: f64, config: &CompletionConfig) -> f64 {
    let t = (distance_m / config.saturation_distance_m).clamp(0.0, 1.0);
    config.c_max_m * (0.5 + 0.4 * t)
}

/// Points on the completed mesh with normals, `c_i`, `u_i` and the Completed flag.
pub(super) fn sample_completed(
    mesh: &TriMesh,
    observed_points: &[Point3],
    config: &CompletionConfig,
) -> Surface {
    let area = mesh.area_m2();
    if mesh.triangles.is_empty() || area.is_nan() || area <= 0.0 {
        return Surface::default();
    }
    let spacing = config.point_spacing_m;
    let count = ((area / (spacing * spacing)).ceil() as usize).clamp(1, MAX_POINTS);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let samples = mesh.sample_uniform(count, &mut rng);
    let points: Vec<Point3> = samples.iter().map(|s| s.0).collect();
    let normals = samples.iter().map(|s| mesh.triangle_normal(s.1)).collect();
    let observed = PointIndex::new(observed_points);
    let uncertainty_m = points
        .iter()
        .map(|p| {
            let d = observed
                .nearest(p)
                .map_or(config.saturation_distance_m, |h| h.1);
            completed_uncertainty_m(d, config)
        })
        .collect();
    let index = PointIndex::new(&points);
    let variation = surface_variation(&points, &index, config.variation_k);
    let n = points.len();
    Surface {
        points,
        normals,
        uncertainty_m,
        variation,
        origin: vec![PointOrigin::Completed; n],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncertainty_grows_from_half_to_nine_tenths_of_c_max() {
        let config = CompletionConfig::default();
        let c = |d| completed_uncertainty_m(d, &config) / config.c_max_m;
        assert!((c(0.0) - 0.5).abs() < 1e-12);
        assert!((c(0.015) - 0.7).abs() < 1e-12);
        assert!((c(1.0) - 0.9).abs() < 1e-12);
        assert!(c(0.01) < c(0.02));
    }

    #[test]
    fn occupancy_sees_points_within_its_radius_only() {
        let mut occupancy = Occupancy::new(0.003);
        occupancy.insert(Point3::new(0.0101, 0.0, 0.0));
        assert!(occupancy.covered(&Point3::new(0.0125, 0.0, 0.0)));
        assert!(occupancy.covered(&Point3::new(0.0080, 0.0, 0.0)));
        assert!(!occupancy.covered(&Point3::new(0.0135, 0.0, 0.0)));
        assert!(!occupancy.covered(&Point3::new(0.0101, 0.0035, 0.0)));
        // Across a cell corner: found through a corner neighbour.
        assert!(occupancy.covered(&Point3::new(0.0085, -0.0008, -0.0008)));
    }

    #[test]
    fn the_neighbour_cells_are_all_27_nearest_first() {
        let mut sorted = NEIGHBOUR_CELLS.to_vec();
        assert_eq!(sorted[0], [0, 0, 0]);
        let ranks: Vec<i64> = sorted
            .iter()
            .map(|d| d.iter().map(|c| c.abs()).sum())
            .collect();
        assert!(ranks.windows(2).all(|w| w[0] <= w[1]), "{ranks:?}");
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 27);
        assert!(sorted.iter().flatten().all(|c| (-1..=1).contains(c)));
    }
}
