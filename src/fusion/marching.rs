//! Marching cubes over the sparse grid. A cell spans voxels `g … g + 1` on each axis and
//! may reach into up to seven neighbouring blocks, so each block is processed with the 2×2×2
//! block neighbourhood it touches. Vertices are keyed by the global voxel edge they lie on
//! (lower voxel + axis), so the two cells (and blocks) that share an edge produce the same
//! vertex once: no seams, no duplicates. Only cells whose eight corners were all observed
//! produce faces.

use super::grid::{local_index, Block, BlockKey, KeyBuild, PsdfGrid, Voxel, BLOCK_SIDE};
use super::grid::{SIGN_NEGATIVE, SIGN_POSITIVE};
use super::mc_table::{cases, corner_offset, edges, CaseVertex};
use crate::geometry::Point3;
use rayon::prelude::*;
use std::collections::HashMap;

/// Global key of a mesh vertex: the lower voxel of its edge and the axis (0–2), or, for a
/// loop centroid, the cell's lower voxel and 3 + loop number.
type VertexKey = ([i32; 3], u8);

/// Triangle mesh with one fused standard deviation per vertex.
pub(crate) struct RawMesh {
    pub vertices: Vec<Point3>,
    pub vertex_sigma_m: Vec<f64>,
    pub triangles: Vec<[u32; 3]>,
}

struct BlockOutput {
    vertices: Vec<(VertexKey, Point3, f64)>,
    triangles: Vec<[VertexKey; 3]>,
}

/// Runs marching cubes over every block of the grid.
pub(crate) fn march(grid: &PsdfGrid) -> RawMesh {
    let keys = grid.sorted_keys();
    let voxel_m = grid.config().voxel_size_m;
    let signs = grid.block_signs();
    let outputs: Vec<BlockOutput> = keys
        .par_iter()
        .filter(|key| crosses_zero(grid, &signs, key))
        .map(|key| march_block(grid, key, voxel_m))
        .collect();
    // Sequential merge in sorted block order: vertex numbering is deterministic.
    let mut index: HashMap<VertexKey, u32, KeyBuild> = HashMap::default();
    let mut mesh = RawMesh {
        vertices: Vec::new(),
        vertex_sigma_m: Vec::new(),
        triangles: Vec::new(),
    };
    for out in outputs {
        for (key, p, sigma) in out.vertices {
            index.entry(key).or_insert_with(|| {
                mesh.vertices.push(p);
                mesh.vertex_sigma_m.push(sigma);
                (mesh.vertices.len() - 1) as u32
            });
        }
        for tri in out.triangles {
            let ids = tri.map(|k| index[&k]);
            // Degenerate triangles (a vertex on a corner that is exactly zero) carry no area
            // and would only upset edge checks.
            if ids[0] != ids[1] && ids[1] != ids[2] && ids[0] != ids[2] {
                // The table's loops run clockwise seen from the positive (outside) side.
                mesh.triangles.push([ids[0], ids[2], ids[1]]);
            }
        }
    }
    mesh
}

/// Whether the cells of block `key`, whose corners lie in its 2×2×2 block neighbourhood,
/// can cross the surface: both signs must occur among the neighbourhood's observed voxels
/// (most blocks of the band hold only one).
fn crosses_zero(grid: &PsdfGrid, signs: &[u8], key: &BlockKey) -> bool {
    let mut seen = 0u8;
    for c in 0..8 {
        let o = corner_offset(c);
        if let Some(slot) = grid.slot(&[key[0] + o[0], key[1] + o[1], key[2] + o[2]]) {
            seen |= signs[slot];
        }
    }
    seen == SIGN_NEGATIVE | SIGN_POSITIVE
}

