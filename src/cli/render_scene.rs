//! `keygrasp render-scene`: render a synthetic scene (issue 2) and write it as a
//! keygrasp-capture/1 directory with ground truth.

use anyhow::Context;
use keygrasp::sim::{render_scene, RenderConfig, SceneSpec};
use std::path::PathBuf;
use std::time::Instant;

/// Depth units of 0.1 mm: quantisation (±0.05 mm) stays far below the D415's noise
/// (≥ 0.2 mm at the views' distances).
const DEPTH_SCALE: f64 = 0.0001;

/// Flags.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Object class: cup, hammer, screwdriver, brush, dustpan or spoon.
    #[arg(long)]
    class: String,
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
    let spec = SceneSpec {
        class: args.class.clone(),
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
    let scene = render_scene(&spec, &config).context("rendering the scene")?;
    let render_ms = started.elapsed().as_secs_f64() * 1e3;
    let started = Instant::now();
    scene
        .capture
        .save_with_depth_scale(&args.out, DEPTH_SCALE)
        .with_context(|| format!("writing the capture to {}", args.out.display()))?;
    let write_ms = started.elapsed().as_secs_f64() * 1e3;

    let mass = scene.object.mass_properties();
    println!(
        "{} instance {} (seed {}, yaw {:.1}°, scale {}): {} triangles, {:.3} kg",
        spec.class,
        spec.instance,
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
