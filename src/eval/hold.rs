//! Quasi-static hold test of a two-finger grasp: can two soft-finger contacts, squeezed with
//! the gripper's force, carry the object's weight (with the lift's margin)?
//!
//! The model (sec. IV-A's "lift 10 cm and hold for 10 s", made quasi-static):
//! - Each finger pushes along its closing direction `d` (−y for the +y finger, +y for the
//!   other) with the grip force `F`; its contact force on the object is `F·d + s`, where `s ⊥ y`
//!   is the reaction the rigid finger structure supplies, plus a torsional moment about the
//!   contact normal (soft finger).
//! - The load is the weight times `load_factor` (the judge's default is the lift that the
//!   rigid-body judge simulates: 10 cm in 1 s on a minimum-jerk profile, peak 0.06 g).
//! - The two contacts are statically indeterminate. We fix the indeterminacy the way a
//!   symmetric coupled jaw does: the axial load (along y) and the torsion are split equally
//!   between the two identical pads, the in-plane load shares are `−G⊥/2 ± q`; the three
//!   unknowns (`q` in the plane ⊥ y and the total torsion) then follow from the torque balance
//!   about the contacts' midpoint, a 3×3 linear system.
//! - Each contact must then lie inside its soft-finger limit surface (elliptic, as in the
//!   usual soft-finger model): `(t/(μλ))² + (τ/(μ_t λ))² ≤ 1`, with λ the normal force, t the
//!   tangential force, τ the torsion and `μ_t = (2/3)·μ·a` the torsional coefficient of a
//!   uniform-pressure disc of radius `a` (the contact patch). The largest of these two
//!   "utilisations" decides: ≤ 1 holds.
//! - Moments from shifting pressure inside a patch (tilting the object against a flat pad)
//!   carry the tilting part of the torque (about axes across the contact normals) first:
//!   each pad gives up to `F·a`, its centre of pressure moved to the rim of its patch, at no
//!   cost in friction; only the rest goes to the friction couple across the fingers. Leaving
//!   them out made every grasp of a thin plate fail, since a couple across 2 mm of
//!   thickness needs enormous friction, where a flat pad on the plate holds it (the
//!   rigid-body judge of `eval::physics` holds such grasps).

use crate::geometry::{Point3, Vector3};
use nalgebra::Matrix3;

/// One contact as the hold test sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldContact {
    /// Contact centre, world frame, metres.
    pub point: Point3,
    /// Outward unit surface normal of the object there.
    pub normal: Vector3,
    /// Direction the finger pushes in (unit), world frame.
    pub push: Vector3,
    /// Radius of the contact patch, metres (sets the torsional friction).
    pub patch_radius_m: f64,
}

/// The load and the hand's capabilities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldLoad {
    /// Object mass, kg.
    pub mass_kg: f64,
    /// Centre of mass, world frame.
    pub centre_of_mass: Point3,
    /// Unit vector of gravity (down).
    pub down: Vector3,
    /// Gravity plus lift margin, m/s².
    pub acceleration_m_s2: f64,
    /// Squeeze force of each finger, newtons.
    pub grip_force_n: f64,
    /// Coulomb friction coefficient μ.
    pub friction_coefficient: f64,
}

/// Forces at one contact, and how much of its friction they use.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ContactLoad {
    /// Normal force, newtons (negative: the contact would have to pull).
    pub normal_n: f64,
    /// Tangential force needed, newtons.
    pub tangential_n: f64,
    /// Tangential force available, μλ, newtons.
    pub tangential_available_n: f64,
    /// Torsion about the normal needed, N·m.
    pub torsion_nm: f64,
    /// Torsion available, μ_t λ, N·m.
    pub torsion_available_nm: f64,
    /// Utilisation of the elliptic limit surface (≤ 1 holds).
    pub utilisation: f64,
}

/// Result of the hold test.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HoldAnalysis {
    /// Weight times the load factor, newtons.
    pub load_n: f64,
    /// Grip force per finger, newtons.
    pub grip_force_n: f64,
    /// Per contact, in the order given.
    pub contacts: Vec<ContactLoad>,
    /// Largest utilisation over the contacts (≤ 1 holds).
    pub utilisation: f64,
    /// Largest utilisation with no load at all: > 1 means a contact is outside the friction
    /// cone of the finger's push, whatever the object weighs.
    pub unloaded_utilisation: f64,
}

