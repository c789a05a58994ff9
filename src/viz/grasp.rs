//! The chosen grasp drawn as the gripper over a rendered view (e.g. the task heatmap, like
//! the paper's Fig. 4): the palm and finger collision boxes as wireframes at the opening
//! before closing, the contacts as dots, and the approach axis.
//!
//! The drawing is independent of how the view was rendered: it takes a projection from
//! world points to pixel coordinates, so any virtual camera can be used.

use crate::geometry::{Isometry3, Point3, Vector3};
use crate::grasp::{Grasp, Gripper, HandGeometry};
use image::{Rgb, RgbImage};

/// Box edges as pairs of corner indices (corner bit k set = +half extent along axis k).
const EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// Colours of one drawn grasp.
#[derive(Debug, Clone, Copy)]
pub struct GraspStyle {
    /// Palm and finger wireframes.
    pub hand: [u8; 3],
    /// Contact dots.
    pub contact: [u8; 3],
    /// Line half-thickness in pixels (0 = one pixel wide).
    pub half_thickness_px: i32,
}

impl Default for GraspStyle {
    fn default() -> Self {
        GraspStyle {
            hand: [20, 200, 255],
            contact: [255, 40, 40],
            half_thickness_px: 1,
        }
    }
}

/// Draws `grasp` as `gripper` onto `image`. `world_to_pixel` maps a world point to (u, v)
/// pixel coordinates, or `None` behind the camera. Returns how many line segments were drawn
/// (0 if the grasp is entirely behind the camera).
pub fn draw_grasp(
    image: &mut RgbImage,
    world_to_pixel: &dyn Fn(&Point3) -> Option<(f64, f64)>,
    gripper: &Gripper,
    grasp: &Grasp,
    style: &GraspStyle,
) -> usize {
    let hand = HandGeometry::new(gripper);
    let mut drawn = 0;
    for (tcp_from_box, shape) in hand.boxes_at(grasp.width_m) {
        let world_from_box: Isometry3 = grasp.world_from_tcp * tcp_from_box;
        let h = shape.half_extents;
        let corners: Vec<Point3> = (0..8)
            .map(|k| {
                world_from_box
                    * Point3::new(
                        if k & 1 == 0 { -h.x } else { h.x },
                        if k & 2 == 0 { -h.y } else { h.y },
                        if k & 4 == 0 { -h.z } else { h.z },
                    )
            })
            .collect();
        for (a, b) in EDGES {
            if draw_segment(
                image,
                world_to_pixel,
                &corners[a],
                &corners[b],
                style.hand,
                style.half_thickness_px,
            ) {
                drawn += 1;
            }
        }
    }
    // Approach axis: from 6 cm behind the TCP to the TCP.
    let tcp = Point3::from(grasp.world_from_tcp.translation.vector);
    let back = tcp - grasp.world_from_tcp.rotation * Vector3::z() * 0.06;
    if draw_segment(image, world_to_pixel, &back, &tcp, style.contact, 0) {
        drawn += 1;
    }
    for c in &grasp.contacts {
        if let Some((u, v)) = world_to_pixel(&c.point) {
            fill_disc(image, u, v, 3 + style.half_thickness_px, style.contact);
        }
    }
    drawn
}

fn put(image: &mut RgbImage, x: i64, y: i64, colour: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < image.width() && (y as u32) < image.height() {
        image.put_pixel(x as u32, y as u32, Rgb(colour));
    }
}

fn fill_disc(image: &mut RgbImage, u: f64, v: f64, radius_px: i32, colour: [u8; 3]) {
    let (cx, cy) = (u.round() as i64, v.round() as i64);
    let r = radius_px as i64;
    for dy in -r..=r {
        for dx in -r..=r {
            if dx * dx + dy * dy <= r * r {
                put(image, cx + dx, cy + dy, colour);
            }
        }
    }
}

/// Draws a projected 3-D segment; false if an end is behind the camera or off any sane range.
fn draw_segment(
    image: &mut RgbImage,
    world_to_pixel: &dyn Fn(&Point3) -> Option<(f64, f64)>,
    a: &Point3,
    b: &Point3,
    colour: [u8; 3],
    half_thickness_px: i32,
) -> bool {
    let (Some((u0, v0)), Some((u1, v1))) = (world_to_pixel(a), world_to_pixel(b)) else {
        return false;
    };
    let limit = 4.0 * (image.width().max(image.height()) as f64);
    if [u0, v0, u1, v1]
        .iter()
        .any(|c| !c.is_finite() || c.abs() > limit)
    {
        return false;
    }
    let steps = ((u1 - u0).abs().max((v1 - v0).abs()).ceil() as usize).max(1);
    let t = half_thickness_px as i64;
    for s in 0..=steps {
        let f = s as f64 / steps as f64;
        let (x, y) = (
            (u0 + (u1 - u0) * f).round() as i64,
            (v0 + (v1 - v0) * f).round() as i64,
        );
        for dy in -t..=t {
            for dx in -t..=t {
                put(image, x + dx, y + dy, colour);
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::{Contact, Score};

    #[test]
    fn draws_the_hand_where_the_camera_sees_it() {
        let gripper =
            Gripper::from_json(include_str!("../../models/grippers/panda_hand.json")).unwrap();
        // TCP at the origin pointing down (z = −world z), looked at from 0.5 m above with a
        // 500 px focal length. The palm is 45–103 mm above the TCP, so its near face is at
        // 0.397 m depth: its 102.5 mm half-length spans 500·0.1025/0.397 = 129 px each side.
        let tcp = Isometry3::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 0.0),
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let grasp = Grasp {
            world_from_tcp: tcp,
            width_m: 0.06,
            contacts: vec![Contact {
                point: Point3::new(0.0, -0.03, 0.0),
                normal: Vector3::y(),
            }],
            score: Score::default(),
            joints: [0.0; 7],
        };
        let project = |p: &Point3| {
            let depth = 0.5 - p.z;
            (depth > 0.01).then(|| (200.0 + 500.0 * p.x / depth, 200.0 - 500.0 * p.y / depth))
        };
        let mut image = RgbImage::new(400, 400);
        let drawn = draw_grasp(
            &mut image,
            &project,
            &gripper,
            &grasp,
            &GraspStyle::default(),
        );
        // Every box's 12 edges (palm boxes, then each finger's pad box and links) and the
        // closing line.
        let boxes = gripper.palm_boxes.len() + 2 * (1 + gripper.finger_links.len());
        assert_eq!(drawn, boxes * 12 + 1);
        let lit: Vec<(u32, u32)> = image
            .enumerate_pixels()
            .filter(|(_, _, p)| p.0 == GraspStyle::default().hand)
            .map(|(x, y, _)| (x, y))
            .collect();
        let (min_v, max_v) = lit
            .iter()
            .fold((u32::MAX, 0), |(lo, hi), &(_, y)| (lo.min(y), hi.max(y)));
        assert!(
            (min_v as i32 - 71).abs() <= 2 && (max_v as i32 - 329).abs() <= 2,
            "{min_v}..{max_v}"
        );
        // The contact at y = −0.03 m, depth 0.5 m: v = 200 + 500·0.03/0.5 = 230.
        assert_eq!(image.get_pixel(200, 230).0, GraspStyle::default().contact);
    }
}
