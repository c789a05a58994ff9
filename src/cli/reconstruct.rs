//! `keygrasp reconstruct`: fuses every frame of a capture into a pSDF (eq. 1), extracts the
//! surface, places the keypoints and completes the unseen surface from the class's
//! symmetries (unless `--no-completion`), optionally writes every point as a PLY cloud
//! (normals, `uncertainty`, `variation`, and `completed` = 1 on completed points), and
//! reports timings, how many points were observed and completed, the unknown fraction of
//! the object's box and, for synthetic captures, accuracy / completeness / chamfer, also
//! split into observed and completed parts, and the median and p90 angular error of the
//! normals on each part.

use anyhow::Context;
use keygrasp::camera::Silhouette;
use keygrasp::capture::Capture;
use keygrasp::completion::metrics::{completed_normal_errors_deg, split_metrics};
use keygrasp::completion::{complete, unknown_fraction, CompletionConfig, SeenFree};
use keygrasp::fusion::metrics::{extraction_metrics, normal_errors, quantile_deg};
use keygrasp::fusion::{ExtractConfig, FusionConfig, PsdfGrid};
use keygrasp::geometry::ply::{origin_flags, write_points_to, ByteProperty, PointProperty};
use keygrasp::geometry::{Plane, Point3, TriMesh};
use keygrasp::pipeline::perceive::{perceive_with, PerceiveOptions};
use keygrasp::store::ModelStore;
use rand::SeedableRng;
use std::io::Write;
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
    /// Report the observed surface only: no shape completion.
    #[arg(long)]
    pub no_completion: bool,
    /// Models directory (class definitions: the symmetries completion uses).
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
}

/// Points sampled on `mesh` at about `spacing_m` (capped), for metrics on the surface
/// rather than on the planner's sparse cloud.
fn dense_samples(mesh: &TriMesh, spacing_m: f64, seed: u64) -> Vec<Point3> {
    if mesh.triangles.is_empty() {
        return Vec::new();
    }
    let count = ((mesh.area_m2() / (spacing_m * spacing_m)) as usize).clamp(1, 400_000);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    mesh.sample_uniform(count, &mut rng)
        .into_iter()
        .map(|(p, _)| p)
        .collect()
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut capture = Capture::load(&args.capture)
        .with_context(|| format!("loading capture {}", args.capture.display()))?;
    super::plan::segment_unmasked(&mut capture)?;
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
    let table = capture.table.unwrap_or_else(Plane::table_z0);
    let class = if args.no_completion {
        None
    } else {
        let store = ModelStore::open(&args.models)
            .with_context(|| format!("opening models directory {}", args.models.display()))?;
        let classes = store.classes().context("reading class definitions")?;
        Some(
            classes
                .get(&capture.object_class)
                .cloned()
                .with_context(|| {
                    format!(
                        "capture's object class '{}' has no definition in {} (completion needs \
                         its symmetries; pass --no-completion to skip it)",
                        capture.object_class,
                        args.models.display()
                    )
                })?,
        )
    };
    let start = Instant::now();
    let (mut extraction, completion, completion_ms) = match &class {
        None => (grid.extract(&extract)?, None, 0.0),
        Some(class) => {
            let options = PerceiveOptions {
                completion: None,
                table,
                ..PerceiveOptions::default()
            };
            let perception = perceive_with(
                &grid,
                &capture.frames,
                class,
                &capture.keypoints_3d,
                &extract,
                &options,
            )?;
            let started = Instant::now();
            let silhouettes: Vec<Silhouette> = capture
                .frames
                .iter()
                .filter_map(Silhouette::of_frame)
                .collect();
            let silhouettes: Vec<&Silhouette> = silhouettes.iter().collect();
            let completion = complete(
                &perception.extraction,
                &perception.keypoints.keypoints,
                class,
                Some(&table),
                Some(&SeenFree {
                    space: &perception.extraction.space,
                    silhouettes: &silhouettes,
                }),
                &CompletionConfig {
                    point_spacing_m: extract.point_spacing_m,
                    ..CompletionConfig::default()
                },
            )?;
            let ms = started.elapsed().as_secs_f64() * 1000.0;
            (perception.extraction, Some(completion), ms)
        }
    };
    let extract_ms = start.elapsed().as_secs_f64() * 1000.0 - completion_ms;
    // Scored before the completion is appended: `normal_errors` counts every point whose
    // projection a camera saw, and a completed point may land near seen truth.
    let observed_normal_errors = capture
        .ground_truth
        .as_ref()
        .map(|truth| normal_errors(&extraction.surface, &truth.mesh, &capture.frames));
    if let Some(c) = &completion {
        extraction.surface.append(&c.surface);
    }
    let surface = &extraction.surface;
    if let Some(path) = &args.ply {
        let flags = origin_flags(&surface.origin);
        let io = |e: std::io::Error| anyhow::anyhow!("writing {}: {e}", path.display());
        let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
        write_points_to(
            &mut out,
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
            &[ByteProperty {
                name: "completed",
                values: &flags,
            }],
        )
        .with_context(|| format!("writing {}", path.display()))?;
        out.flush().map_err(io)?;
    }
    let frames = capture.frames.len().max(1);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mut report = serde_json::json!({
        "points": surface.len(),
        "observed_points": surface.len() - surface.completed_count(),
        "completed_points": surface.completed_count(),
        "unknown_fraction": unknown_fraction(&extraction.space, &surface.points),
        "completion_ms": completion_ms,
        "completed_mesh_triangles": completion.as_ref().map_or(0, |c| c.mesh.triangles.len()),
        "completion": completion.as_ref().map(|c| c.applied.iter().map(|a| serde_json::json!({
            "kind": a.kind,
            "link": a.link,
            "triangles_added": a.triangles_added,
            "note": a.note,
        })).collect::<Vec<_>>()),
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
        let observed = dense_samples(&extraction.mesh, 0.0005, 0xd15c);
        let completed = completion
            .as_ref()
            .map_or_else(Vec::new, |c| dense_samples(&c.mesh, 0.0005, 0xc0de));
        let split = split_metrics(&observed, &completed, &truth.mesh, &capture.frames);
        report["accuracy_observed_mm"] = split.accuracy_observed_mm.into();
        report["accuracy_completed_mm"] = split.accuracy_completed_mm.into();
        report["completeness_observed_mm"] = split.completeness_observed_mm.into();
        report["completeness_completed_mm"] = split.completeness_completed_mm.into();
        report["completeness_whole_mm"] = split.completeness_mm.into();
        report["unseen_truth_samples"] = split.unseen_samples.into();
        if let Some(errors) = &observed_normal_errors {
            report["normal_error_observed_median_deg"] = errors.median_deg().into();
            report["normal_error_observed_p90_deg"] = errors.quantile_deg(0.9).into();
            report["normal_error_observed_points"] = errors.observed_deg.len().into();
            report["normal_error_observed_smoothed_median_deg"] =
                errors.smoothed_median_deg().into();
        }
        let completed_deg = completed_normal_errors_deg(surface, &truth.mesh);
        report["normal_error_completed_median_deg"] = quantile_deg(&completed_deg, 0.5).into();
        report["normal_error_completed_p90_deg"] = quantile_deg(&completed_deg, 0.9).into();
        report["normal_error_completed_points"] = completed_deg.len().into();
    }
    if args.json {
        println!("{report}");
    } else {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(())
}
