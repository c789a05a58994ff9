//! Collects predicted triangles: keeps those that add surface where nothing is yet (observed
//! or predicted), above the support plane and outside observed free space; then samples the
//! completed points with their uncertainty.

use super::{CompletionConfig, FreeSpace};
use crate::geometry::neighbours::PointIndex;
use crate::geometry::variation::surface_variation;
use crate::geometry::{Plane, Point3, PointOrigin, Surface, TriMesh, Vector3};
use nalgebra::Rotation3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rustc_hash::FxHashMap;

/// Most completed points sampled, as for the observed surface (`fusion::extract`).
const MAX_POINTS: usize = 200_000;
/// A predicted vertex this far below the support plane means the prediction went through
/// the table (more than the fused surface's own noise there), metres.
const BELOW_TABLE_TOLERANCE_M: f64 = 0.001;
/// How far the coverage bitmap's box reaches beyond the observed surface's (and the covered
/// radius), metres; beyond it the hash grid alone answers.
const SURE_BOX_MARGIN_M: f64 = 0.01;

/// Points on a hash grid whose cell is the covered radius, so "is anything within r" looks at
/// 27 cells; in front of it, a dense bitmap ([`SureCover`]) that answers most covered
/// queries with one bit.
struct Occupancy {
    radius_m: f64,
    cells: FxHashMap<[i64; 3], Vec<Point3>>,
    sure: Option<SureCover>,
}

impl Occupancy {
    fn new(radius_m: f64) -> Self {
        Occupancy {
            radius_m,
            cells: FxHashMap::default(),
            sure: None,
        }
    }

