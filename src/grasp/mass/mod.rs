//! P4, our criterion beyond the paper: can the pads hold the object's weight at this grasp?
//!
//! The paper's eq. 2 has no mass term: its stability came from grasps that happened to lie
//! near the centre of mass. A task region far from it (a hammer's handle end) lets the
//! object turn in the hand, so we estimate the mass distribution and score the grasp by the
//! load its two soft-finger pads must carry.
//!
//! - **Volume.** The completed shape (the reconstruction and its walls down to the table,
//!   `support`) is integrated in vertical columns on a grid over its footprint: each
//!   column's ray crossings pair up into solid intervals, and a column still inside when it
//!   reaches the table is solid down to the lowest observed surface within 2 cm (how far
//!   down its sides were seen), or to the table where that is within 3 mm of it. A cup's
//!   inside is seen from above, so its cavity is not counted. Where the fusion saw through
//!   a column (free space under a raised blade or handle, seen from the side), that part is
//!   carved away (`PlanningScene::carve_free_space`). Filling every unseen underside to the
//!   table gave a spatula lying on its tilted blade twice the volume estimated now (213
//!   against 109 cm³), and P4 refused every grasp on it. Departure: the paper has no mass.
//! - **Shells.** A part the class file calls a shell (`shell_thickness_m`: a cup's wall, a
//!   dustpan's sheet, a spoon's bowl) is weighed by its recovered surface instead
//!   ([`shell_samples`], in [`volume`]): each triangle stands for the wall behind it, as thick as the class
//!   says, or half the gap to the wall's other side where both were seen. Columns through a
//!   deep cup miss the floor and the lower walls no camera saw into (a tall cup weighed half
//!   its mass); a surface times a thickness does not depend on seeing the inside.
//! - **Density.** Each interval takes a density from a caller-supplied function of its
//!   midpoint: the class's per-part densities via the nearest skeleton link
//!   (`keypoints::ClassDef::density_at`), or a uniform [`UNIFORM_DENSITY_KG_M3`] when no
//!   class densities are given (the estimate says which).
//! - **Load.** The weight times the lift's load factor (1.06 g by default: gravity and the
//!   peak of a 10 cm lift in 1 s on a minimum-jerk profile)
//!   acts at the centre of mass. Its torque about the contacts' midpoint splits into the
//!   component along the contact line, which only the pads' torsional friction resists
//!   ((2/3)·μ·r per newton each, r = the equivalent-disc radius of the patch the pad presses
//!   on, [`contact_patch_radius_m`], at least the gripper file's `torsion_radius_m`), and the
//!   rest, the tilting torque. The pads' pressure carries that first, up to F·r each (the
//!   centre of pressure moved to the patch's rim, as `eval::hold` and the rigid-body judge
//!   find); only what is left needs a couple of tangential forces across the fingers, on
//!   top of half the weight each. Without the pressure moment a thin plate pinched across
//!   its 2 mm could carry almost no tilt, and P4 refused grasps that hold. Each pad is
//!   squeezed with the gripper's rated force less half the weight's component along the line.
//!   The utilisation u of the worse pad's elliptic limit surface, `(t/μλ)² + (τ/μ_t λ)²`,
//!   gives `P4 = 1 − u` (0 when u ≥ 1: the pads cannot hold it).
//!
//! P4 depends on size and gravity: it is physical, not invariant like T_i (H3).

mod volume;

pub use volume::{shell_samples, volume_samples, VolumeSample};

use crate::geometry::{Point3, Vector3};
#[cfg(test)]
use {super::support::ClosingMesh, crate::geometry::Plane};

/// Standard gravity, m/s².
pub const GRAVITY_M_S2: f64 = 9.81;

/// Density assumed when no part densities are known (water; most household plastics and
/// woods are within a factor of two), kg/m³.
pub const UNIFORM_DENSITY_KG_M3: f64 = 1000.0;

/// Where the estimated densities came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DensitySource {
    /// The class file's per-part densities.
    ClassParts,
    /// [`UNIFORM_DENSITY_KG_M3`] everywhere.
    Uniform,
}

/// The object's estimated mass and centre of mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassEstimate {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass, world frame.
    pub centre_of_mass: Point3,
    /// Volume of the completed shape, m³.
    pub volume_m3: f64,
    /// Where the densities came from.
    pub source: DensitySource,
}

