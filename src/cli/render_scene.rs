//! `keygrasp render-scene`: render a synthetic scene (issue 2), or a real scanned object
//! (`--ycb`, `sim::ycb`), and write it as a keygrasp-capture/1 directory with ground truth.
//! For a scanned object it also writes `surface.ply`, the scan's own surface without the
//! internal caps between materials (what completeness is measured against), and with
//! `--parts-png` a picture of its part labels and keypoints, to check the data by eye.

use anyhow::Context;
use keygrasp::geometry::{Point3, Vector3};
use keygrasp::sim::ycb::{YcbCatalog, YcbObject, YCB_CATALOG_FILE};
use keygrasp::sim::{render_object_scene, render_scene, RenderConfig, SceneSpec};
use keygrasp::viz::heatmap::{render_heatmap, HeatmapScene, ViewConfig};
use rand::SeedableRng;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Depth units of 0.1 mm: quantisation (±0.05 mm) stays far below the D415's noise
/// (≥ 0.2 mm at the views' distances).
const DEPTH_SCALE: f64 = 0.0001;

/// Flags.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Object class: cup, hammer, screwdriver, brush, dustpan or spoon.
    #[arg(long, required_unless_present = "ycb", conflicts_with = "ycb")]
    class: Option<String>,
    /// A real scanned object from models/ycb/objects.json instead (e.g. 025_mug).
    #[arg(long)]
    ycb: Option<String>,
    /// Directory of the YCB scans (`<id>.stl`).
    #[arg(long, default_value = "../shared/data/ycb")]
    scans: PathBuf,
    /// Model directory (for ycb/objects.json).
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// With --ycb: also draw the object's parts and keypoints to this PNG (and a top view
    /// beside it, `<stem>_top.png`).
    #[arg(long, requires = "ycb")]
    parts_png: Option<PathBuf>,
    /// Instance of the class (0 trains the shipped models; 1–3 evaluate; 4–99 are blends of 1–3).
    #[arg(long, default_value_t = 1)]
    instance: u32,
    /// Seed of the depth and keypoint noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Rotation of the object about the vertical axis, degrees.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    yaw_deg: f64,
    /// Uniform scale of the object.
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Render exact depths (grazing-angle dropout still applies) and exact keypoints.
    #[arg(long)]
    no_noise: bool,
    /// Standard deviation of the 2-D keypoint noise, pixels.
    #[arg(long, default_value_t = 1.0)]
    keypoint_noise_px: f64,
    /// Output capture directory (created if missing).
    #[arg(long)]
    out: PathBuf,
}

/// Renders the scene and writes the capture.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.keypoint_noise_px.is_finite() && args.keypoint_noise_px >= 0.0) {
        anyhow::bail!("--keypoint-noise-px must be a non-negative number");
    }
    let ycb = match &args.ycb {
        Some(id) => {
            let catalog = YcbCatalog::load(&args.models.join(YCB_CATALOG_FILE))?;
            Some(catalog.build(id, &args.scans)?)
        }
        None => None,
    };
    let class = match (&ycb, &args.class) {
        (Some(y), _) => y.object.class.clone(),
        (None, Some(c)) => c.clone(),
        (None, None) => anyhow::bail!("give --class or --ycb"),
    };
    let spec = SceneSpec {
        class: class.clone(),
        instance: args.instance,
        seed: args.seed,
        yaw_rad: args.yaw_deg.to_radians(),
        scale: args.scale,
    };
    let config = RenderConfig {
        add_noise: !args.no_noise,
        keypoint_noise_px: if args.no_noise {
            0.0
        } else {
            args.keypoint_noise_px
        },
        ..RenderConfig::default()
    };
    let started = Instant::now();
    let scene = match &ycb {
        Some(y) => render_object_scene(&y.object, &spec, &config),
        None => render_scene(&spec, &config),
    }
    .context("rendering the scene")?;
    let render_ms = started.elapsed().as_secs_f64() * 1e3;
    let started = Instant::now();
    scene
        .capture
        .save_with_depth_scale(&args.out, DEPTH_SCALE)
        .with_context(|| format!("writing the capture to {}", args.out.display()))?;
    let write_ms = started.elapsed().as_secs_f64() * 1e3;

    if let Some(y) = &ycb {
        write_ycb_extras(y, &spec, &args.out, args.parts_png.as_deref())?;
    }
    let mass = scene.object.mass_properties();
    println!(
        "{} {} (seed {}, yaw {:.1}°, scale {}): {} triangles, {:.3} kg",
        spec.class,
        match &ycb {
            Some(y) => y.id.clone(),
            None => format!("instance {}", spec.instance),
        },
        spec.seed,
        args.yaw_deg,
        spec.scale,
        scene.object.mesh.triangles.len(),
        mass.mass_kg
    );
    let centre = scene
        .object
        .mesh
        .bounds()
        .map(|(lo, hi)| (lo.coords + hi.coords) * 0.5)
        .unwrap_or_default();
    for (i, frame) in scene.capture.frames.iter().enumerate() {
        let object_px = frame
            .mask
            .as_ref()
            .map_or(0, |m| m.object.iter().filter(|&&b| b).count());
        let valid_px = frame.depth.depth_m.iter().filter(|&&d| d > 0.0).count();
        let target_distance_m = (frame.world_from_camera.translation.vector - centre).norm();
        println!(
            "  view {i}: {object_px} object pixels, {valid_px} valid depths, {} keypoints, camera {:.3} m from the object centre",
            frame.keypoints_2d.len(),
            target_distance_m
        );
    }
    println!(
        "rendered 4 × {}×{} in {render_ms:.0} ms, wrote {} in {write_ms:.0} ms",
        config.intrinsics.width,
        config.intrinsics.height,
        args.out.display()
    );
    Ok(())
}

