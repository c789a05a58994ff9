//! Poses on the wire and on disk: a translation and an `[x, y, z, w]` quaternion, validated.

use super::{Isometry3, UnitQuaternion, Vector3};
use nalgebra::{Quaternion, Translation3};
use serde::{Deserialize, Serialize};

/// How far a quaternion's norm may be from 1 before we call the rotation non-orthonormal.
/// Loose enough for poses written with 4–5 decimals, tight enough to catch garbage.
const UNIT_QUATERNION_TOLERANCE: f64 = 1e-3;

/// Why a pose was rejected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PoseError {
    /// Some component is NaN or infinite.
    #[error("pose has a non-finite value (NaN or infinity)")]
    NotFinite,
    /// The quaternion is not (close to) unit length, i.e. not a rotation.
    #[error("rotation is not orthonormal: quaternion norm {norm:.6} is not 1")]
    NotOrthonormal {
        /// The norm that was found.
        norm: f64,
    },
}

/// A pose as JSON writes it: `{"translation": [x, y, z], "rotation_xyzw": [x, y, z, w]}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseJson {
    /// Translation in metres.
    pub translation: [f64; 3],
    /// Rotation quaternion, scalar last.
    pub rotation_xyzw: [f64; 4],
}

impl PoseJson {
    /// Validates and converts to an isometry.
    pub fn to_isometry(&self) -> Result<Isometry3, PoseError> {
        pose_from_parts(self.translation, self.rotation_xyzw)
    }

    /// Converts an isometry for writing.
    pub fn from_isometry(pose: &Isometry3) -> Self {
        let (translation, rotation_xyzw) = pose_to_parts(pose);
        PoseJson {
            translation,
            rotation_xyzw,
        }
    }
}

/// Builds a pose from a translation and a scalar-last quaternion, rejecting NaN and
/// quaternions that are not unit length (the quaternion is renormalised within tolerance).
pub fn pose_from_parts(
    translation: [f64; 3],
    rotation_xyzw: [f64; 4],
) -> Result<Isometry3, PoseError> {
    if translation
        .iter()
        .chain(rotation_xyzw.iter())
        .any(|v| !v.is_finite())
    {
        return Err(PoseError::NotFinite);
    }
    let [x, y, z, w] = rotation_xyzw;
    let quaternion = Quaternion::new(w, x, y, z);
    let norm = quaternion.norm();
    if (norm - 1.0).abs() > UNIT_QUATERNION_TOLERANCE {
        return Err(PoseError::NotOrthonormal { norm });
    }
    Ok(Isometry3::from_parts(
        Translation3::from(Vector3::from(translation)),
        UnitQuaternion::from_quaternion(quaternion),
    ))
}

/// Splits a pose into translation and scalar-last quaternion.
pub fn pose_to_parts(pose: &Isometry3) -> ([f64; 3], [f64; 4]) {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    ([t.x, t.y, t.z], [q.i, q.j, q.k, q.w])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_bad_rotations() {
        let pose = pose_from_parts([0.1, -0.2, 0.3], [0.0, 0.0, 0.6, 0.8]).unwrap();
        let (t, q) = pose_to_parts(&pose);
        assert!((t[1] + 0.2).abs() < 1e-12);
        assert!((q[2] - 0.6).abs() < 1e-12);
        assert_eq!(
            pose_from_parts([f64::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
            Err(PoseError::NotFinite)
        );
        assert!(matches!(
            pose_from_parts([0.0; 3], [0.0, 0.0, 0.0, 2.0]),
            Err(PoseError::NotOrthonormal { .. })
        ));
    }
}