    /// With the bitmap of [`SureCover`] over the box `lo`–`hi` (where most queries fall).
    fn with_sure_box(radius_m: f64, lo: Point3, hi: Point3) -> Self {
        Occupancy {
            sure: SureCover::new(radius_m, lo, hi),
            ..Occupancy::new(radius_m)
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
        if let Some(sure) = &mut self.sure {
            sure.insert(&p);
        }
    }

    #[cfg(test)]
    fn covered(&self, p: &Point3) -> bool {
        self.surely_covered(p) || self.covered_by_points(p)
    }

    /// True when the bitmap proves `p` covered (false says nothing).
    fn surely_covered(&self, p: &Point3) -> bool {
        self.sure.as_ref().is_some_and(|sure| sure.covered(p))
    }

    /// The exact test on the hash grid's points.
    fn covered_by_points(&self, p: &Point3) -> bool {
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

/// Most cells of a [`SureCover`] bitmap (8 MB of bits); a larger box goes without one.
const MAX_SURE_CELLS: usize = 1 << 26;

/// A dense bitmap of cells a quarter of the covered radius wide, over a box: a cell's bit is
/// set once an inserted point lies in a cell close enough that every point of the one cell
/// is within the radius of every point of the other. A set bit therefore proves "covered"
/// (the hash grid would find that point); a clear bit proves nothing and the exact test
/// runs. The answers are exactly the hash grid's, most of them from one bit.
struct SureCover {
    lo: Point3,
    inv_cell_m: f64,
    dims: [usize; 3],
    bits: Vec<u64>,
    /// [`SURE_OFFSETS`] as steps in `bits`' linear index.
    linear_offsets: [isize; 57],
}

/// Cell offsets d with Σ (|d_i| + 1)² < 16: two points in cells this far apart (cell side
/// r / 4) are less than r apart, with room to spare for rounding in the cell index.
const SURE_OFFSETS: [[i64; 3]; 57] = {
    let mut offsets = [[0i64; 3]; 57];
    let mut n = 0;
    let mut i = 0;
    while i < 125 {
        let d = [i / 25 - 2, (i / 5) % 5 - 2, i % 5 - 2];
        if reach(d[0]) + reach(d[1]) + reach(d[2]) < 16 {
            offsets[n] = d;
            n += 1;
        }
        i += 1;
    }
    offsets
};

/// (|c| + 1)²: how far, in squared cell sides, two points can be along an axis on which
/// their cells are `c` apart.
const fn reach(c: i64) -> i64 {
    (c.abs() + 1) * (c.abs() + 1)
}

impl SureCover {
    /// `None` when the box is empty, not finite or would need more than
    /// [`MAX_SURE_CELLS`] cells.
    fn new(radius_m: f64, lo: Point3, hi: Point3) -> Option<Self> {
        let inv_cell_m = 4.0 / radius_m;
        let mut dims = [0usize; 3];
        for a in 0..3 {
            let span = (hi[a] - lo[a]) * inv_cell_m;
            if !(span.is_finite() && span >= 0.0 && span < MAX_SURE_CELLS as f64) {
                return None;
            }
            dims[a] = span as usize + 1;
        }
        let cells = dims[0].checked_mul(dims[1])?.checked_mul(dims[2])?;
        if cells > MAX_SURE_CELLS || !inv_cell_m.is_finite() {
            return None;
        }
        let (sy, sz) = (dims[1] * dims[2], dims[2]);
        let linear_offsets = SURE_OFFSETS.map(|[dx, dy, dz]| {
            dx as isize * sy as isize + dy as isize * sz as isize + dz as isize
        });
        Some(SureCover {
            lo,
            inv_cell_m,
            dims,
            bits: vec![0; cells.div_ceil(64)],
            linear_offsets,
        })
    }

    /// The cell of `p`, `None` outside the box (or not finite). Truncation is the floor
    /// here: the scaled coordinates are checked non-negative first.
    fn cell(&self, p: &Point3) -> Option<[usize; 3]> {
        let mut cell = [0usize; 3];
        for a in 0..3 {
            let t = (p[a] - self.lo[a]) * self.inv_cell_m;
            // Also false for NaN.
            if !(t >= 0.0 && t < self.dims[a] as f64) {
                return None;
            }
            cell[a] = (t as usize).min(self.dims[a] - 1);
        }
        Some(cell)
    }

    fn linear(&self, c: [usize; 3]) -> usize {
        (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]
    }

    fn set(&mut self, i: usize) {
        self.bits[i / 64] |= 1 << (i % 64);
    }

    fn insert(&mut self, p: &Point3) {
        let Some(c) = self.cell(p) else {
            return;
        };
        let interior = (0..3).all(|a| c[a] >= 2 && c[a] + 2 < self.dims[a]);
        if interior {
            let base = self.linear(c) as isize;
            for k in 0..self.linear_offsets.len() {
                self.set((base + self.linear_offsets[k]) as usize);
            }
            return;
        }
        for [dx, dy, dz] in SURE_OFFSETS {
            let n = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
            if (0..3).all(|a| n[a] >= 0 && (n[a] as usize) < self.dims[a]) {
                self.set(self.linear(n.map(|v| v as usize)));
            }
        }
    }

    fn covered(&self, p: &Point3) -> bool {
        self.cell(p).is_some_and(|c| {
            let i = self.linear(c);
            self.bits[i / 64] & (1 << (i % 64)) != 0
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
        let radius_m = config.covered_factor * edge_m;
        // Predictions land on and around the observed surface: its box, widened by what a
        // revolution can add beyond it, holds most coverage queries.
        let mut occupancy = match bounding_box(&observed.vertices) {
            Some((lo, hi)) => {
                let pad = Vector3::repeat(radius_m + SURE_BOX_MARGIN_M);
                Occupancy::with_sure_box(radius_m, lo - pad, hi + pad)
            }
            None => Occupancy::new(radius_m),
        };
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
                // Cheapest test first: most rotated copies land on surface already there,
                // and the bitmap says so with one bit. The tests have no side effects, so
                // their order does not change which triangles are kept.
                !self.occupancy.surely_covered(&centroid)
                    && finite()
                    && above()
                    && !self.occupancy.covered_by_points(&centroid)
                    && !free()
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

    /// [`Assembler::offer`] of `body` rotated by `rotation` about `centre` (every corner
    /// `centre + rotation * (p - centre)`), with the same result, for less: `centroids` are
    /// the body triangles' own centroids, and a triangle whose rotated centroid the bitmap
    /// proves covered is dropped before its corners are rotated. That drops only what
    /// `offer` drops: a set bit puts a point within √15⁄4 of the covered radius of its
    /// cell, and the rotated centroid differs from the centroid of the rotated corners by
    /// rounding, many orders of magnitude less than the remaining 3 % of the radius, so the
    /// exact test would find that point too.
    pub fn offer_rotated(
        &mut self,
        body: &[[Point3; 3]],
        centroids: &[Point3],
        centre: &Point3,
        rotation: &Rotation3<f64>,
    ) -> usize {
        let batch: Vec<[Point3; 3]> = body
            .iter()
            .zip(centroids)
            .filter(|(_, c)| {
                !self
                    .occupancy
                    .surely_covered(&(centre + rotation * (*c - centre)))
            })
            .map(|(tri, _)| tri.map(|p| centre + rotation * (p - centre)))
            .collect();
        self.offer(&batch)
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

/// Box of the finite points, `None` when there is none.
fn bounding_box(points: &[Point3]) -> Option<(Point3, Point3)> {
    let mut finite = points
        .iter()
        .filter(|p| p.coords.iter().all(|c| c.is_finite()));
    let first = *finite.next()?;
    Some(finite.fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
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
    fn the_bitmap_gives_the_hash_grids_answers_and_most_of_them_alone() {
        use rand::Rng;
        let radius = 0.0024;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let lo = Point3::new(-0.05, -0.05, 0.0);
        let hi = Point3::new(0.05, 0.05, 0.1);
        let mut exact = Occupancy::new(radius);
        let mut fast = Occupancy::with_sure_box(radius, lo, hi);
        // Points on a cylinder wall, as a cup's observed vertices are.
        for _ in 0..20_000 {
            let (t, z): (f64, f64) = (
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(0.0..0.1),
            );
            let p = Point3::new(0.04 * t.cos(), 0.04 * t.sin(), z);
            exact.insert(p);
            fast.insert(p);
        }
        let (mut covered, mut by_bit) = (0, 0);
        for _ in 0..50_000 {
            // Near the wall (rotated copies), and anywhere, some outside the box.
            let (t, z): (f64, f64) = (
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(-0.01..0.11),
            );
            let r = 0.04 + rng.random_range(-0.006..0.006);
            let near = Point3::new(r * t.cos(), r * t.sin(), z);
            let far = Point3::new(
                rng.random_range(-0.07..0.07),
                rng.random_range(-0.07..0.07),
                rng.random_range(-0.02..0.12),
            );
            for p in [near, far] {
                assert_eq!(fast.covered(&p), exact.covered(&p), "{p:?}");
                if exact.covered(&p) {
                    covered += 1;
                    by_bit += fast.sure.as_ref().is_some_and(|s| s.covered(&p)) as usize;
                }
            }
        }
        assert!(covered > 10_000, "{covered}");
        assert!(by_bit * 2 > covered, "{by_bit} of {covered} by the bitmap");
    }

    #[test]
    fn offering_rotated_copies_keeps_exactly_what_offering_them_rotated_keeps() {
        use crate::geometry::UnitVector3;
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        // A cylinder wall of small triangles (a cup's observed side) with noisy corners.
        let mut observed = TriMesh::default();
        let corner = |t: f64, z: f64, rng: &mut ChaCha8Rng| {
            let r = 0.04 + rng.random_range(-0.0005..0.0005);
            Point3::new(r * t.cos(), r * t.sin(), z)
        };
        for i in 0..60 {
            for j in 0..25 {
                let (t0, t1) = (i as f64 * 0.05, (i + 1) as f64 * 0.05);
                let (z0, z1) = (j as f64 * 0.004, (j + 1) as f64 * 0.004);
                let base = observed.vertices.len() as u32;
                observed.vertices.extend([
                    corner(t0, z0, &mut rng),
                    corner(t1, z0, &mut rng),
                    corner(t1, z1, &mut rng),
                    corner(t0, z1, &mut rng),
                ]);
                observed.triangles.push([base, base + 1, base + 2]);
                observed.triangles.push([base, base + 2, base + 3]);
            }
        }
        let config = CompletionConfig::default();
        let table = Plane::table_z0();
        let mut plain = Assembler::new(&observed, Some(&table), None, &config);
        let mut fast = Assembler::new(&observed, Some(&table), None, &config);
        let body: Vec<[Point3; 3]> = observed
            .triangles
            .iter()
            .map(|t| t.map(|v| observed.vertices[v as usize]))
            .collect();
        let centroids: Vec<Point3> = body
            .iter()
            .map(|t| Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0))
            .collect();
        let centre = Point3::new(0.0005, -0.0003, 0.0);
        let axis = UnitVector3::new_normalize(Vector3::new(0.01, 0.0, 1.0));
        let mut added = 0;
        for k in [1, 17, 2, 16, 3, 15, 9] {
            let rotation =
                Rotation3::from_axis_angle(&axis, std::f64::consts::TAU * k as f64 / 18.0);
            let batch: Vec<[Point3; 3]> = body
                .iter()
                .map(|tri| tri.map(|p| centre + rotation * (p - centre)))
                .collect();
            let a = plain.offer(&batch);
            let b = fast.offer_rotated(&body, &centroids, &centre, &rotation);
            assert_eq!(a, b, "step {k}");
            added += a;
        }
        assert!(
            added > 100,
            "{added} triangles added: the test must add some"
        );
        let (plain, fast) = (plain.into_mesh(), fast.into_mesh());
        assert_eq!(plain.triangles, fast.triangles);
        assert_eq!(plain.vertices.len(), fast.vertices.len());
        for (p, q) in plain.vertices.iter().zip(&fast.vertices) {
            assert_eq!(p.coords.map(f64::to_bits), q.coords.map(f64::to_bits));
        }
    }

    #[test]
    fn a_set_bit_is_never_farther_than_the_radius_from_a_point() {
        let radius = 0.003;
        let mut sure = SureCover::new(radius, Point3::origin(), Point3::new(0.03, 0.03, 0.03))
            .expect("small box");
        let q = Point3::new(0.0151, 0.0149, 0.0150);
        sure.insert(&q);
        let step = radius / 40.0;
        for i in 0..80 {
            for j in 0..80 {
                for k in 0..80 {
                    let p =
                        q + Vector3::new(i as f64 - 40.0, j as f64 - 40.0, k as f64 - 40.0) * step;
                    if sure.covered(&p) {
                        assert!((p - q).norm() <= radius, "{p:?}");
                    }
                }
            }
        }
        assert!(sure.covered(&q));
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
