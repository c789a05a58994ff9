//! `keygrasp reconstruct`: fuses every frame of a capture into a pSDF (eq. 1), extracts the
//! surface, optionally writes it as a PLY point cloud (normals, `uncertainty`, `variation`),
//! and reports timings and, for synthetic captures, accuracy / completeness / chamfer.

use anyhow::Context;
use keygrasp::capture::Capture;
use keygrasp::fusion::metrics::extraction_metrics;
use keygrasp::fusion::{ExtractConfig, FusionConfig, PsdfGrid};
use keygrasp::geometry::ply::{write_points, PointProperty};
use std::path::PathBuf;
use std::time::Instant;

/// Flags.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Capture directory (keygrasp-capture/1).
    #[arg(long)]
    pub capture: PathBuf,
    /// Voxel size, millimetres.
    #[arg(long, default_value_t = 2.0)]
    pub voxel_mm: f64,
    /// Truncation distance, millimetres (default: 3 voxels).
    #[arg(long)]
    pub truncation_mm: Option<f64>,
    /// Spacing of the extracted surface points, millimetres.
    #[arg(long, default_value_t = 3.0)]
    pub spacing_mm: f64,
    /// Write the surface points here as PLY.
    #[arg(long)]
    pub ply: Option<PathBuf>,
    /// Print one JSON object instead of a text summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let capture = Capture::load(&args.capture)
        .with_context(|| format!("loading capture {}", args.capture.display()))?;
    let voxel_size_m = args.voxel_mm / 1000.0;
    let fusion = FusionConfig {
        voxel_size_m,
        truncation_m: args
            .truncation_mm
            .map_or(3.0 * voxel_size_m, |t| t / 1000.0),
        ..FusionConfig::default()
    };
    let extract = ExtractConfig {
        point_spacing_m: args.spacing_mm / 1000.0,
        ..ExtractConfig::default()
    };
    let mut grid = PsdfGrid::new(fusion)?;
    let start = Instant::now();
    let (mut used, mut dropped) = (0usize, 0usize);
    for (i, frame) in capture.frames.iter().enumerate() {
        let stats = grid
            .integrate(frame)
            .with_context(|| format!("fusing frame {i}"))?;
        used += stats.pixels_used;
        dropped += stats.pixels_dropped;
    }
    let integrate_ms = start.elapsed().as_secs_f64() * 1000.0;
    let start = Instant::now();
    let extraction = grid.extract(&extract)?;
    let extract_ms = start.elapsed().as_secs_f64() * 1000.0;
    let surface = &extraction.surface;
    if let Some(path) = &args.ply {
        write_points(
            path,
            &surface.points,
            Some(&surface.normals),
            None,
            &[
                PointProperty {
                    name: "uncertainty",
                    values: &surface.uncertainty_m,
                },
                PointProperty {
                    name: "variation",
                    values: &surface.variation,
                },
            ],
        )
        .with_context(|| format!("writing {}", path.display()))?;
    }
    let frames = capture.frames.len().max(1);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mut report = serde_json::json!({
        "points": surface.len(),
        "frames": capture.frames.len(),
        "voxel_mm": args.voxel_mm,
        "truncation_mm": fusion.truncation_m * 1000.0,
        "integrate_ms_per_frame": integrate_ms / frames as f64,
        "extract_ms": extract_ms,
        "blocks": grid.block_count(),
        "memory_bytes": grid.memory_bytes(),
        "mesh_triangles": extraction.mesh.triangles.len(),
        "pixels_used": used,
        "pixels_dropped": dropped,
        "mean_uncertainty_mm": mean(&surface.uncertainty_m) * 1000.0,
        "mean_variation": mean(&surface.variation),
    });
    if let Some(truth) = &capture.ground_truth {
        let metrics = extraction_metrics(&extraction, &truth.mesh, &capture.frames, 0.0005);
        report["accuracy_mm"] = metrics.accuracy_mm.into();
        report["completeness_mm"] = metrics.completeness_mm.into();
        report["chamfer_mm"] = metrics.chamfer_mm.into();
    }
    if args.json {
        println!("{report}");
    } else {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(())
}
