//! Procedural long tools lying on the table along x, handle toward −x and working end
//! toward +x: screwdriver, hammer, brush, dustpan, spoon. Parts touch face to face (no
//! overlap) except the spoon's neck, which sinks 2.5 mm into the bowl wall (≈ 0.3 % extra
//! mass) so the union has no gap a camera could see through.
//!
//! Keypoints (all on the handle's centre line unless stated):
//! - screwdriver: `handle_start` = butt end, `handle_end` = where the shaft leaves the
//!   handle, `tip` = end of the blade.
//! - hammer: `handle_start` = butt, `handle_end` = where the handle meets the head,
//!   `head` = centre of the striking face (the head's +y end).
//! - brush: `handle_start` = handle end, `handle_end` = where it meets the block, `head` =
//!   centre of the block's far (+x) face.
//! - dustpan: `handle_start` = handle end, `handle_end` = where it meets the back wall,
//!   `pan` = centre of the front lip (mid-thickness of the floor's front edge).
//! - spoon: `handle_start` = handle end, `handle_end` = the neck at the bowl, `bowl` = the
//!   tip of the bowl at rim height.
//!
//! Densities: steel 7850, wood 700, plastic 1100; a brush block of wood and bristles counts
//! as one solid of effective density 450 kg/m³.

use super::shapes::{cuboid, extrude_y, lathe, stitch, sweep, Assembly, Ring, Solid};
use super::{Built, Part};
use crate::geometry::{Point3, Vector3};

mod params;

use params::{Brush, Dustpan, Hammer, Screwdriver, Spoon};
use params::{BRUSHES, DUSTPANS, HAMMERS, SCREWDRIVERS, SPOONS};

const STEEL: f64 = 7850.0;
const WOOD: f64 = 700.0;
const PLASTIC: f64 = 1100.0;
const BRISTLE_BLOCK: f64 = 450.0;

fn parts(list: &[(&str, f64)]) -> Vec<Part> {
    list.iter()
        .map(|&(name, density_kg_m3)| Part {
            name: name.into(),
            density_kg_m3,
        })
        .collect()
}

fn keypoints(list: &[(&str, Point3)]) -> std::collections::BTreeMap<String, Point3> {
    list.iter().map(|&(n, p)| (n.to_string(), p)).collect()
}

fn mapped(mut solid: Solid, f: impl Fn(&Point3) -> Point3) -> Solid {
    solid.mesh.vertices.iter_mut().for_each(|v| *v = f(v));
    solid
}

/// Points evenly spaced from `a` to `b` (inclusive).
fn line(a: Point3, b: Point3, steps: usize) -> Vec<Point3> {
    (0..=steps)
        .map(|i| a + (b - a) * (i as f64 / steps as f64))
        .collect()
}

/// Builds screwdriver `instance`.
pub(super) fn screwdriver(instance: u32) -> Built {
    let p = &super::pick(&SCREWDRIVERS, "screwdriver", instance, Screwdriver::blend);
    let (handle, shaft, tip) = (0u16, 1u16, 2u16);
    let (r, l) = (p.handle_radius, p.handle_len);
    // Built along z (lathe axis), then laid along +x resting on the table.
    let mut profile = vec![
        (0.0, 0.0, handle),
        (0.7 * r, 0.0, handle),
        (0.92 * r, 0.004, handle),
        (r, 0.012, handle),
    ];
    let body = 12;
    for k in 1..body {
        let t = k as f64 / body as f64;
        let z = 0.012 + (l - 0.032) * t;
        profile.push((r + p.bulge * (std::f64::consts::PI * t).sin(), z, handle));
    }
    profile.extend([
        (r, l - 0.020, handle),
        (0.8 * r, l - 0.008, handle),
        (0.5 * r, l, handle),
        (0.0, l, handle),
    ]);
    let to_table = |v: &Point3| Point3::new(v.z, v.y, r - v.x);
    let mut assembly = Assembly::default();
    assembly.add(mapped(lathe(&profile, 64, 0.004), to_table));
    let s = p.shaft_radius;
    let shaft_end = l + p.shaft_len;
    let shaft_profile = [
        (0.0, l, shaft),
        (s, l, shaft),
        (s, shaft_end, shaft),
        (0.0, shaft_end, shaft),
    ];
    assembly.add(mapped(lathe(&shaft_profile, 32, 0.004), to_table));
    // Flat blade: from the round shaft to a wide, thin edge.
    let blade_len = 0.009;
    let segments = 32;
    let ellipse = |a: f64, b: f64, z: f64| {
        Ring::Loop(
            (0..segments)
                .map(|j| {
                    let phi = std::f64::consts::TAU * j as f64 / segments as f64;
                    Point3::new(b * phi.cos(), a * phi.sin(), z)
                })
                .collect(),
        )
    };
    let tip_end = shaft_end + blade_len;
    let blade = stitch(
        &[
            Ring::Pole(Point3::new(0.0, 0.0, shaft_end)),
            ellipse(s, s, shaft_end),
            ellipse(1.1 * s, 0.6 * s, shaft_end + 0.6 * blade_len),
            ellipse(1.15 * s, 0.25 * s, tip_end),
            Ring::Pole(Point3::new(0.0, 0.0, tip_end)),
        ],
        &[tip; 4],
    );
    assembly.add(mapped(blade, to_table));
    Built {
        assembly,
        parts: parts(&[
            ("handle", p.handle_density),
            ("shaft", STEEL),
            ("tip", STEEL),
        ]),
        keypoints: keypoints(&[
            ("handle_start", Point3::new(0.0, 0.0, r)),
            ("handle_end", Point3::new(l, 0.0, r)),
            ("tip", Point3::new(tip_end, 0.0, r)),
        ]),
    }
}

