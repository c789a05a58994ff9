//! Local optimisation of the best candidate (sec. III-D): rounds of perturbations in rotation
//! about and position along the TCP axes, the steps halved each round, keeping improvements.
//!
//! Each round tries the 12 neighbours (±step about/along x, y, z) of the current grasp,
//! re-closes and re-scores each (in parallel, results collected in a fixed order) and moves
//! to the best one if it scores higher. Moves along y only re-centre, since closing
//! re-centres the TCP between the contacts; they are kept for symmetry with other hands.

use super::{DropReason, Grasp};
use crate::geometry::{Isometry3, Vector3};
use nalgebra::{Translation3, Unit, UnitQuaternion};
use rayon::prelude::*;

/// The 12 perturbed poses of one round, in a fixed order.
pub(crate) fn neighbours(
    pose: &Isometry3,
    rotation_step_rad: f64,
    position_step_m: f64,
) -> Vec<Isometry3> {
    let mut out = Vec::with_capacity(12);
    for axis in [Vector3::x(), Vector3::y(), Vector3::z()] {
        for sign in [1.0, -1.0] {
            let rotation = UnitQuaternion::from_axis_angle(
                &Unit::new_unchecked(axis),
                sign * rotation_step_rad,
            );
            out.push(pose * Isometry3::from_parts(Translation3::identity(), rotation));
            out.push(pose * Isometry3::from(Translation3::from(axis * sign * position_step_m)));
        }
    }
    out
}

/// Runs `rounds` rounds from `start`; returns the best grasp found and how many neighbours
/// were evaluated.
pub(crate) fn optimise<F>(
    start: Grasp,
    rounds: usize,
    rotation_step_rad: f64,
    position_step_m: f64,
    evaluate: F,
) -> (Grasp, usize)
where
    F: Fn(&Isometry3) -> Result<Grasp, DropReason> + Sync,
{
    let mut current = start;
    let mut evaluated = 0;
    let (mut rot, mut pos) = (rotation_step_rad, position_step_m);
    for _ in 0..rounds {
        let candidates = neighbours(&current.world_from_tcp, rot, pos);
        evaluated += candidates.len();
        let results: Vec<Option<Grasp>> = candidates
            .par_iter()
            .map(|pose| evaluate(pose).ok())
            .collect();
        let best = results
            .into_iter()
            .flatten()
            .fold(None::<Grasp>, |best, g| match best {
                Some(b) if b.score.total >= g.score.total => Some(b),
                _ => Some(g),
            });
        if let Some(b) = best {
            if b.score.total > current.score.total + 1e-12 {
                current = b;
            }
        }
        rot /= 2.0;
        pos /= 2.0;
    }
    (current, evaluated)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbours_step_about_and_along_tcp_axes() {
        let pose = Isometry3::translation(0.1, 0.0, 0.2);
        let n = neighbours(&pose, 0.2, 0.005);
        assert_eq!(n.len(), 12);
        // Second entry: +5 mm along the TCP x axis.
        assert!((n[1].translation.vector - Vector3::new(0.105, 0.0, 0.2)).norm() < 1e-12);
        // Rotations keep the origin and turn by exactly 0.2 rad.
        assert!((n[0].translation.vector - pose.translation.vector).norm() < 1e-12);
        assert!((n[0].rotation.angle() - 0.2).abs() < 1e-12);
    }
}
