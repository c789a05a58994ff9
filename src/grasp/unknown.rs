//! Unknown space near the object, for closing and hand collision (sec. III-D's closing; the
//! paper closes GraspIt's hand on the mesh alone and has no notion of unseen space).
//!
//! The pSDF knows three kinds of space (`fusion::SpaceMap`): seen free, at or behind observed
//! surface, and never seen. A hand must not treat the last as empty where it may hold the
//! object: under a lying handle's seen rim, behind a single view's visible front, inside a
//! completed shape. The rule, at the map's voxel resolution:
//!
//! - unknown space **inside** the recovered shape (behind the nearest observed or completed
//!   surface point, by its outward normal) may be solid;
//! - unknown space outside it but within [`NEAR_OBSERVED_M`] of **observed** surface may be
//!   solid: the unseen continuation of what was seen, hidden behind observed surface from
//!   the cameras. Not so a **measurement gap**: unknown space that a camera looks at with
//!   nothing observed in between and observed surface right behind it (within
//!   [`GAP_BEHIND_M`]) is a pixel whose ray returned no depth. A stereo matcher leaves such
//!   holes in the shadow a near part casts in its second camera (on a mug's body beside
//!   the handle, and on the table behind it): the reference camera saw through to the
//!   surface behind, only the match failed. The table counts as observed surface behind
//!   (its plane was fitted to its pixels; the grid fuses the object's alone). Those gaps
//!   count as free; occluded space does not;
//! - unknown space outside a **completed** surface, or farther than that from any surface,
//!   counts as free: completion is the best estimate of the unseen side there.
//!
//! A finger ray that meets possibly-solid space before any surface stops there, on nothing
//! known: the planner drops such a pose rather than close through it. A hand box overlapping
//! possibly-solid space collides. This replaces the fixed band of accepted contacts under a
//! seen lower rim that the planner used before it had the map.

use crate::fusion::{SpaceMap, SpaceState};
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{Isometry3, Plane, Point3, PointOrigin, Surface, Vector3};

/// Unknown space within this distance of observed surface may be solid, metres.
pub const NEAR_OBSERVED_M: f64 = 0.01;

/// How far behind a point, away from a camera, observed surface must lie for the point to be
/// a measurement gap in front of it, metres (a handle stands 1–3 cm off a mug's body).
const GAP_BEHIND_M: f64 = 0.02;

/// How far behind a point, away from a camera, the table may lie for the point to be a
/// measurement gap in front of it, metres (the stereo shadow a handle casts on the table).
const TABLE_BEHIND_M: f64 = 0.15;

/// Lattice spacing of the samples of a hand box, metres (coarser than the voxels: a finger box
/// is tested at every candidate that reaches the collision check).
const BOX_STEP_M: f64 = 0.003;

/// The fused grid's space map, bounded to where it can matter: the recovered surface's box
/// grown by [`NEAR_OBSERVED_M`] (farther out, unknown space is free by the rule).
pub(crate) struct UnknownSpace {
    space: SpaceMap,
    /// The support plane, fitted to the table's measured pixels: observed surface that the
    /// fused grid does not hold (only the object's pixels are fused).
    table: Plane,
    lo: Point3,
    hi: Point3,
}

/// The map with the surface and its index, which the rule reads.
#[derive(Clone, Copy)]
pub struct UnknownProbe<'a> {
    pub(crate) space: &'a UnknownSpace,
    pub(crate) index: &'a PointIndex,
    pub(crate) surface: &'a Surface,
}

impl UnknownSpace {
    /// Bounds `space` by `surface`'s box.
    pub fn new(space: SpaceMap, surface: &Surface, table: &Plane) -> Self {
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in &surface.points {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a] - NEAR_OBSERVED_M);
                hi[a] = hi[a].max(p[a] + NEAR_OBSERVED_M);
            }
        }
        UnknownSpace {
            space,
            table: *table,
            lo,
            hi,
        }
    }

    /// The fused grid's map.
    pub(crate) fn map(&self) -> &SpaceMap {
        &self.space
    }

    fn contains(&self, p: &Point3) -> bool {
        (0..3).all(|a| p[a] >= self.lo[a] && p[a] <= self.hi[a])
    }

    /// The part `[t0, t1]` of the ray `origin + t·dir`, `t ∈ [0, max_m]`, inside the box.
    fn clip(&self, origin: &Point3, dir: &Vector3, max_m: f64) -> Option<(f64, f64)> {
        let (mut t0, mut t1) = (0.0f64, max_m);
        for a in 0..3 {
            if dir[a].abs() < 1e-12 {
                if origin[a] < self.lo[a] || origin[a] > self.hi[a] {
                    return None;
                }
                continue;
            }
            let (ta, tb) = (
                (self.lo[a] - origin[a]) / dir[a],
                (self.hi[a] - origin[a]) / dir[a],
            );
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        (t0 <= t1).then_some((t0, t1))
    }
}