impl MassEstimate {
    /// Integrates `density_kg_m3` over the samples; `None` when there is no volume.
    pub fn from_samples(
        samples: &[VolumeSample],
        density_kg_m3: impl Fn(&Point3) -> f64,
        source: DensitySource,
    ) -> Option<MassEstimate> {
        let (mut mass_kg, mut moment, mut volume_m3) = (0.0, Vector3::zeros(), 0.0);
        for s in samples {
            let m = density_kg_m3(&s.point).max(0.0) * s.volume_m3;
            mass_kg += m;
            moment += s.point.coords * m;
            volume_m3 += s.volume_m3;
        }
        (mass_kg > 0.0 && mass_kg.is_finite()).then(|| MassEstimate {
            mass_kg,
            centre_of_mass: Point3::from(moment / mass_kg),
            volume_m3,
            source,
        })
    }
}

/// The hand's side of P4: what the pads can give.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PadGrip {
    /// Squeeze of each pad, newtons (the gripper's rated force).
    pub force_n: f64,
    /// Coulomb friction coefficient of the pads.
    pub friction_coefficient: f64,
    /// Soft-finger patch radius for torsional friction, metres: the gripper file's
    /// `torsion_radius_m` for a contact of unknown extent, or the radius of the patch the pad
    /// presses on ([`contact_patch_radius_m`]).
    pub torsion_radius_m: f64,
}

/// Surface points within this distance of a contact along the push press on the pad: its
/// 1 mm of rubber, as the evaluation's judge takes it, metres.
const PATCH_COMPLIANCE_M: f64 = 0.001;

/// Fewest surface points under a pad from which its patch's extent is measured.
const PATCH_MIN_POINTS: usize = 4;

/// The equivalent-disc radius of the patch a pad presses on at `contact` (pushing along
/// `push`, its face spanned by the axes x and z of `world_from_tcp`): the recovered points inside the pad's
/// rectangle within the pad's compliance of the contact along the push, whose spread along
/// each pad axis gives the side of a uniform rectangle (side = √(12·variance)), clipped to the
/// pad. The radius is √(area/π), at least `floor_m` (the gripper file's soft-finger radius,
/// for a patch too small or too sparse to measure) and at most half the pad's smaller side.
///
/// A flat face under the whole pad (a hammer's head) turns the object far less easily than
/// the strip a round handle gives; a fixed radius would refuse the first as if it were the
/// second.
pub fn contact_patch_radius_m(
    index: &crate::geometry::neighbours::PointIndex,
    points: &[Point3],
    pad: &super::gripper::PadSpec,
    contact: &Point3,
    push: &Vector3,
    world_from_tcp: &crate::geometry::Isometry3,
    floor_m: f64,
) -> f64 {
    let pad_x = world_from_tcp.rotation * Vector3::x();
    let pad_z = world_from_tcp.rotation * Vector3::z();
    let cap_m = 0.5 * pad.width_m.min(pad.height_m);
    let reach_m = 0.5 * pad.width_m.hypot(pad.height_m) + PATCH_COMPLIANCE_M;
    let mut uv = Vec::new();
    for (j, _) in index.within(contact, reach_m) {
        let d = points[j] - contact;
        let (u, v) = (d.dot(&pad_x), d.dot(&pad_z));
        if u.abs() <= pad.width_m / 2.0
            && v.abs() <= pad.height_m / 2.0
            && d.dot(push).abs() <= PATCH_COMPLIANCE_M
        {
            uv.push((u, v));
        }
    }
    if uv.len() < PATCH_MIN_POINTS {
        return floor_m.min(cap_m);
    }
    let n = uv.len() as f64;
    let side = |values: &mut dyn Iterator<Item = f64>, pad_side_m: f64| {
        let vals: Vec<f64> = values.collect();
        let mean = vals.iter().sum::<f64>() / n;
        let variance = vals.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        (12.0 * variance).sqrt().min(pad_side_m)
    };
    let side_u = side(&mut uv.iter().map(|p| p.0), pad.width_m);
    let side_v = side(&mut uv.iter().map(|p| p.1), pad.height_m);
    (side_u * side_v / std::f64::consts::PI)
        .sqrt()
        .clamp(floor_m.min(cap_m), cap_m)
}