impl HoldAnalysis {
    /// True when every contact stays inside its limit surface.
    pub fn holds(&self) -> bool {
        self.utilisation <= 1.0
    }
}

/// Why the hold problem has no answer at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldFailure {
    /// The two contacts coincide or their line is parallel to the closing plane; the
    /// torque balance is singular.
    Degenerate,
}

/// Solves the two-contact hold problem described in the module header.
pub fn analyse_hold(
    contacts: &[HoldContact; 2],
    load: &HoldLoad,
) -> Result<HoldAnalysis, HoldFailure> {
    let loaded = solve(contacts, load, load.mass_kg * load.acceleration_m_s2)?;
    let unloaded = solve(contacts, load, 0.0)?;
    let utilisation = loaded.iter().map(|c| c.utilisation).fold(0.0, f64::max);
    let unloaded_utilisation = unloaded.iter().map(|c| c.utilisation).fold(0.0, f64::max);
    Ok(HoldAnalysis {
        load_n: load.mass_kg * load.acceleration_m_s2,
        grip_force_n: load.grip_force_n,
        contacts: loaded.to_vec(),
        utilisation,
        unloaded_utilisation,
    })
}

fn solve(
    contacts: &[HoldContact; 2],
    load: &HoldLoad,
    weight_n: f64,
) -> Result<[ContactLoad; 2], HoldFailure> {
    let [a, b] = contacts;
    // The closing axis y points from the +y finger's push backwards: a pushes along −y.
    let y = (b.push - a.push)
        .try_normalize(1e-9)
        .ok_or(HoldFailure::Degenerate)?;
    let g = load.down * weight_n;
    let g_axial = g.dot(&y);
    let g_perp = g - y * g_axial;
    // Axial load split equally: a pushes along −y, b along +y.
    let f_a0 = a.push * (load.grip_force_n + g_axial / 2.0) - g_perp / 2.0;
    let f_b0 = b.push * (load.grip_force_n - g_axial / 2.0) - g_perp / 2.0;
    let origin = Point3::from((a.point.coords + b.point.coords) / 2.0);
    let ra = a.point - origin;
    let rb = b.point - origin;
    let t0 = ra.cross(&f_a0) + rb.cross(&f_b0) + (load.centre_of_mass - origin).cross(&g);
    // Torsion axes oriented along +y so that equal shares add up.
    let orient = |n: Vector3| if n.dot(&y) < 0.0 { -n } else { n };
    let (ua, ub) = (orient(a.normal), orient(b.normal));
    // The pads' pressure moments take the tilting part of the torque first, up to what
    // moving each centre of pressure to its patch's rim gives; friction carries the rest.
    let torsion_axis = (ua + ub).try_normalize(1e-9).unwrap_or(y);
    let tilt_needed = -(t0 - torsion_axis * t0.dot(&torsion_axis));
    let tilt_capacity_nm = load.grip_force_n * (a.patch_radius_m + b.patch_radius_m);
    let pad_moment = if tilt_needed.norm() <= tilt_capacity_nm {
        tilt_needed
    } else {
        tilt_needed * (tilt_capacity_nm / tilt_needed.norm())
    };
    let t0 = t0 + pad_moment;
    let e1 = y
        .cross(&Vector3::x())
        .try_normalize(1e-6)
        .unwrap_or_else(|| {
            y.cross(&Vector3::z()).normalize() // y is along x: z is then perpendicular
        });
    let e2 = y.cross(&e1);
    let lever = a.point - b.point;
    let m = Matrix3::from_columns(&[lever.cross(&e1), lever.cross(&e2), (ua + ub) / 2.0]);
    let x = m
        .try_inverse()
        .filter(|_| m.determinant().abs() > 1e-12)
        .ok_or(HoldFailure::Degenerate)?
        * (-t0);
    let q = e1 * x[0] + e2 * x[1];
    let torsion_each = x[2].abs() / 2.0;
    let mu = load.friction_coefficient;
    let one = |c: &HoldContact, f: Vector3| {
        let inward = -c.normal;
        let normal_n = f.dot(&inward);
        let tangential_n = (f - inward * normal_n).norm();
        let mu_t = 2.0 / 3.0 * mu * c.patch_radius_m;
        let (tangential_available_n, torsion_available_nm) =
            (mu * normal_n.max(0.0), mu_t * normal_n.max(0.0));
        let ratio = |need: f64, have: f64| {
            if need <= 1e-12 {
                0.0
            } else if have <= 0.0 {
                f64::INFINITY
            } else {
                need / have
            }
        };
        let utilisation = if normal_n <= 0.0 {
            f64::INFINITY
        } else {
            ratio(tangential_n, tangential_available_n)
                .hypot(ratio(torsion_each, torsion_available_nm))
        };
        ContactLoad {
            normal_n,
            tangential_n,
            tangential_available_n,
            torsion_nm: torsion_each,
            torsion_available_nm,
            utilisation,
        }
    };
    Ok([one(a, f_a0 + q), one(b, f_b0 - q)])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(width_m: f64, tilt_rad: f64, patch_m: f64) -> [HoldContact; 2] {
        // Closing along world x, contacts at ±width/2; normals tilted about z by `tilt`.
        let (s, c) = tilt_rad.sin_cos();
        [
            HoldContact {
                point: Point3::new(width_m / 2.0, 0.0, 0.1),
                normal: Vector3::new(c, s, 0.0),
                push: -Vector3::x(),
                patch_radius_m: patch_m,
            },
            HoldContact {
                point: Point3::new(-width_m / 2.0, 0.0, 0.1),
                normal: Vector3::new(-c, s, 0.0),
                push: Vector3::x(),
                patch_radius_m: patch_m,
            },
        ]
    }

    fn load(mass_kg: f64, com: Point3) -> HoldLoad {
        HoldLoad {
            mass_kg,
            centre_of_mass: com,
            down: -Vector3::z(),
            acceleration_m_s2: 1.5 * 9.81,
            grip_force_n: 70.0,
            friction_coefficient: 0.5,
        }
    }

    #[test]
    fn centred_load_needs_half_the_weight_per_finger() {
        let a = analyse_hold(
            &pair(0.06, 0.0, 0.006),
            &load(0.4, Point3::new(0.0, 0.0, 0.05)),
        )
        .unwrap();
        let w = 0.4 * 1.5 * 9.81;
        for c in &a.contacts {
            assert!((c.tangential_n - w / 2.0).abs() < 1e-9, "{c:?}");
            assert!((c.normal_n - 70.0).abs() < 1e-9);
            assert!(c.torsion_nm < 1e-9);
        }
        assert!(a.holds());
        // 2·μ·F = 70 N of friction: 5 kg × 14.7 m/s² = 73.6 N slips.
        let heavy = analyse_hold(&pair(0.06, 0.0, 0.006), &load(5.0, Point3::origin())).unwrap();
        assert!(!heavy.holds());
    }

    #[test]
    fn offset_centre_of_mass_loads_the_torsion() {
        // COM 0.1 m along y from the contact axis: torque m·a·0.1 about x, the closing axis.
        let a = analyse_hold(
            &pair(0.03, 0.0, 0.006),
            &load(0.3, Point3::new(0.0, 0.1, 0.1)),
        )
        .unwrap();
        let torque = 0.3 * 1.5 * 9.81 * 0.1;
        let per_finger = a.contacts[0].torsion_nm;
        assert!((2.0 * per_finger - torque).abs() < 1e-9);
        // μ_t λ = (2/3)·0.5·0.006·70 = 0.14 N·m per pad, far below 0.22 N·m each.
        assert!(!a.holds(), "{a:?}");
        let near = analyse_hold(
            &pair(0.03, 0.0, 0.006),
            &load(0.3, Point3::new(0.0, 0.01, 0.1)),
        )
        .unwrap();
        assert!(near.holds(), "{near:?}");
    }

    #[test]
    fn tilted_normals_leave_the_friction_cone() {
        // μ = 0.5: cone half-angle atan(0.5) = 26.6°.
        let inside = analyse_hold(
            &pair(0.05, 20f64.to_radians(), 0.006),
            &load(0.0, Point3::origin()),
        )
        .unwrap();
        assert!((inside.unloaded_utilisation - 20f64.to_radians().tan() / 0.5).abs() < 1e-9);
        let outside = analyse_hold(
            &pair(0.05, 35f64.to_radians(), 0.006),
            &load(0.0, Point3::origin()),
        )
        .unwrap();
        assert!(outside.unloaded_utilisation > 1.0);
        assert!(!outside.holds());
    }

    #[test]
    fn coincident_contacts_are_degenerate() {
        let mut p = pair(0.0, 0.0, 0.006);
        p[1].point = p[0].point;
        assert_eq!(
            analyse_hold(&p, &load(0.1, Point3::origin())),
            Err(HoldFailure::Degenerate)
        );
    }
}