impl UnknownProbe<'_> {
    /// True when `p` is unknown space that may hold the object (the module's rule).
    pub(crate) fn possibly_solid(&self, p: &Point3) -> bool {
        if !self.space.contains(p) || self.space.space.state_at(p) != SpaceState::Unknown {
            return false;
        }
        let Some((i, distance_m)) = self.index.nearest(p) else {
            return false;
        };
        if distance_m > NEAR_OBSERVED_M {
            return false;
        }
        let inside = (p - self.surface.points[i]).dot(&self.surface.normals[i]) < 0.0;
        inside || (self.surface.origin[i] == PointOrigin::Observed && !self.measurement_gap(p))
    }

    /// True when `p` (unknown, outside the recovered shape) lies in front of observed surface
    /// as a camera saw it, with nothing observed between it and that camera: a pixel whose
    /// ray returned no depth, next to pixels that measured the surface behind. A stereo
    /// matcher leaves such holes in the shadow a near part casts in its second camera (beside
    /// a mug's handle, on the body behind it), where the reference camera saw through to the
    /// far surface: no measurement, but no sign of matter either. Space hidden behind
    /// observed surface from every camera is occluded and stays possibly solid.
    fn measurement_gap(&self, p: &Point3) -> bool {
        let step_m = self.space.space.voxel_size_m();
        self.space.space.eyes().iter().any(|eye| {
            let Some(toward) = (eye - p).try_normalize(1e-9) else {
                return false;
            };
            self.first_known(p, &toward, (eye - p).norm(), step_m) != Some(SpaceState::Occupied)
                && (self.first_known(p, &-toward, GAP_BEHIND_M, step_m)
                    == Some(SpaceState::Occupied)
                    || self.table_behind(p, &-toward))
        })
    }

    /// True when the ray from `p` along `away` (from a camera) meets the table within
    /// [`TABLE_BEHIND_M`]: the surface a hole's neighbours measured behind it.
    fn table_behind(&self, p: &Point3, away: &Vector3) -> bool {
        let table = &self.space.table;
        let descent = -table.normal.dot(away);
        let height_m = table.signed_distance_m(p);
        descent > 1e-6 && height_m > 0.0 && height_m / descent <= TABLE_BEHIND_M
    }

    /// The first known state along the ray from `p` (excluded) along `dir`, up to `max_m` or
    /// the map's box, sampled every `step_m`.
    fn first_known(
        &self,
        p: &Point3,
        dir: &Vector3,
        max_m: f64,
        step_m: f64,
    ) -> Option<SpaceState> {
        let (_, t1) = self.space.clip(p, dir, max_m)?;
        let mut t = step_m;
        while t <= t1 {
            match self.space.space.state_at(&(p + dir * t)) {
                SpaceState::Unknown => t += step_m,
                known => return Some(known),
            }
        }
        None
    }

    /// The first distance along `dir` (unit) from `origin`, up to `max_m`, at which the ray
    /// enters possibly-solid space, sampled at the map's voxel size.
    pub(crate) fn first_blocked(&self, origin: &Point3, dir: &Vector3, max_m: f64) -> Option<f64> {
        let (t0, t1) = self.space.clip(origin, dir, max_m)?;
        let step_m = self.space.space.voxel_size_m();
        let mut t = t0;
        while t <= t1 {
            if self.possibly_solid(&(origin + dir * t)) {
                return Some(t);
            }
            t += step_m;
        }
        None
    }

    /// True when the box `half_extents` at `world_from_box` holds possibly-solid space at
    /// any sample of a lattice of [`BOX_STEP_M`] over its volume.
    pub(crate) fn box_blocked(&self, world_from_box: &Isometry3, half_extents: &Vector3) -> bool {
        let steps = half_extents.map(|h| ((2.0 * h / BOX_STEP_M).ceil() as usize).max(1));
        let centre = Point3::from(world_from_box.translation.vector);
        let reach = half_extents.norm();
        if (0..3)
            .any(|a| centre[a] + reach < self.space.lo[a] || centre[a] - reach > self.space.hi[a])
        {
            return false;
        }
        for i in 0..=steps.x {
            for j in 0..=steps.y {
                for k in 0..=steps.z {
                    let local = Point3::new(
                        -half_extents.x + 2.0 * half_extents.x * i as f64 / steps.x as f64,
                        -half_extents.y + 2.0 * half_extents.y * j as f64 / steps.y as f64,
                        -half_extents.z + 2.0 * half_extents.z * k as f64 / steps.z as f64,
                    );
                    if self.possibly_solid(&(world_from_box * local)) {
                        return true;
                    }
                }
            }
        }
        false
    }
}
