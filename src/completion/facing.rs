//! Predictions that face into observed matter: a predicted triangle whose outside, a few
//! millimetres along its outward normal, is met by observed surface facing the same way.
//!
//! Between the two, the prediction says "outside the object" and the observed surface says
//! "inside it" (an outward normal points away from matter), so one of them is wrong, and the
//! measurement wins. This is what a mirror about a slightly tilted plane does to a flat tool
//! lying on the table: the reflected half of its top lands 3–6 mm under the observed other
//! half, facing up. The coverage test cannot see it (nothing observed lies within the covered
//! radius), nor can free space (the cameras never saw under the top).
//!
//! A departure from the paper (no completion there) and from Bohg et al., whose mirrored
//! points are checked against free space only.

use crate::geometry::{Point3, TriMesh, Vector3};
use rustc_hash::FxHashMap;

/// How far in front of a prediction observed surface contradicts it, metres: past a
/// fingertip's thickness two layers facing the same way may both be real (a handle above
/// the body it is attached to).
const REACH_M: f64 = 0.012;
/// Step of the march along the outward normal, metres: a voxel.
const STEP_M: f64 = 0.002;
/// An observed triangle's centroid this close to a marched point is met, metres: three
/// quarters of a voxel, so a 2 mm step leaves no gap a 2 mm-voxel surface could slip through.
const MEET_RADIUS_M: f64 = 0.0015;
/// Facings closer than this cosine (60°) count as the same way.
const SAME_FACING_COS: f64 = 0.5;

/// Observed triangle centroids and their outward unit normals on a hash grid.
pub(super) struct ObservedFacing {
    cells: FxHashMap<[i64; 3], Vec<(Point3, Vector3)>>,
}

fn key(p: &Point3) -> [i64; 3] {
    [
        (p.x / MEET_RADIUS_M).floor() as i64,
        (p.y / MEET_RADIUS_M).floor() as i64,
        (p.z / MEET_RADIUS_M).floor() as i64,
    ]
}

/// The outward unit normal of a counter-clockwise triangle, `None` when degenerate.
pub(super) fn outward_normal(tri: &[Point3; 3]) -> Option<Vector3> {
    (tri[1] - tri[0])
        .cross(&(tri[2] - tri[0]))
        .try_normalize(1e-18)
}

impl ObservedFacing {
    pub fn new(observed: &TriMesh) -> Self {
        let mut cells: FxHashMap<[i64; 3], Vec<(Point3, Vector3)>> = FxHashMap::default();
        for t in &observed.triangles {
            let tri = t.map(|i| observed.vertices[i as usize]);
            let Some(normal) = outward_normal(&tri) else {
                continue;
            };
            let centroid = Point3::from((tri[0].coords + tri[1].coords + tri[2].coords) / 3.0);
            cells
                .entry(key(&centroid))
                .or_default()
                .push((centroid, normal));
        }
        ObservedFacing { cells }
    }

    /// True when observed surface facing like `normal` lies within [`REACH_M`] in front of
    /// `point` along it.
    pub fn contradicts(&self, point: &Point3, normal: &Vector3) -> bool {
        let steps = (REACH_M / STEP_M).round() as usize;
        (1..=steps).any(|k| self.meets(&(point + normal * (k as f64 * STEP_M)), normal))
    }

    fn meets(&self, q: &Point3, normal: &Vector3) -> bool {
        let [x, y, z] = key(q);
        let r2 = MEET_RADIUS_M * MEET_RADIUS_M;
        (-1..=1).any(|dx| {
            (-1..=1).any(|dy| {
                (-1..=1).any(|dz| {
                    self.cells
                        .get(&[x + dx, y + dy, z + dz])
                        .is_some_and(|hits| {
                            hits.iter().any(|(c, n)| {
                                (c - q).norm_squared() <= r2 && n.dot(normal) > SAME_FACING_COS
                            })
                        })
                })
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 10 cm square plate at height `z_m`, facing up (two triangles per 2 mm cell).
    fn plate(z_m: f64) -> TriMesh {
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        let n = 50;
        for i in 0..=n {
            for j in 0..=n {
                vertices.push(Point3::new(i as f64 * 0.002, j as f64 * 0.002, z_m));
            }
        }
        let at = |i: u32, j: u32| i * (n + 1) + j;
        for i in 0..n {
            for j in 0..n {
                triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
            }
        }
        TriMesh {
            vertices,
            triangles,
        }
    }

    #[test]
    fn a_prediction_under_an_observed_top_facing_up_is_contradicted() {
        let observed = ObservedFacing::new(&plate(0.010));
        let up = Vector3::z();
        // 5 mm under the top, facing up: its outside would be the plate's inside.
        assert!(observed.contradicts(&Point3::new(0.05, 0.05, 0.005), &up));
        // Facing down (the plate's underside), it agrees with the top.
        assert!(!observed.contradicts(&Point3::new(0.05, 0.05, 0.005), &-up));
        // Beyond the reach, or beside the plate, nothing is met.
        assert!(!observed.contradicts(&Point3::new(0.05, 0.05, -0.005), &up));
        assert!(!observed.contradicts(&Point3::new(0.13, 0.05, 0.005), &up));
    }

    #[test]
    fn outward_normal_follows_the_winding() {
        let tri = [
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        assert_eq!(outward_normal(&tri), Some(Vector3::z()));
        assert_eq!(outward_normal(&[Point3::origin(); 3]), None);
    }
}
