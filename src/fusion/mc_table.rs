//! The marching-cubes case table, derived at start-up instead of typed in.
//!
//! For each of the 256 inside/outside patterns of a cube's corners, the iso-contour is traced
//! face by face: on every face the crossing edges are paired so that the inside corners
//! stay on the left (seen from outside the cube). On an ambiguous face (two diagonal inside
//! corners) the inside corners are kept apart. Because that decision depends only on the
//! face's four corners, the two cubes sharing a face always draw the same segments, so the
//! mesh has no cracks and every edge is shared by exactly two triangles. The chained
//! segments form closed loops (one polygon each), which are fanned from a vertex whose
//! diagonals never join two vertices on a common cube face (such a diagonal could coincide
//! with the neighbour's); the rare loop without such an apex is fanned around its centroid.

use std::sync::OnceLock;

/// Corner `c` of a cell sits at offset `(c & 1, (c >> 1) & 1, (c >> 2) & 1)`.
pub(crate) fn corner_offset(c: usize) -> [i32; 3] {
    [(c & 1) as i32, ((c >> 1) & 1) as i32, ((c >> 2) & 1) as i32]
}

/// A cell edge: its lower corner and its axis (the upper corner is `lower | 1 << axis`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct CellEdge {
    pub lower: usize,
    pub axis: usize,
}

/// The twelve edges, in table order.
pub(crate) fn edges() -> &'static [CellEdge; 12] {
    static EDGES: OnceLock<[CellEdge; 12]> = OnceLock::new();
    EDGES.get_or_init(|| {
        let mut list = Vec::with_capacity(12);
        for lower in 0..8 {
            for axis in 0..3 {
                if lower & (1 << axis) == 0 {
                    list.push(CellEdge { lower, axis });
                }
            }
        }
        let mut out = [CellEdge { lower: 0, axis: 0 }; 12];
        out.copy_from_slice(&list);
        out
    })
}

/// A vertex of a case's triangles: a point on one of the 12 edges, or the centroid of
/// one of the case's loops.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CaseVertex {
    Edge(u8),
    Centroid(u8),
}

/// The triangles of one corner pattern (bit c set = corner c inside), and its loops (edge
/// numbers) for centroid vertices.
#[derive(Debug, Clone, Default)]
pub(crate) struct Case {
    pub triangles: Vec<[CaseVertex; 3]>,
    pub loops: Vec<Vec<u8>>,
}

/// The 256 cases.
pub(crate) fn cases() -> &'static [Case] {
    static CASES: OnceLock<Vec<Case>> = OnceLock::new();
    CASES.get_or_init(|| (0..256).map(build_case).collect())
}

fn edge_number(a: usize, b: usize) -> u8 {
    let (lower, upper) = if a < b { (a, b) } else { (b, a) };
    let axis = (upper ^ lower).trailing_zeros() as usize;
    edges()
        .iter()
        .position(|e| e.lower == lower && e.axis == axis)
        .map(|i| i as u8)
        .unwrap_or(u8::MAX)
}

/// The six faces as four corners counter-clockwise seen from outside the cube.
fn faces() -> Vec<[usize; 4]> {
    let mut out = Vec::new();
    for axis in 0..3 {
        let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in 0..2 {
            let at = |a: usize, b: usize| (side << axis) | (a << u) | (b << w);
            // e_u × e_w = +e_axis, so (0,0),(1,0),(1,1),(0,1) is counter-clockwise seen
            // from the +axis side; reverse it for the face whose outside is −axis.
            let ccw = [at(0, 0), at(1, 0), at(1, 1), at(0, 1)];
            out.push(if side == 1 {
                ccw
            } else {
                [ccw[0], ccw[3], ccw[2], ccw[1]]
            });
        }
    }
    out
}

/// Faces (as `(axis, side)`) that contain an edge.
fn edge_faces(e: u8) -> [(usize, usize); 2] {
    let edge = edges()[e as usize];
    let others: Vec<usize> = (0..3).filter(|&a| a != edge.axis).collect();
    [
        (others[0], (edge.lower >> others[0]) & 1),
        (others[1], (edge.lower >> others[1]) & 1),
    ]
}

