//! What one view saw beside the object: a coarse map of the depth measured on pixels outside
//! its object mask (the table, the background), so that a predicted surface point which a
//! camera looked straight through can be recognised and dropped.
//!
//! Fusion integrates only the masked pixels (eq. 1 needs the object's SDF, not the table's),
//! so the free space it marks lies in front of the object. A shape completion that predicts
//! surface beside the object, where the camera saw the table behind it, contradicts that
//! measurement all the same; this is the silhouette test of space carving (a solid point off
//! the mask, in front of what the pixel saw, would have been seen as object), kept per view
//! at a fraction of the image's size.
//!
//! The map is conservative on purpose, because masks are drawn by detectors and people: a
//! cell of `CELL_PX`² pixels gives a verdict only when neither it nor any of its eight
//! neighbours holds an object pixel, and it keeps the *nearest* depth measured inside it.

use super::{Frame, Intrinsics};
use crate::geometry::{Isometry3, Point3};

/// Side of a cell of the coarse map, pixels.
pub const CELL_PX: u32 = 4;

/// A predicted point this far behind the surface a view saw off the object still counts as
/// on that surface, metres: the sensor's noise at arm's length plus a voxel.
pub const SEEN_PAST_MARGIN_M: f64 = 0.005;

/// The depth a view measured beside its object, on a grid of `CELL_PX`² cells.
#[derive(Debug, Clone, PartialEq)]
pub struct Silhouette {
    intrinsics: Intrinsics,
    camera_from_world: Isometry3,
    columns: u32,
    rows: u32,
    /// Per cell, row-major: the nearest depth (z, metres) of its pixels when the cell and its
    /// neighbours are all off the object; NaN where the cell gives no verdict.
    seen_past_m: Vec<f32>,
}

impl Silhouette {
    /// The map of a masked frame; `None` for a frame without a mask (every pixel is then
    /// object, so nothing was seen beside it).
    pub fn of_frame(frame: &Frame) -> Option<Silhouette> {
        let mask = frame.mask.as_ref()?;
        let (w, h) = (frame.intrinsics.width, frame.intrinsics.height);
        let (columns, rows) = (w.div_ceil(CELL_PX), h.div_ceil(CELL_PX));
        let cells = (columns * rows) as usize;
        let mut touches_object = vec![false; cells];
        let mut nearest_m = vec![f32::INFINITY; cells];
        for y in 0..h {
            for x in 0..w {
                let cell = ((y / CELL_PX) * columns + x / CELL_PX) as usize;
                if mask.is_object(x, y) {
                    touches_object[cell] = true;
                } else if let Some(d) = frame.depth.get_m(x, y) {
                    nearest_m[cell] = nearest_m[cell].min(d);
                }
            }
        }
        let mut seen_past_m = vec![f32::NAN; cells];
        for row in 0..rows {
            for column in 0..columns {
                let near_object = (row.saturating_sub(1)..=(row + 1).min(rows - 1)).any(|r| {
                    (column.saturating_sub(1)..=(column + 1).min(columns - 1))
                        .any(|c| touches_object[(r * columns + c) as usize])
                });
                let cell = (row * columns + column) as usize;
                if !near_object && nearest_m[cell].is_finite() {
                    seen_past_m[cell] = nearest_m[cell];
                }
            }
        }
        Some(Silhouette {
            intrinsics: frame.intrinsics,
            camera_from_world: frame.world_from_camera.inverse(),
            columns,
            rows,
            seen_past_m,
        })
    }

    /// True when this view's ray through `point_in_world` met something other than the object
    /// no nearer than the point (less [`SEEN_PAST_MARGIN_M`]): were the point solid, that
    /// pixel would have shown the object. A point the view could not see, hidden behind what
    /// it saw, gets no verdict; so does a point on the object's silhouette.
    pub fn saw_past(&self, point_in_world: &Point3) -> bool {
        let point_in_camera = self.camera_from_world * point_in_world;
        let Some((u, v)) = self.intrinsics.project(&point_in_camera) else {
            return false;
        };
        let (x, y) = (u.round(), v.round());
        let inside = x >= 0.0
            && y >= 0.0
            && x < f64::from(self.intrinsics.width)
            && y < f64::from(self.intrinsics.height);
        if !inside {
            return false;
        }
        let cell = ((y as u32 / CELL_PX) * self.columns + x as u32 / CELL_PX) as usize;
        let seen_m = f64::from(self.seen_past_m[cell]);
        seen_m.is_finite() && point_in_camera.z < seen_m + SEEN_PAST_MARGIN_M
    }

