//! Surface heatmaps like the paper's Fig. 3 and 4: every surface point coloured by its task
//! score `T_i` (lighter is better), the keypoints in green, a colour bar on the right.
//!
//! Rendering is a software point splatter: a virtual pinhole camera looks at the object from
//! an oblique viewpoint, every point is drawn as a small disc with a z-buffer (so the far
//! side does not bleed through) and shaded by its normal, when given, so the shape reads.
//! The returned [`HeatmapView`] keeps the camera and the z-buffer, so other drawings (the
//! planner's gripper) can be projected into the same picture.

use crate::camera::Intrinsics;
use crate::geometry::neighbours::PointIndex;
use crate::geometry::{Isometry3, Point3, PointOrigin, UnitQuaternion, Vector3};
use image::{Rgb, RgbImage};
use nalgebra::{Matrix3, Rotation3, Translation3};
use std::collections::BTreeMap;
use std::path::Path;

/// Why a heatmap could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum HeatmapError {
    /// Nothing to draw.
    #[error("no points to draw")]
    Empty,
    /// Per-point arrays of different lengths.
    #[error("{points} points but {scores} scores{normals}")]
    LengthMismatch {
        /// Number of points.
        points: usize,
        /// Number of scores.
        scores: usize,
        /// Description of the normals' length, if wrong.
        normals: String,
    },
    /// A point or score is NaN or infinite.
    #[error("{0} is not finite")]
    NotFinite(String),
    /// The image size is unusable.
    #[error("image size {width}×{height} is too small (at least 64×64)")]
    BadSize {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// Writing or encoding the PNG failed.
    #[error("writing PNG {path}: {why}")]
    Png {
        /// Where.
        path: String,
        /// What went wrong.
        why: String,
    },
}

/// Where the virtual camera stands and how big the picture is.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewConfig {
    /// Image width, pixels (the colour bar takes the right-most 60).
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Azimuth of the camera around the object's centre, from world +x towards +y.
    pub azimuth_rad: f64,
    /// Elevation of the camera above the horizontal plane through the centre.
    pub elevation_rad: f64,
    /// Disc radius of a point; 0 picks one from the point density.
    pub splat_radius_px: f64,
}

impl Default for ViewConfig {
    fn default() -> Self {
        ViewConfig {
            width_px: 800,
            height_px: 600,
            azimuth_rad: (-135.0f64).to_radians(),
            elevation_rad: 35.0f64.to_radians(),
            splat_radius_px: 0.0,
        }
    }
}

/// What to draw.
#[derive(Debug, Clone, Copy)]
pub struct HeatmapScene<'a> {
    /// Surface points, world frame.
    pub points: &'a [Point3],
    /// Outward normals (for shading), one per point, if known.
    pub normals: Option<&'a [Vector3]>,
    /// Score per point in [0, 1] (values outside are clamped).
    pub scores: &'a [f64],
    /// Keypoints to mark, world frame.
    pub keypoints: &'a BTreeMap<String, Point3>,
    /// Skeleton links to draw between keypoints (names not in `keypoints` are skipped).
    pub links: &'a [(String, String)],
}

/// A rendered picture and the camera that made it.
#[derive(Debug, Clone)]
pub struct HeatmapView {
    /// The picture.
    pub image: RgbImage,
    /// The virtual camera's intrinsics.
    pub intrinsics: Intrinsics,
    /// The virtual camera's pose (optical frame: x right, y down, z forward).
    pub world_from_camera: Isometry3,
    depth_m: Vec<f32>,
}

/// Right-most columns reserved for the colour bar.
const BAR_AREA_PX: u32 = 60;
const BACKGROUND: [u8; 3] = [245, 245, 245];
const KEYPOINT_GREEN: [u8; 3] = [30, 200, 70];

