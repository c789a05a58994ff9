//! Procedural cups: a tapered ceramic body of revolution, hollow with a thick base, and a
//! handle swept along a half-ellipse whose ends sink 1.5 mm into the wall (so the union is
//! watertight to a camera; the overlap adds < 0.5 % to the mass).
//!
//! Keypoints: `top` = centre of the rim opening (on the axis, at the rim height);
//! `bottom` = centre of the underside (on the axis, z = 0); `handle` = the outermost point
//! of the handle's centre line. Parts: `body` (outer wall), `rim` (the lip and the top
//! 12 mm of both wall faces, where a mouth goes), `inside` (inner wall and floor), `base`
//! (underside), `handle`.

use super::shapes::{lathe, sweep, Assembly};
use super::{Built, Part};
use crate::geometry::{Point3, Vector3};

const CERAMIC_KG_M3: f64 = 2400.0;
const RIM_BAND_M: f64 = 0.012;
const HANDLE_INSET_M: f64 = 0.0015;

/// Shape parameters of one cup instance (metres).
#[derive(Clone)]
struct CupParams {
    height: f64,
    top_radius: f64,
    bottom_radius: f64,
    wall: f64,
    base: f64,
    /// Outward reach of the handle's centre line from the wall.
    handle_reach: f64,
    /// Half the vertical distance between the handle's attachments.
    handle_half_span: f64,
    /// Height of the handle's centre.
    handle_z: f64,
    /// Radial thickness of the handle bar (8–12 mm).
    handle_thickness: f64,
    /// Width of the handle bar across the cup (along y).
    handle_width: f64,
}

const CUPS: [CupParams; 4] = [
    // 0: classic 80 mm mug (training)
    CupParams {
        height: 0.095,
        top_radius: 0.040,
        bottom_radius: 0.035,
        wall: 0.005,
        base: 0.007,
        handle_reach: 0.030,
        handle_half_span: 0.028,
        handle_z: 0.052,
        handle_thickness: 0.010,
        handle_width: 0.014,
    },
    // 1: small espresso-like cup with a tight round handle
    CupParams {
        height: 0.078,
        top_radius: 0.036,
        bottom_radius: 0.032,
        wall: 0.0045,
        base: 0.006,
        handle_reach: 0.026,
        handle_half_span: 0.022,
        handle_z: 0.042,
        handle_thickness: 0.009,
        handle_width: 0.013,
    },
    // 2: tall, strongly tapered cup with a long D handle
    CupParams {
        height: 0.112,
        top_radius: 0.039,
        bottom_radius: 0.029,
        wall: 0.005,
        base: 0.008,
        handle_reach: 0.032,
        handle_half_span: 0.038,
        handle_z: 0.060,
        handle_thickness: 0.011,
        handle_width: 0.015,
    },
    // 3: narrow straight 60 mm beaker with a thin handle
    CupParams {
        height: 0.090,
        top_radius: 0.030,
        bottom_radius: 0.0295,
        wall: 0.004,
        base: 0.006,
        handle_reach: 0.028,
        handle_half_span: 0.030,
        handle_z: 0.046,
        handle_thickness: 0.008,
        handle_width: 0.012,
    },
];

super::blendable!(CupParams {
    height, top_radius, bottom_radius, wall, base, handle_reach, handle_half_span, handle_z,
    handle_thickness, handle_width,
} keep {});

/// Builds cup `instance`, axis on z, handle toward +x.
pub(super) fn build(instance: u32) -> Built {
    let p = &super::pick(&CUPS, "cup", instance, CupParams::blend);
    let (body, rim, inside, base, handle) = (0u16, 1u16, 2u16, 3u16, 4u16);
    let outer = |z: f64| p.bottom_radius + (p.top_radius - p.bottom_radius) * z / p.height;
    let inner = |z: f64| outer(z) - p.wall;
    let band = p.height - RIM_BAND_M;
    let profile = [
        (0.0, 0.0, base),
        (p.bottom_radius - 0.002, 0.0, base),
        (outer(0.002), 0.002, body),
        (outer(band), band, body),
        (p.top_radius, p.height, rim),
        (p.top_radius - p.wall, p.height, rim),
        (inner(band), band, rim),
        (inner(p.base), p.base, inside),
        (0.0, p.base, inside),
    ];
    let mut assembly = Assembly::default();
    assembly.add(lathe(&profile, 128, 0.003));

    // The handle's centre line: a half-ellipse in the x-z plane starting and ending just
    // inside the outer wall, horizontal at its ends so the end caps stay in the ceramic.
    let steps = 48;
    let path: Vec<Point3> = (0..=steps)
        .map(|i| {
            let theta =
                -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / steps as f64;
            let z = p.handle_z + p.handle_half_span * theta.sin();
            Point3::new(
                outer(z) - HANDLE_INSET_M + p.handle_reach * theta.cos(),
                0.0,
                z,
            )
        })
        .collect();
    // `up` = y, perpendicular to the handle's plane: the bar's width lies along y and its
    // thickness in the plane, where a finger hooks through.
    let half_axes = vec![(0.5 * p.handle_thickness, 0.5 * p.handle_width); path.len()];
    assembly.add(sweep(&path, &half_axes, Vector3::y(), 24, handle));

    let apex = path[steps / 2];
    let keypoints = [
        ("top", Point3::new(0.0, 0.0, p.height)),
        ("bottom", Point3::new(0.0, 0.0, 0.0)),
        ("handle", apex),
    ];
    let part = |name: &str| Part {
        name: name.into(),
        density_kg_m3: CERAMIC_KG_M3,
    };
    Built {
        assembly,
        parts: vec![
            part("body"),
            part("rim"),
            part("inside"),
            part("base"),
            part("handle"),
        ],
        keypoints: keypoints
            .into_iter()
            .map(|(n, p)| (n.to_string(), p))
            .collect(),
    }
}
