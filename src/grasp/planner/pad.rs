//! What a finger pad feels where it touches: the contact normals the friction cone (eq. 3)
//! and P1 read, and the torsional grip P4 reads, from the recovered points under the pad.
//! Part of `plan`'s scoring (`super::Context`), kept apart so the planner's flow reads on
//! its own.

use super::{Context, WALL_BAND_M};
use crate::geometry::{Isometry3, Point3, Vector3};
use crate::grasp::mass::{contact_patch_radius_m, PadGrip};
use crate::grasp::patch::patch_normal;
use crate::grasp::Contact;

/// Radius of the patch whose mean normal is a contact's normal, as a fraction of the pad's
/// larger side (see `Context::pad_normal`).
const PAD_FOOTPRINT: f64 = 0.25;

/// Points whose normal is within 60° of facing the pad count towards its normal; the
/// side faces of a small part (a handle's edges, at 90°) are left out.
const FACING_COS: f64 = 0.5;

impl Context<'_> {
    /// The normal a finger pad feels at `contact` when pushing along `push`: the mean normal
    /// of the recovered points within [`PAD_FOOTPRINT`] of the pad's size that face the pad.
    /// One recovered normal carries the noise of a single pSDF cell (a median error near 20°
    /// on a cup seen at 55–70° incidence); the mean over the footprint is within the
    /// friction cone's half-angle where the surface is. The whole pad would be too wide: on
    /// a 12 mm handle it spans the curve up to where the observed surface ends, and tilts
    /// the mean towards the cameras. Points on the far side of a thin wall face away and
    /// are left out.
    pub(super) fn pad_normal(&self, contact: &Point3, push: &Vector3) -> Option<Vector3> {
        self.facing_normal_sum(contact, push, self.pad_footprint_m())
            .try_normalize(1e-9)
    }

    /// The normal of the surface under the whole pad at `contact` ([`patch_normal`]).
    pub(super) fn patch_normal(
        &self,
        contact: &Point3,
        push: &Vector3,
        tcp: &Isometry3,
    ) -> Option<Vector3> {
        patch_normal(
            &self.scene.index,
            self.surface,
            &self.gripper.pad,
            contact,
            push,
            tcp,
        )
    }

    /// The pads' grip at these contacts: torsional friction over the smaller of the two
    /// patches the pads press on (`mass::contact_patch_radius_m`).
    pub(super) fn pad_grip(
        &self,
        contacts: &[Contact],
        line: &Vector3,
        tcp: &Isometry3,
    ) -> PadGrip {
        let radius_m = contacts
            .iter()
            .zip([*line, -*line])
            .map(|(c, push)| {
                contact_patch_radius_m(
                    &self.scene.index,
                    &self.surface.points,
                    &self.gripper.pad,
                    &c.point,
                    &push,
                    tcp,
                    self.grip.torsion_radius_m,
                )
            })
            .fold(f64::INFINITY, f64::min);
        PadGrip {
            torsion_radius_m: radius_m,
            ..self.grip
        }
    }

    /// Radius of the patch a pad feels, metres.
    pub(super) fn pad_footprint_m(&self) -> f64 {
        PAD_FOOTPRINT * self.gripper.pad.width_m.max(self.gripper.pad.height_m)
    }

    /// Sum of the recovered normals within `radius_m` of `contact` that face a pad pushing
    /// along `push` (within 60°).
    pub(super) fn facing_normal_sum(
        &self,
        contact: &Point3,
        push: &Vector3,
        radius_m: f64,
    ) -> Vector3 {
        self.scene
            .index
            .within(contact, radius_m)
            .iter()
            .map(|&(j, _)| self.surface.normals[j])
            .filter(|n| n.dot(push) < -FACING_COS)
            .fold(Vector3::zeros(), |acc, n| acc + n)
    }

    /// The normal of a contact on a wall under a seen lower rim: the seen surface's normal
    /// next to it ([`Self::pad_normal`], which may reach over the rim) made level, as the
    /// wall is. A wall triangle's own normal follows the rim's marching-cubes steps and is
    /// tens of degrees off along a thin shaft.
    pub(super) fn wall_normal(&self, contact: &Point3, push: &Vector3) -> Option<Vector3> {
        let n = self.facing_normal_sum(contact, push, WALL_BAND_M.max(self.pad_footprint_m()));
        (n - self.up * self.up.dot(&n)).try_normalize(1e-9)
    }
}