/// The colour of a score: dark indigo (0) through red and orange to pale yellow (1), with
/// lightness rising monotonically so "lighter is better" holds in grey scale too.
pub fn score_colour(score: f64) -> [u8; 3] {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [28.0, 16.0, 68.0]),
        (0.25, [100.0, 30.0, 120.0]),
        (0.5, [196.0, 58.0, 82.0]),
        (0.75, [246.0, 148.0, 46.0]),
        (1.0, [252.0, 246.0, 178.0]),
    ];
    let s = if score.is_finite() {
        score.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let k = STOPS
        .windows(2)
        .position(|w| s <= w[1].0)
        .unwrap_or(STOPS.len() - 2);
    let (s0, c0) = STOPS[k];
    let (s1, c1) = STOPS[k + 1];
    let t = (s - s0) / (s1 - s0);
    let mix = |i: usize| (c0[i] + (c1[i] - c0[i]) * t).round().clamp(0.0, 255.0) as u8;
    [mix(0), mix(1), mix(2)]
}

/// Renders the scene from `config`'s viewpoint.
pub fn render_heatmap(
    scene: &HeatmapScene<'_>,
    config: &ViewConfig,
) -> Result<HeatmapView, HeatmapError> {
    render_heatmap_with_origin(scene, None, config)
}

/// How far a completed point's colour is blended toward white: paler than observed
/// surface of the same score, but its hue (the score) still readable.
const COMPLETED_PALENESS: f64 = 0.6;

/// [`render_heatmap`], drawing the points whose `origin` is `Completed` paler (their colour
/// blended toward white), so a person sees which surface no camera saw. `origin`, when
/// given, has one entry per point.
pub fn render_heatmap_with_origin(
    scene: &HeatmapScene<'_>,
    origin: Option<&[PointOrigin]>,
    config: &ViewConfig,
) -> Result<HeatmapView, HeatmapError> {
    let n = scene.points.len();
    if let Some(origin) = origin {
        if origin.len() != n {
            return Err(HeatmapError::LengthMismatch {
                points: n,
                scores: scene.scores.len(),
                normals: format!(" and {} origin flags", origin.len()),
            });
        }
    }
    if n == 0 {
        return Err(HeatmapError::Empty);
    }
    let normals_wrong = scene.normals.is_some_and(|v| v.len() != n);
    if scene.scores.len() != n || normals_wrong {
        return Err(HeatmapError::LengthMismatch {
            points: n,
            scores: scene.scores.len(),
            normals: scene
                .normals
                .filter(|_| normals_wrong)
                .map_or(String::new(), |v| format!(" and {} normals", v.len())),
        });
    }
    if let Some(i) = scene
        .points
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(HeatmapError::NotFinite(format!("point {i}")));
    }
    if config.width_px < 64 + BAR_AREA_PX || config.height_px < 64 {
        return Err(HeatmapError::BadSize {
            width: config.width_px,
            height: config.height_px,
        });
    }
    let (intrinsics, world_from_camera, radius_px) = frame_the_object(scene.points, config);
    let mut view = HeatmapView {
        image: RgbImage::from_pixel(config.width_px, config.height_px, Rgb(BACKGROUND)),
        intrinsics,
        world_from_camera,
        depth_m: vec![f32::INFINITY; (config.width_px * config.height_px) as usize],
    };
    let eye = world_from_camera.translation.vector;
    for (i, p) in scene.points.iter().enumerate() {
        let mut colour = score_colour(scene.scores[i]);
        if let Some(normals) = scene.normals {
            let to_eye = (eye - p.coords).normalize();
            let shade = 0.55 + 0.45 * normals[i].dot(&to_eye).abs().min(1.0);
            colour = colour.map(|c| (c as f64 * shade).round() as u8);
        }
        if origin.is_some_and(|o| o[i] == PointOrigin::Completed) {
            colour =
                colour.map(|c| (c as f64 + (255.0 - c as f64) * COMPLETED_PALENESS).round() as u8);
        }
        view.draw_point(p, radius_px, colour, true);
    }
    for (a, b) in scene.links {
        if let (Some(pa), Some(pb)) = (scene.keypoints.get(a), scene.keypoints.get(b)) {
            view.draw_segment(pa, pb, 2.0, KEYPOINT_GREEN);
        }
    }
    for p in scene.keypoints.values() {
        view.draw_point(p, 7.0, [0, 0, 0], false);
        view.draw_point(p, 5.0, KEYPOINT_GREEN, false);
    }
    view.draw_colour_bar();
    Ok(view)
}