    /// Heap and inline bytes held (for session memory accounting).
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.seen_past_m.len() * std::mem::size_of::<f32>()
    }

    /// Cells of the coarse map, (columns, rows).
    pub fn cells(&self) -> (u32, u32) {
        (self.columns, self.rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{DepthImage, Mask};

    /// A camera 0.5 m above a table looking straight down, the object a 40-pixel square in
    /// the middle of a 160×120 image.
    fn frame() -> Frame {
        let intrinsics = Intrinsics {
            width: 160,
            height: 120,
            fx: 150.0,
            fy: 150.0,
            cx: 79.5,
            cy: 59.5,
        };
        let inside = |x: u32, y: u32| (60..100).contains(&x) && (40..80).contains(&y);
        let object: Vec<bool> = (0..120)
            .flat_map(|y| (0..160).map(move |x| inside(x, y)))
            .collect();
        let depth: Vec<f32> = (0..120)
            .flat_map(|y| (0..160).map(move |x| if inside(x, y) { 0.45 } else { 0.5 }))
            .collect();
        Frame {
            intrinsics,
            depth: DepthImage::from_f32_m(160, 120, depth).expect("depth"),
            mask: Some(Mask::new(160, 120, object).expect("mask")),
            color: None,
            world_from_camera: Isometry3::identity(),
            keypoints_2d: Vec::new(),
        }
    }

    fn at_pixel(x: f64, y: f64, depth_m: f64) -> Point3 {
        frame().intrinsics.backproject(x, y, depth_m)
    }

    #[test]
    fn a_point_beside_the_object_in_front_of_or_on_the_table_was_seen_past() {
        let silhouette = Silhouette::of_frame(&frame()).expect("masked");
        assert!(silhouette.saw_past(&at_pixel(20.0, 20.0, 0.47)));
        assert!(silhouette.saw_past(&at_pixel(140.0, 100.0, 0.3)));
        // On the table itself: an object's underside there would have hidden the table.
        assert!(silhouette.saw_past(&at_pixel(20.0, 20.0, 0.503)));
    }

    #[test]
    fn points_on_the_object_behind_the_table_or_off_the_image_are_not() {
        let silhouette = Silhouette::of_frame(&frame()).expect("masked");
        // Behind the object's silhouette: hidden, not seen through.
        assert!(!silhouette.saw_past(&at_pixel(80.0, 60.0, 0.47)));
        // Beside it but hidden below the table.
        assert!(!silhouette.saw_past(&at_pixel(20.0, 20.0, 0.51)));
        assert!(!silhouette.saw_past(&at_pixel(20.0, 20.0, 0.6)));
        // Off the image, and behind the camera.
        assert!(!silhouette.saw_past(&at_pixel(-30.0, 20.0, 0.4)));
        assert!(!silhouette.saw_past(&Point3::new(0.0, 0.0, -0.2)));
    }

    #[test]
    fn the_cells_next_to_the_mask_give_no_verdict() {
        let silhouette = Silhouette::of_frame(&frame()).expect("masked");
        // Pixel 57 lies in cell 14, whose neighbour (cell 15, pixels 60–63) holds object.
        assert!(!silhouette.saw_past(&at_pixel(57.0, 60.0, 0.47)));
        // Cell 13 is two cells off the object.
        assert!(silhouette.saw_past(&at_pixel(53.0, 60.0, 0.47)));
        assert_eq!(silhouette.cells(), (40, 30));
    }

    #[test]
    fn an_unmasked_frame_has_no_silhouette() {
        let mut f = frame();
        f.mask = None;
        assert!(Silhouette::of_frame(&f).is_none());
    }
}