/// Builds hammer `instance`: steel head with its long axis along y, wooden handle along x
/// rising slightly from the butt on the table to the head's mid-height.
pub(super) fn hammer(instance: u32) -> Built {
    let p = &super::pick(&HAMMERS, "hammer", instance, Hammer::blend);
    let (handle, head) = (0u16, 1u16);
    let butt = Point3::new(0.0, 0.0, p.half_height);
    let neck = Point3::new(p.handle_len, 0.0, 0.5 * p.head_h);
    let steps = 60;
    let path = line(butt, neck, steps);
    // Swell at the grip, narrowing toward the head by `taper`.
    let half_axes: Vec<(f64, f64)> = (0..=steps)
        .map(|i| {
            let t = i as f64 / steps as f64;
            let k = if t < 0.1 {
                1.0
            } else {
                1.0 - (1.0 - p.taper) * (t - 0.1) / 0.9
            };
            (p.half_width * k, p.half_height * k.max(0.9))
        })
        .collect();
    let mut assembly = Assembly::default();
    assembly.add(sweep(&path, &half_axes, Vector3::z(), 48, handle));
    let (x0, x1) = (p.handle_len, p.handle_len + p.head_w);
    let c = 0.2 * p.head_w.min(p.head_h);
    let octagon = [
        (x0 + c, 0.0),
        (x1 - c, 0.0),
        (x1, c),
        (x1, p.head_h - c),
        (x1 - c, p.head_h),
        (x0 + c, p.head_h),
        (x0, p.head_h - c),
        (x0, c),
    ];
    assembly.add(extrude_y(
        &octagon,
        -0.5 * p.head_len,
        0.5 * p.head_len,
        head,
    ));
    Built {
        assembly,
        parts: parts(&[("handle", WOOD), ("head", STEEL)]),
        keypoints: keypoints(&[
            ("handle_start", butt),
            ("handle_end", neck),
            (
                "head",
                Point3::new(0.5 * (x0 + x1), 0.5 * p.head_len, 0.5 * p.head_h),
            ),
        ]),
    }
}

/// Builds brush `instance`: a block of bristles standing on the table, a handle sticking
/// out of its back face in the upper part.
pub(super) fn brush(instance: u32) -> Built {
    let p = &super::pick(&BRUSHES, "brush", instance, Brush::blend);
    let (handle, head) = (0u16, 1u16);
    let z = 0.7 * p.block_h;
    let start = Point3::new(0.0, 0.0, z);
    let end = Point3::new(p.handle_len, 0.0, z);
    let mut assembly = Assembly::default();
    assembly.add(sweep(
        &line(start, end, 60),
        &[(p.half_width, p.half_height); 61],
        Vector3::z(),
        48,
        handle,
    ));
    let x1 = p.handle_len + p.block_len;
    assembly.add(cuboid(
        Point3::new(p.handle_len, -0.5 * p.block_w, 0.0),
        Point3::new(x1, 0.5 * p.block_w, p.block_h),
        head,
    ));
    Built {
        assembly,
        parts: parts(&[("handle", WOOD), ("head", BRISTLE_BLOCK)]),
        keypoints: keypoints(&[
            ("handle_start", start),
            ("handle_end", end),
            ("head", Point3::new(x1, 0.0, 0.5 * p.block_h)),
        ]),
    }
}

