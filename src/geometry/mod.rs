//! Geometry shared by every stage: the math types, poses, triangle meshes, the table plane
//! and the extracted [`Surface`].
//!
//! Conventions (they matter more than anything else in this crate):
//! - All lengths are metres, all angles radians, unless a name says otherwise (`voxel_mm`).
//! - A pose is named `a_from_b`: it maps coordinates in frame `b` into frame `a`, so
//!   `world_from_camera * point_in_camera` is a point in the world frame.
//! - The world frame has z up; the table is the plane `n·x = offset` (normally z = 0).
//! - f64 everywhere in the core; the pSDF grid stores f32 internally for memory.

mod mesh;
pub mod neighbours;
mod obb;
mod part;
pub mod ply;
mod pose;
pub mod stl;
mod surface;
pub mod variation;

pub use mesh::{MeshError, TriMesh};
pub use obb::OrientedBox;
pub use part::Part;
pub use pose::{pose_from_parts, pose_to_parts, PoseError, PoseJson};
pub use surface::{PointOrigin, Surface, SurfaceError};

/// A point in 3-D (metres).
pub type Point3 = nalgebra::Point3<f64>;
/// A vector in 3-D (metres, or unitless for directions).
pub type Vector3 = nalgebra::Vector3<f64>;
/// A rigid transform `a_from_b`.
pub type Isometry3 = nalgebra::Isometry3<f64>;
/// A unit quaternion rotation.
pub type UnitQuaternion = nalgebra::UnitQuaternion<f64>;
/// A unit-length direction.
pub type UnitVector3 = nalgebra::Unit<Vector3>;

/// The plane `normal · x = offset_m`, with `normal` a unit vector pointing to the free side
/// (up, for a table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal, pointing away from the solid side.
    pub normal: UnitVector3,
    /// Signed offset along the normal, metres.
    pub offset_m: f64,
}

impl Plane {
    /// The horizontal table `z = 0`.
    pub fn table_z0() -> Self {
        Plane {
            normal: UnitVector3::new_unchecked(Vector3::z()),
            offset_m: 0.0,
        }
    }

    /// Builds a plane from a possibly unnormalised normal; `None` if the normal is zero or
    /// anything is not finite.
    pub fn new(normal: Vector3, offset_m: f64) -> Option<Self> {
        let norm = normal.norm();
        if !(norm.is_finite() && norm > 1e-9 && offset_m.is_finite()) {
            return None;
        }
        Some(Plane {
            normal: UnitVector3::new_unchecked(normal / norm),
            offset_m: offset_m / norm,
        })
    }

    /// Signed distance of a point above the plane (positive on the free side).
    pub fn signed_distance_m(&self, point: &Point3) -> f64 {
        self.normal.dot(&point.coords) - self.offset_m
    }
}

impl Default for Plane {
    fn default() -> Self {
        Plane::table_z0()
    }
}