/// P4 for contacts `a` and `b` (world frame) holding `mass` under `down · acceleration`:
/// `1 − u` of the worse pad (module header), 0 when the pads cannot hold it.
pub fn p4_hold(
    a: &Point3,
    b: &Point3,
    mass: &MassEstimate,
    down: &Vector3,
    acceleration_m_s2: f64,
    grip: &PadGrip,
) -> f64 {
    let utilisation = hold_utilisation(a, b, mass, down, acceleration_m_s2, grip);
    if utilisation.is_finite() {
        (1.0 - utilisation).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The worse pad's limit-surface utilisation (≤ 1 holds; infinite when a pad is unloaded).
pub fn hold_utilisation(
    a: &Point3,
    b: &Point3,
    mass: &MassEstimate,
    down: &Vector3,
    acceleration_m_s2: f64,
    grip: &PadGrip,
) -> f64 {
    let lever = a - b;
    let Some(line) = lever.try_normalize(1e-9) else {
        return f64::INFINITY;
    };
    let weight = down * (mass.mass_kg * acceleration_m_s2);
    let midpoint = Point3::from((a.coords + b.coords) / 2.0);
    let torque = (mass.centre_of_mass - midpoint).cross(&weight);
    let torsion_nm = torque.dot(&line).abs();
    let torque_across = torque - line * torque.dot(&line);
    // The pads' pressure carries the tilting torque first: each flat pad can move its centre
    // of pressure to the rim of its patch, a moment of up to F·r at no cost in friction.
    // Only the rest needs the friction couple across the fingers, which a thin plate (2 mm
    // between the pads) can hardly give.
    let tilt_capacity_nm = grip.force_n * 2.0 * grip.torsion_radius_m;
    let torque_across =
        torque_across * (1.0 - tilt_capacity_nm / torque_across.norm().max(1e-12)).max(0.0);
    // The couple ±q at a and b whose moment (a − b) × q cancels the torque across the line.
    let q = -lever.cross(&torque_across) / lever.norm_squared();
    let weight_across = weight - line * weight.dot(&line);
    let tangential_n = (-weight_across / 2.0 + q)
        .norm()
        .max((-weight_across / 2.0 - q).norm());
    let normal_n = grip.force_n - weight.dot(&line).abs() / 2.0;
    if normal_n <= 0.0 {
        return f64::INFINITY;
    }
    let mu = grip.friction_coefficient;
    let mu_t = 2.0 / 3.0 * mu * grip.torsion_radius_m;
    let slide = tangential_n / (mu * normal_n);
    let turn = (torsion_nm / 2.0) / (mu_t * normal_n);
    slide.hypot(turn)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::TriMesh;
    use crate::grasp::analytic::box_on_table;

    fn closing(mesh: &TriMesh) -> ClosingMesh {
        ClosingMesh::new(mesh, &Plane::table_z0()).unwrap()
    }

    const GRIP: PadGrip = PadGrip {
        force_n: 70.0,
        friction_coefficient: 0.5,
        torsion_radius_m: 0.004,
    };

    #[test]
    fn a_box_has_its_volume_and_centre() {
        let mesh = box_on_table([0.1, 0.04, 0.03], [0.2, -0.1]);
        let samples = volume_samples(&closing(&mesh), &Plane::table_z0());
        let m = MassEstimate::from_samples(&samples, |_| 1000.0, DensitySource::Uniform).unwrap();
        // The grid's cells straddle the box's edges: within 5 % of 120 cm³.
        assert!((m.volume_m3 - 1.2e-4).abs() < 6e-6, "{}", m.volume_m3);
        assert!((m.mass_kg - 0.12).abs() < 0.006);
        let c = m.centre_of_mass;
        assert!((c.x - 0.2).abs() < 1e-3 && (c.y + 0.1).abs() < 1e-3, "{c}");
        assert!((c.z - 0.015).abs() < 1e-3, "{c}");
    }

    #[test]
    fn densities_move_the_centre_of_mass() {
        // A 20 cm bar; its +x half ten times as dense: the centre moves to x = +4.1 cm.
        let mesh = box_on_table([0.2, 0.02, 0.02], [0.0, 0.0]);
        let samples = volume_samples(&closing(&mesh), &Plane::table_z0());
        let m = MassEstimate::from_samples(
            &samples,
            |p| if p.x > 0.0 { 10000.0 } else { 1000.0 },
            DensitySource::ClassParts,
        )
        .unwrap();
        let expected = (10.0 * 0.05 - 0.05) / 11.0;
        assert!(
            (m.centre_of_mass.x - expected).abs() < 2e-3,
            "{}",
            m.centre_of_mass
        );
    }

    #[test]
    fn a_raised_plate_seen_from_above_is_not_filled_down_to_the_table() {
        // A 60 × 30 × 3 mm plate held 20 mm above the table, its underside never seen (the
        // mesh has no bottom face): 5.4 cm³, where filling to the table would give 41 cm³.
        let mut mesh = box_on_table([0.06, 0.03, 0.003], [0.0, 0.0]);
        for v in &mut mesh.vertices {
            v.z += 0.02;
        }
        mesh.triangles.drain(0..2);
        let samples = volume_samples(&closing(&mesh), &Plane::table_z0());
        let m = MassEstimate::from_samples(&samples, |_| 1000.0, DensitySource::Uniform).unwrap();
        assert!(
            m.volume_m3 > 3.0e-6 && m.volume_m3 < 8.0e-6,
            "{} cm³",
            m.volume_m3 * 1e6
        );
        assert!(
            (m.centre_of_mass.z - 0.0215).abs() < 0.002,
            "{}",
            m.centre_of_mass
        );
        // A box standing on the table with the same open bottom is still solid to it.
        let mut mesh = box_on_table([0.03, 0.03, 0.03], [0.0, 0.0]);
        mesh.triangles.drain(0..2);
        let samples = volume_samples(&closing(&mesh), &Plane::table_z0());
        let m = MassEstimate::from_samples(&samples, |_| 1000.0, DensitySource::Uniform).unwrap();
        assert!((m.volume_m3 - 2.7e-5).abs() < 2.0e-6, "{}", m.volume_m3);
    }

    #[test]
    fn a_shell_weighs_its_wall_not_its_inside() {
        // A closed 30 mm cube seen from outside only, as a 2 mm shell: its 54 cm² of
        // surface times 2 mm, not its 27 cm³.
        let cube = box_on_table([0.03, 0.03, 0.03], [0.0, 0.0]);
        let samples = shell_samples(&closing(&cube), |_| Some(0.002));
        let volume_m3: f64 = samples.iter().map(|s| s.volume_m3).sum();
        assert!(
            (volume_m3 - 54e-4 * 0.002).abs() < 1e-8,
            "{} cm³",
            volume_m3 * 1e6
        );
        // Every piece lies inside the wall, 1 mm behind its face.
        assert!(samples.iter().all(|s| (s.point.z - 0.001).abs() < 1e-9
            || (s.point.z - 0.029).abs() < 1e-9
            || (s.point.x.abs() - 0.014).abs() < 1e-9
            || (s.point.y.abs() - 0.014).abs() < 1e-9));
        // A 3 mm plate seen from both faces, declared 4 mm thick: the 3 mm between the faces
        // once (5.4 cm³), and its rim strips at 4 mm (0.216 cm³ more), not 2 × 4 mm.
        let plate = box_on_table([0.06, 0.03, 0.003], [0.0, 0.0]);
        let samples = shell_samples(&closing(&plate), |_| Some(0.004));
        let volume_m3: f64 = samples.iter().map(|s| s.volume_m3).sum();
        assert!(
            (volume_m3 - (5.4e-6 + 0.18 * 0.003 * 0.004)).abs() < 1e-8,
            "{} cm³",
            volume_m3 * 1e6
        );
        // A solid part has no shell.
        assert!(shell_samples(&closing(&plate), |_| None).is_empty());
    }

    #[test]
    fn a_flat_face_gives_the_pad_a_wider_patch_than_a_thin_handle() {
        use crate::geometry::neighbours::PointIndex;
        use crate::geometry::Isometry3;
        use crate::grasp::analytic::{cylinder_on_table, sampled_surface};
        let pad = crate::grasp::PadSpec {
            width_m: 0.018,
            height_m: 0.018,
            friction_coefficient: 0.5,
            torsion_radius_m: 0.004,
        };
        // The pad faces −x (TCP y = +x), its face spanned by world y (TCP x) and −z (TCP z).
        let tcp = Isometry3::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 0.03),
            crate::grasp::candidates::tcp_rotation(&Vector3::x(), &-Vector3::z()),
        );
        let push = -Vector3::x();
        // A 25 mm-thick block: its +x face fills the whole 18 mm pad.
        let block = box_on_table([0.025, 0.1, 0.06], [0.0, 0.0]);
        let surface = sampled_surface(&block, 20000, 0.0, 3);
        let index = PointIndex::new(&surface.points);
        let contact = Point3::new(0.0125, 0.0, 0.03);
        let flat =
            contact_patch_radius_m(&index, &surface.points, &pad, &contact, &push, &tcp, 0.004);
        // An 18 × 18 mm square is a disc of 10.2 mm: capped at the pad's half side.
        assert!((flat - 0.009).abs() < 1e-9, "{flat}");
        // An upright 6 mm-radius rod touches the pad along a strip 2·√(2·6·1) = 6.9 mm wide.
        let rod = cylinder_on_table(0.006, 0.06, 64);
        let surface = sampled_surface(&rod, 20000, 0.0, 3);
        let index = PointIndex::new(&surface.points);
        let contact = Point3::new(0.006, 0.0, 0.03);
        let strip =
            contact_patch_radius_m(&index, &surface.points, &pad, &contact, &push, &tcp, 0.004);
        // √(18 × 6.9 / π) = 6.3 mm, within the sampling's spread.
        assert!(strip > 0.005 && strip < 0.0075, "{strip}");
        // Nothing under the pad: the gripper file's radius.
        let far = Point3::new(0.2, 0.0, 0.03);
        let none = contact_patch_radius_m(&index, &surface.points, &pad, &far, &push, &tcp, 0.004);
        assert_eq!(none, 0.004);
    }

    #[test]
    fn p4_falls_with_the_offset_of_the_centre_of_mass() {
        let mass = |x: f64, kg: f64| MassEstimate {
            mass_kg: kg,
            centre_of_mass: Point3::new(x, 0.0, 0.01),
            volume_m3: 1e-4,
            source: DensitySource::Uniform,
        };
        let (a, b) = (Point3::new(0.0, 0.01, 0.01), Point3::new(0.0, -0.01, 0.01));
        let down = -Vector3::z();
        let g = 1.5 * 9.81;
        // Centred 100 g: only the weight's tangential share, 0.74 N of 35 N available.
        let centred = p4_hold(&a, &b, &mass(0.0, 0.1), &down, g, &GRIP);
        assert!(
            (centred - (1.0 - 0.1 * g / 2.0 / 35.0)).abs() < 1e-9,
            "{centred}"
        );
        // 500 g held 10 cm off its centre: 0.74 N·m of torsion against 0.19 N·m.
        assert_eq!(p4_hold(&a, &b, &mass(0.1, 0.5), &down, g, &GRIP), 0.0);
        let near = p4_hold(&a, &b, &mass(0.01, 0.5), &down, g, &GRIP);
        let far = p4_hold(&a, &b, &mass(0.02, 0.5), &down, g, &GRIP);
        assert!(near > far && far > 0.0, "{near} {far}");
        // Coincident contacts cannot hold anything.
        assert_eq!(p4_hold(&a, &a, &mass(0.0, 0.1), &down, g, &GRIP), 0.0);
    }

    #[test]
    fn the_pads_pressure_carries_the_tilt_of_a_plate_pinched_across_its_thickness() {
        // A plate pinched from above and below across 2 mm, its 100 g centre 5 cm to the
        // side: 0.074 N·m of tilt, which the two 4 mm pads carry by pressure (up to
        // 2 · 70 N · 4 mm = 0.56 N·m). A friction couple across 2 mm would need 37 N.
        let (a, b) = (Point3::new(0.0, 0.0, 0.011), Point3::new(0.0, 0.0, 0.009));
        let down = -Vector3::z();
        let g = 1.5 * 9.81;
        let plate = |x: f64, kg: f64| MassEstimate {
            mass_kg: kg,
            centre_of_mass: Point3::new(x, 0.0, 0.01),
            volume_m3: 1e-5,
            source: DensitySource::Uniform,
        };
        let light = p4_hold(&a, &b, &plate(0.05, 0.1), &down, g, &GRIP);
        assert!(light > 0.99, "{light}");
        // 1 kg 10 cm out: 1.47 N·m, more than the pads' pressure can take.
        assert_eq!(p4_hold(&a, &b, &plate(0.1, 1.0), &down, g, &GRIP), 0.0);
    }
}