/// The scan surface (world frame) beside the capture, the mass split, and the parts picture.
fn write_ycb_extras(
    ycb: &YcbObject,
    spec: &SceneSpec,
    out: &Path,
    parts_png: Option<&Path>,
) -> anyhow::Result<()> {
    let world_from_object = keygrasp::geometry::Isometry3::rotation(Vector3::z() * spec.yaw_rad);
    let surface = ycb
        .surface_mesh()
        .scaled(spec.scale)
        .transformed(&world_from_object);
    keygrasp::geometry::ply::write_mesh(&out.join("surface.ply"), &surface, None)?;
    let masses: Vec<String> = ycb
        .material_mass_kg
        .iter()
        .map(|(m, kg)| format!("{m} {:.1} g", kg * 1e3))
        .collect();
    println!("{}: {}", ycb.id, masses.join(", "));
    if let Some(path) = parts_png {
        draw_parts(ycb, path)?;
    }
    Ok(())
}

/// Surface samples coloured by part (in the order of the object's part list), keypoints
/// in green; an oblique view to `path` and a view from above to `<stem>_top.png`.
fn draw_parts(ycb: &YcbObject, path: &Path) -> anyhow::Result<()> {
    let object = &ycb.object;
    let surface = ycb.surface_mesh();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let samples = surface.sample_uniform(40_000, &mut rng);
    // surface triangle t is the t-th non-cap triangle of the object
    let object_triangle: Vec<usize> = (0..object.mesh.triangles.len())
        .filter(|&t| !ycb.cap_triangle[t])
        .collect();
    let denominator = (object.parts.len().max(2) - 1) as f64;
    let points: Vec<Point3> = samples.iter().map(|(p, _)| *p).collect();
    let normals: Vec<Vector3> = samples
        .iter()
        .map(|(_, t)| surface.triangle_normal(*t))
        .collect();
    let scores: Vec<f64> = samples
        .iter()
        .map(|(_, t)| object.triangle_part[object_triangle[*t]] as f64 / denominator)
        .collect();
    let scene = HeatmapScene {
        points: &points,
        normals: Some(&normals),
        scores: &scores,
        keypoints: &object.keypoints,
        links: &[],
    };
    let top = path.with_file_name(format!(
        "{}_top.png",
        path.file_stem().and_then(|s| s.to_str()).unwrap_or("parts")
    ));
    for (file, elevation_deg) in [(path.to_path_buf(), 35.0f64), (top, 85.0)] {
        let view = render_heatmap(
            &scene,
            &ViewConfig {
                elevation_rad: elevation_deg.to_radians(),
                ..ViewConfig::default()
            },
        )?;
        view.save_png(&file)?;
        println!("wrote {}", file.display());
    }
    let legend: Vec<String> = object
        .parts
        .iter()
        .enumerate()
        .map(|(i, p)| format!("{} = colour {:.2}", p.name, i as f64 / denominator))
        .collect();
    println!("parts (0 dark → 1 pale): {}", legend.join(", "));
    for (name, p) in &object.keypoints {
        println!(
            "  keypoint {name}: ({:.1}, {:.1}, {:.1}) mm",
            p.x * 1e3,
            p.y * 1e3,
            p.z * 1e3
        );
    }
    Ok(())
}