/// Camera intrinsics and pose that frame the points, and an automatic disc radius.
fn frame_the_object(points: &[Point3], config: &ViewConfig) -> (Intrinsics, Isometry3, f64) {
    let centre = points.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / points.len() as f64;
    let radius_m = points
        .iter()
        .map(|p| (p.coords - centre).norm())
        .fold(1e-3, f64::max);
    let half_fov_rad = 20.0f64.to_radians();
    let distance_m = radius_m / half_fov_rad.sin() * 1.05;
    let (ce, se) = (config.elevation_rad.cos(), config.elevation_rad.sin());
    let (ca, sa) = (config.azimuth_rad.cos(), config.azimuth_rad.sin());
    let eye = centre + Vector3::new(ce * ca, ce * sa, se) * distance_m;
    let forward = (centre - eye).normalize();
    let up = Vector3::z();
    let right = forward
        .cross(&up)
        .try_normalize(1e-9)
        .unwrap_or(Vector3::x());
    let down = forward.cross(&right);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[right, down, forward]),
    ));
    let world_from_camera = Isometry3::from_parts(Translation3::from(eye), rotation);
    let drawable_w = (config.width_px - BAR_AREA_PX) as f64;
    let h = config.height_px as f64;
    let f = 0.5 * drawable_w.min(h) / half_fov_rad.tan();
    let intrinsics = Intrinsics {
        width: config.width_px,
        height: config.height_px,
        fx: f,
        fy: f,
        cx: 0.5 * drawable_w - 0.5,
        cy: 0.5 * h - 0.5,
    };
    let radius_px = if config.splat_radius_px > 0.0 {
        config.splat_radius_px
    } else {
        // Disc size from the real point spacing (median nearest-neighbour distance over a
        // sample), seen from the nearest side, so the front has no holes the back could show
        // through and small parts (a handle) are not buried under big discs.
        let spacing_m = median_spacing_m(points);
        (1.2 * f * spacing_m / (distance_m - radius_m).max(1e-3)).clamp(1.5, 24.0)
    };
    (intrinsics, world_from_camera, radius_px)
}

/// Median distance from a sample of points to their nearest other point, metres.
fn median_spacing_m(points: &[Point3]) -> f64 {
    let index = PointIndex::new(points);
    let step = (points.len() / 300).max(1);
    let mut gaps: Vec<f64> = points
        .iter()
        .step_by(step)
        .filter_map(|p| index.k_nearest(p, 2).get(1).map(|(_, d)| *d))
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if gaps.is_empty() {
        return 1e-3;
    }
    gaps.sort_by(f64::total_cmp);
    gaps[gaps.len() / 2]
}

impl ViewConfig {
    /// The default view turned so the camera looks at the best-scoring side of the object
    /// (azimuth towards the score-weighted centroid), which is the side a person wants to see.
    pub fn facing_best(points: &[Point3], scores: &[f64]) -> Self {
        let mut config = ViewConfig::default();
        let n = points.len().min(scores.len());
        if n == 0 {
            return config;
        }
        let centre = points[..n]
            .iter()
            .fold(Vector3::zeros(), |s, p| s + p.coords)
            / n as f64;
        let (mut weighted, mut total) = (Vector3::zeros(), 0.0);
        for (p, s) in points[..n].iter().zip(&scores[..n]) {
            let w = if s.is_finite() {
                s.clamp(0.0, 1.0)
            } else {
                0.0
            };
            weighted += p.coords * w;
            total += w;
        }
        if total > 0.0 {
            let towards = weighted / total - centre;
            if towards.x.hypot(towards.y) > 1e-4 {
                config.azimuth_rad = towards.y.atan2(towards.x);
            }
        }
        config
    }
}

impl HeatmapView {
    /// Pixel coordinates `(u, v)` and depth (m) of a world point; `None` behind the camera.
    pub fn world_to_pixel(&self, point_in_world: &Point3) -> Option<(f64, f64, f64)> {
        let p = self
            .world_from_camera
            .inverse_transform_point(point_in_world);
        self.intrinsics.project(&p).map(|(u, v)| (u, v, p.z))
    }