fn share_face(a: u8, b: u8) -> bool {
    let (fa, fb) = (edge_faces(a), edge_faces(b));
    fa.iter().any(|f| fb.contains(f))
}

fn build_case(pattern: usize) -> Case {
    let inside = |c: usize| pattern & (1 << c) != 0;
    // next[e] = the edge the contour runs to after edge e.
    let mut next = [u8::MAX; 12];
    for face in faces() {
        let crossing = |i: usize| inside(face[i]) != inside(face[(i + 1) % 4]);
        let in_to_out = |i: usize| inside(face[i]) && !inside(face[(i + 1) % 4]);
        for i in 0..4 {
            if !in_to_out(i) {
                continue;
            }
            // Walk backwards to the nearest out→in edge: this keeps inside corners apart on
            // an ambiguous face and is the only choice on any other.
            let partner = (1..4)
                .map(|s| (i + 4 - s) % 4)
                .find(|&j| crossing(j) && !in_to_out(j));
            if let Some(j) = partner {
                let from = edge_number(face[i], face[(i + 1) % 4]);
                let to = edge_number(face[j], face[(j + 1) % 4]);
                next[from as usize] = to;
            }
        }
    }
    let mut visited = [false; 12];
    let mut case = Case::default();
    for start in 0..12u8 {
        if next[start as usize] == u8::MAX || visited[start as usize] {
            continue;
        }
        let mut lp = Vec::new();
        let mut e = start;
        while e != u8::MAX && !visited[e as usize] {
            visited[e as usize] = true;
            lp.push(e);
            e = next[e as usize];
        }
        let loop_id = case.loops.len() as u8;
        triangulate(&lp, loop_id, &mut case.triangles);
        case.loops.push(lp);
    }
    case
}

fn triangulate(lp: &[u8], loop_id: u8, out: &mut Vec<[CaseVertex; 3]>) {
    let n = lp.len();
    if n < 3 {
        return;
    }
    let apex = (0..n).find(|&a| {
        (2..n - 1).all(|s| {
            let k = (a + s) % n;
            !share_face(lp[a], lp[k])
        })
    });
    match apex {
        Some(a) => {
            for s in 1..n - 1 {
                out.push([
                    CaseVertex::Edge(lp[a]),
                    CaseVertex::Edge(lp[(a + s) % n]),
                    CaseVertex::Edge(lp[(a + s + 1) % n]),
                ]);
            }
        }
        None => {
            for i in 0..n {
                out.push([
                    CaseVertex::Centroid(loop_id),
                    CaseVertex::Edge(lp[i]),
                    CaseVertex::Edge(lp[(i + 1) % n]),
                ]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_has_the_classic_shape() {
        let cases = cases();
        assert!(cases[0].triangles.is_empty());
        assert!(cases[255].triangles.is_empty());
        // One corner inside: one triangle cutting it off.
        assert_eq!(cases[1].triangles.len(), 1);
        assert_eq!(cases[1].loops.len(), 1);
        // Half the cube inside (bottom face): one quad = two triangles.
        assert_eq!(cases[0b0000_1111].triangles.len(), 2);
        // Two diagonal corners on a face, kept apart: two separate triangles.
        assert_eq!(cases[0b0000_1001].loops.len(), 2);
        // Every edge of every loop is a crossing edge, each used once.
        for (pattern, case) in cases.iter().enumerate() {
            let mut seen = [0u8; 12];
            for lp in &case.loops {
                for &e in lp {
                    seen[e as usize] += 1;
                }
            }
            for (e, &count) in seen.iter().enumerate() {
                let edge = edges()[e];
                let a = pattern & (1 << edge.lower) != 0;
                let b = pattern & (1 << (edge.lower | 1 << edge.axis)) != 0;
                assert_eq!(count, u8::from(a != b), "pattern {pattern} edge {e}");
            }
        }
    }
}