fn march_block(grid: &PsdfGrid, key: &BlockKey, voxel_m: f64) -> BlockOutput {
    // neighbourhood[dx + 2dy + 4dz] = block at key + (dx, dy, dz).
    let neighbourhood: [Option<&Block>; 8] = std::array::from_fn(|c| {
        let o = corner_offset(c);
        grid.block(&[key[0] + o[0], key[1] + o[1], key[2] + o[2]])
    });
    let mut out = BlockOutput {
        vertices: Vec::new(),
        triangles: Vec::new(),
    };
    let fetch = |x: i32, y: i32, z: i32| -> Option<&Voxel> {
        // x, y, z in 0..=8 relative to this block.
        let (bx, by, bz) = (x / BLOCK_SIDE, y / BLOCK_SIDE, z / BLOCK_SIDE);
        let block = neighbourhood[(bx + 2 * by + 4 * bz) as usize]?;
        let v = &block.voxels[local_index(
            x - bx * BLOCK_SIDE,
            y - by * BLOCK_SIDE,
            z - bz * BLOCK_SIDE,
        )];
        (v.count > 0).then_some(v)
    };
    let cases = cases();
    let edges = edges();
    let origin = [
        key[0] * BLOCK_SIDE,
        key[1] * BLOCK_SIDE,
        key[2] * BLOCK_SIDE,
    ];
    for z in 0..BLOCK_SIDE {
        for y in 0..BLOCK_SIDE {
            'cell: for x in 0..BLOCK_SIDE {
                let mut corners = [&Voxel {
                    mean_m: 0.0,
                    variance_m2: 0.0,
                    count: 0,
                }; 8];
                let mut pattern = 0usize;
                for (c, slot) in corners.iter_mut().enumerate() {
                    let o = corner_offset(c);
                    let Some(v) = fetch(x + o[0], y + o[1], z + o[2]) else {
                        continue 'cell;
                    };
                    if v.mean_m < 0.0 {
                        pattern |= 1 << c;
                    }
                    *slot = v;
                }
                let case = &cases[pattern];
                if case.triangles.is_empty() {
                    continue;
                }
                let cell = [origin[0] + x, origin[1] + y, origin[2] + z];
                let edge_vertex = |e: u8| -> (VertexKey, Point3, f64) {
                    let edge = edges[e as usize];
                    let upper = edge.lower | (1 << edge.axis);
                    let (a, b) = (corners[edge.lower], corners[upper]);
                    let (da, db) = (a.mean_m as f64, b.mean_m as f64);
                    let t = if da == db { 0.5 } else { da / (da - db) };
                    let lo = corner_offset(edge.lower);
                    let g = [cell[0] + lo[0], cell[1] + lo[1], cell[2] + lo[2]];
                    let mut p = Point3::new(g[0] as f64, g[1] as f64, g[2] as f64) * voxel_m;
                    p[edge.axis] += t * voxel_m;
                    let var =
                        a.variance_m2 as f64 + t * (b.variance_m2 as f64 - a.variance_m2 as f64);
                    ((g, edge.axis as u8), p, var.max(0.0).sqrt())
                };
                let mut resolve = |v: CaseVertex| -> VertexKey {
                    match v {
                        CaseVertex::Edge(e) => {
                            let vertex = edge_vertex(e);
                            let key = vertex.0;
                            out.vertices.push(vertex);
                            key
                        }
                        CaseVertex::Centroid(l) => {
                            let lp = &case.loops[l as usize];
                            let (mut sum, mut sigma) = (Point3::origin().coords, 0.0);
                            for &e in lp {
                                let (_, p, s) = edge_vertex(e);
                                sum += p.coords;
                                sigma += s;
                            }
                            let n = lp.len() as f64;
                            let key = (cell, 3 + l);
                            out.vertices.push((key, Point3::from(sum / n), sigma / n));
                            key
                        }
                    }
                };
                for tri in &case.triangles {
                    let keys = [resolve(tri[0]), resolve(tri[1]), resolve(tri[2])];
                    out.triangles.push(keys);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use crate::fusion::{FusionConfig, PsdfGrid};
    use crate::geometry::{Point3, TriMesh};

    fn sphere_grid(radius_m: f64, centre: Point3) -> PsdfGrid {
        let mut grid = PsdfGrid::new(FusionConfig::default()).unwrap();
        let r = radius_m + 0.01;
        grid.fill_from_sdf(
            &(centre - nalgebra::Vector3::repeat(r)),
            &(centre + nalgebra::Vector3::repeat(r)),
            0.001,
            |p| (p - centre).norm() - radius_m,
        )
        .unwrap();
        grid
    }

    #[test]
    fn sphere_is_closed_outward_and_has_the_right_area() {
        // Off-origin centre so the sphere straddles block boundaries in every direction.
        let centre = Point3::new(0.0123, -0.0071, 0.0302);
        let radius = 0.04;
        let raw = super::march(&sphere_grid(radius, centre));
        let mesh = TriMesh::new(raw.vertices, raw.triangles).unwrap();
        assert!(mesh.is_closed(), "marching cubes sphere has cracks");
        let analytic_area = 4.0 * std::f64::consts::PI * radius * radius;
        let area_error = (mesh.area_m2() - analytic_area).abs() / analytic_area;
        assert!(area_error < 0.01, "area off by {:.3} %", area_error * 100.0);
        // Outward winding: positive enclosed volume close to 4/3 πr³.
        let volume = mesh.signed_volume_m3();
        let analytic_volume = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        assert!(
            (volume - analytic_volume).abs() / analytic_volume < 0.01,
            "volume {volume}"
        );
        // No duplicate vertices at block seams.
        let mut keys: Vec<[i64; 3]> = mesh
            .vertices
            .iter()
            .map(|v| [(v.x * 1e7) as i64, (v.y * 1e7) as i64, (v.z * 1e7) as i64])
            .collect();
        let n = keys.len();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), n, "duplicate vertices");
        // Every vertex lies on the sphere to a small fraction of a voxel.
        let worst = mesh
            .vertices
            .iter()
            .map(|v| ((v - centre).norm() - radius).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.0002, "vertex off the sphere by {worst} m");
    }
}