/// Builds dustpan `instance`: floor plate, back wall, two side walls falling toward the
/// open front, and a handle out of the back wall.
pub(super) fn dustpan(instance: u32) -> Built {
    let p = &super::pick(&DUSTPANS, "dustpan", instance, Dustpan::blend);
    let (handle, pan) = (0u16, 1u16);
    let (w, t) = (p.width, p.wall);
    let x0 = p.handle_len;
    let x1 = x0 + p.depth;
    let mut assembly = Assembly::default();
    assembly.add(cuboid(
        Point3::new(x0, -0.5 * w, 0.0),
        Point3::new(x1, 0.5 * w, t),
        pan,
    ));
    assembly.add(cuboid(
        Point3::new(x0, -0.5 * w, t),
        Point3::new(x0 + t, 0.5 * w, p.back_h),
        pan,
    ));
    let side = [
        (x0 + t, t),
        (x1, t),
        (x1, t + p.front_h),
        (x0 + t, p.back_h),
    ];
    assembly.add(extrude_y(&side, -0.5 * w, -0.5 * w + t, pan));
    assembly.add(extrude_y(&side, 0.5 * w - t, 0.5 * w, pan));
    let z = 0.55 * p.back_h;
    let start = Point3::new(0.0, 0.0, z);
    let end = Point3::new(x0, 0.0, z);
    assembly.add(sweep(
        &line(start, end, 60),
        &[(p.half_width, p.half_height); 61],
        Vector3::z(),
        48,
        handle,
    ));
    Built {
        assembly,
        parts: parts(&[("handle", PLASTIC), ("pan", PLASTIC)]),
        keypoints: keypoints(&[
            ("handle_start", start),
            ("handle_end", end),
            ("pan", Point3::new(x1, 0.0, 0.5 * t)),
        ]),
    }
}

/// Builds spoon `instance`: a hollow elongated bowl resting on its bottom, and a flat
/// handle sloping from just under the rim at the back of the bowl down to the table.
pub(super) fn spoon(instance: u32) -> Built {
    let p = &super::pick(&SPOONS, "spoon", instance, Spoon::blend);
    let (handle, bowl) = (0u16, 1u16);
    let (a, d, wall, e) = (p.bowl_half_width, p.bowl_depth, p.wall, p.elongation);
    let arc = 16;
    let mut profile = vec![(0.0, 0.0, bowl)];
    for k in 1..=arc {
        let alpha = std::f64::consts::FRAC_PI_2 * k as f64 / arc as f64;
        profile.push((a * alpha.sin(), d - d * alpha.cos(), bowl));
    }
    for k in (0..=arc).rev() {
        let alpha = std::f64::consts::FRAC_PI_2 * k as f64 / arc as f64;
        profile.push(((a - wall) * alpha.sin(), d - (d - wall) * alpha.cos(), bowl));
    }
    // The profile returns to the axis at z = wall; a zero radius there closes the inner pole.
    let bowl_solid = lathe(&profile, 64, 0.003);
    let length = a * e;
    let back = p.handle_len;
    let centre = Vector3::new(back + length, 0.0, 0.0);
    let mut assembly = Assembly::default();
    assembly.add(mapped(bowl_solid, |v| {
        Point3::new(v.x * e, v.y, v.z) + centre
    }));
    let overlap = 0.0025;
    let neck = Point3::new(back + overlap, 0.0, d - p.half_thickness);
    let end = Point3::new(0.0, 0.0, p.half_thickness);
    let steps = 40;
    let half_axes: Vec<(f64, f64)> = (0..=steps)
        .map(|i| {
            // Wide at the end, narrowing to 60 % at the neck.
            let t = i as f64 / steps as f64;
            (p.half_width * (1.0 - 0.4 * t), p.half_thickness)
        })
        .collect();
    assembly.add(sweep(
        &line(end, neck, steps),
        &half_axes,
        Vector3::z(),
        24,
        handle,
    ));
    Built {
        assembly,
        parts: parts(&[("handle", p.density), ("bowl", p.density)]),
        keypoints: keypoints(&[
            ("handle_start", end),
            ("handle_end", Point3::new(back, 0.0, d - p.half_thickness)),
            ("bowl", Point3::new(back + 2.0 * length, 0.0, d)),
        ]),
    }
}