    /// Draws a disc at a world point; with `depth_test` only where it is the nearest thing
    /// drawn so far (and then it occludes what comes later behind it).
    pub fn draw_point(
        &mut self,
        point: &Point3,
        radius_px: f64,
        colour: [u8; 3],
        depth_test: bool,
    ) {
        let Some((u, v, z)) = self.world_to_pixel(point) else {
            return;
        };
        self.disc(u, v, radius_px, colour, depth_test.then_some(z as f32));
    }

    /// Draws a line between two world points, `width_px` wide, on top of everything.
    pub fn draw_segment(&mut self, a: &Point3, b: &Point3, width_px: f64, colour: [u8; 3]) {
        let (Some((ua, va, _)), Some((ub, vb, _))) =
            (self.world_to_pixel(a), self.world_to_pixel(b))
        else {
            return;
        };
        let steps = ((ub - ua).hypot(vb - va) / 0.5).ceil().clamp(1.0, 20_000.0) as usize;
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            self.disc(
                ua + (ub - ua) * t,
                va + (vb - va) * t,
                0.5 * width_px,
                colour,
                None,
            );
        }
    }

    /// The picture as PNG bytes (for the service's dashboard).
    pub fn png_bytes(&self) -> Result<Vec<u8>, HeatmapError> {
        let mut bytes = Vec::new();
        self.image
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .map_err(|e| HeatmapError::Png {
                path: "<memory>".into(),
                why: e.to_string(),
            })?;
        Ok(bytes)
    }

    /// Writes the picture as a PNG file.
    pub fn save_png(&self, path: &Path) -> Result<(), HeatmapError> {
        self.image.save(path).map_err(|e| HeatmapError::Png {
            path: path.display().to_string(),
            why: e.to_string(),
        })
    }

    fn disc(&mut self, u: f64, v: f64, radius_px: f64, colour: [u8; 3], depth_m: Option<f32>) {
        let (w, h) = (self.image.width() as i64, self.image.height() as i64);
        let r = radius_px.max(0.5);
        let (x0, x1) = ((u - r).floor() as i64, (u + r).ceil() as i64);
        let (y0, y1) = ((v - r).floor() as i64, (v + r).ceil() as i64);
        for y in y0.max(0)..=y1.min(h - 1) {
            for x in x0.max(0)..=x1.min(w - 1) {
                let (dx, dy) = (x as f64 - u, y as f64 - v);
                if dx * dx + dy * dy > r * r {
                    continue;
                }
                let k = (y * w + x) as usize;
                if let Some(z) = depth_m {
                    if z >= self.depth_m[k] {
                        continue;
                    }
                    self.depth_m[k] = z;
                }
                self.image.put_pixel(x as u32, y as u32, Rgb(colour));
            }
        }
    }

    fn draw_colour_bar(&mut self) {
        let (w, h) = (self.image.width(), self.image.height());
        let (x0, x1) = (w - BAR_AREA_PX + 14, w - BAR_AREA_PX + 34);
        let (top, bottom) = (h / 10, h - h / 10);
        for y in top..=bottom {
            let score = (bottom - y) as f64 / (bottom - top) as f64;
            for x in x0..x1 {
                self.image.put_pixel(x, y, Rgb(score_colour(score)));
            }
        }
        for (score, label) in [(0.0, "0"), (0.5, "0.5"), (1.0, "1")] {
            let y = bottom as f64 - score * (bottom - top) as f64;
            for x in x1..x1 + 5 {
                self.image.put_pixel(x, y.round() as u32, Rgb([0, 0, 0]));
            }
            self.text(x1 + 7, (y - 5.0).max(0.0) as u32, label);
        }
    }

    /// Digits and '.' in a 3×5 bitmap font at twice the size: enough to label the bar.
    fn text(&mut self, x: u32, y: u32, label: &str) {
        const GLYPHS: [(char, [u8; 5]); 3] = [
            ('0', [0b111, 0b101, 0b101, 0b101, 0b111]),
            ('1', [0b010, 0b110, 0b010, 0b010, 0b111]),
            ('5', [0b111, 0b100, 0b111, 0b001, 0b111]),
        ];
        let mut cx = x;
        for ch in label.chars() {
            if ch == '.' {
                self.block(cx, y + 8, 2);
                cx += 4;
                continue;
            }
            if let Some((_, rows)) = GLYPHS.iter().find(|(c, _)| *c == ch) {
                for (r, bits) in rows.iter().enumerate() {
                    for c in 0..3 {
                        if bits & (0b100 >> c) != 0 {
                            self.block(cx + 2 * c, y + 2 * r as u32, 2);
                        }
                    }
                }
            }
            cx += 8;
        }
    }

    fn block(&mut self, x: u32, y: u32, size: u32) {
        for yy in y..(y + size).min(self.image.height()) {
            for xx in x..(x + size).min(self.image.width()) {
                self.image.put_pixel(xx, yy, Rgb([0, 0, 0]));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(n: usize) -> (Vec<Point3>, Vec<Vector3>) {
        // Fibonacci sphere of radius 5 cm centred 5 cm above the table.
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * i as f64;
                let d = Vector3::new(r * a.cos(), r * a.sin(), z);
                (Point3::from(d * 0.05 + Vector3::new(0.0, 0.0, 0.05)), d)
            })
            .unzip()
    }

    #[test]
    fn colour_map_gets_lighter_with_the_score() {
        let luma = |c: [u8; 3]| 0.299 * c[0] as f64 + 0.587 * c[1] as f64 + 0.114 * c[2] as f64;
        let mut last = -1.0;
        for k in 0..=20 {
            let l = luma(score_colour(k as f64 / 20.0));
            assert!(l > last, "luma must rise: {l} after {last} at {k}");
            last = l;
        }
        assert_eq!(score_colour(f64::NAN), score_colour(0.0));
        assert_eq!(score_colour(7.0), score_colour(1.0));
    }

    #[test]
    fn front_hemisphere_hides_the_back_and_keypoints_project() {
        let (points, normals) = sphere(4000);
        // Score 1 on the hemisphere facing the camera, 0 behind: the z-buffer must keep the
        // picture's centre light.
        let config = ViewConfig::default();
        let (ca, sa) = (config.azimuth_rad.cos(), config.azimuth_rad.sin());
        let scores: Vec<f64> = normals
            .iter()
            .map(|n| if n.x * ca + n.y * sa > 0.0 { 1.0 } else { 0.0 })
            .collect();
        let mut keypoints = BTreeMap::new();
        keypoints.insert("top".to_string(), Point3::new(0.0, 0.0, 0.1));
        let view = render_heatmap(
            &HeatmapScene {
                points: &points,
                normals: Some(&normals),
                scores: &scores,
                keypoints: &keypoints,
                links: &[],
            },
            &config,
        )
        .unwrap();
        let (u, v, _) = view.world_to_pixel(&Point3::new(0.0, 0.0, 0.05)).unwrap();
        assert!((u - view.intrinsics.cx).abs() < 1.0 && (v - view.intrinsics.cy).abs() < 1.0);
        let centre = view.image.get_pixel(u as u32, v as u32).0;
        assert!(
            centre[0] > 200 && centre[1] > 200,
            "front is light: {centre:?}"
        );
        let (ku, kv, _) = view.world_to_pixel(&keypoints["top"]).unwrap();
        assert_eq!(view.image.get_pixel(ku as u32, kv as u32).0, KEYPOINT_GREEN);
        let corner = view.image.get_pixel(2, 2).0;
        assert_eq!(corner, BACKGROUND);
        assert!(!view.png_bytes().unwrap().is_empty());
    }

    #[test]
    fn rejects_mismatched_input() {
        let (points, _) = sphere(10);
        let keypoints = BTreeMap::new();
        let err = render_heatmap(
            &HeatmapScene {
                points: &points,
                normals: None,
                scores: &[0.5; 3],
                keypoints: &keypoints,
                links: &[],
            },
            &ViewConfig::default(),
        )
        .unwrap_err();
        assert!(matches!(
            err,
            HeatmapError::LengthMismatch {
                points: 10,
                scores: 3,
                ..
            }
        ));
    }
}
