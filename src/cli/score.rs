//! `keygrasp score`: fuse a capture, triangulate its keypoints and score the surface with a
//! task model — the heatmap of the paper's Fig. 3 and 4 as a PLY (float property `score`,
//! colours lighter-is-better, keypoints in a sidecar JSON) and a PNG a person can look at.
//! With a synthetic capture's ground truth it also prints the mean score per part.
//! The surface includes the completed points (unless `--no-completion`): the PLY marks them
//! with `completed` = 1 and the PNG draws them paler.

use anyhow::Context;
use keygrasp::capture::Capture;
use keygrasp::fusion::{ExtractConfig, FusionConfig};
use keygrasp::geometry::ply::{origin_flags, write_points_to, ByteProperty, PointProperty};
use keygrasp::geometry::{Plane, PointOrigin};
use keygrasp::pipeline::perceive::{perceive_frames_with, PerceiveOptions};
use keygrasp::store::ModelStore;
use keygrasp::task_model::ModelRegistry;
use keygrasp::viz::heatmap::{render_heatmap_with_origin, score_colour, HeatmapScene, ViewConfig};
use parry3d_f64::query::PointQueryWithLocation;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Flags.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Capture directory (keygrasp-capture/1).
    #[arg(long)]
    capture: PathBuf,
    /// Task to score for (e.g. handover, tool_use, pour).
    #[arg(long)]
    task: String,
    /// Model directory.
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// Voxel size of the fusion, millimetres.
    #[arg(long, default_value_t = 2.0)]
    voxel_mm: f64,
    /// Write the scored surface here (PLY); keypoints go to `<file>.keypoints.json`.
    #[arg(long)]
    ply: Option<PathBuf>,
    /// Write a rendered heatmap here (PNG).
    #[arg(long)]
    png: Option<PathBuf>,
    /// Score the observed surface only: no shape completion.
    #[arg(long)]
    no_completion: bool,
}

/// Runs fusion, triangulation and scoring and writes the requested files.
pub fn run(args: Args) -> anyhow::Result<()> {
    let capture = Capture::load(&args.capture)
        .with_context(|| format!("loading capture {}", args.capture.display()))?;
    let store = ModelStore::open(&args.models)
        .with_context(|| format!("opening model directory {}", args.models.display()))?;
    let registry = ModelRegistry::load(&store)?;
    let class = registry.class(&capture.object_class)?.clone();
    let model = registry.resolve(&capture.object_class, &args.task)?;
    if !(args.voxel_mm.is_finite() && args.voxel_mm > 0.0) {
        anyhow::bail!("--voxel-mm must be positive, got {}", args.voxel_mm);
    }
    let fusion = FusionConfig {
        voxel_size_m: args.voxel_mm * 1e-3,
        ..FusionConfig::default()
    };
    let extract = ExtractConfig {
        point_spacing_m: args.voxel_mm * 1e-3,
        variation_k: 20,
        seed: 0,
    };
    let mut options = PerceiveOptions {
        table: capture.table.unwrap_or_else(Plane::table_z0),
        ..PerceiveOptions::default()
    };
    if args.no_completion {
        options.completion = None;
    }
    let perception = perceive_frames_with(
        &capture.frames,
        &fusion,
        &class,
        &capture.keypoints_3d,
        &extract,
        &options,
    )?;
    let surface = &perception.extraction.surface;
    let keypoints = &perception.keypoints.keypoints;
    let scores = model.score(&surface.points, keypoints)?;
    let mean = scores.iter().sum::<f64>() / scores.len() as f64;
    let high = scores.iter().filter(|&&s| s > 0.5).count();
    println!(
        "{} {}: model {} v{}{}; {} points, mean T {:.3}, {:.1} % above 0.5",
        capture.object_class,
        args.task,
        model.model_id(),
        model.version(),
        if model.is_borrowed() {
            " (borrowed)"
        } else {
            ""
        },
        scores.len(),
        mean,
        100.0 * high as f64 / scores.len() as f64
    );
    let completed: Vec<f64> = scores
        .iter()
        .zip(&surface.origin)
        .filter(|(_, o)| **o == PointOrigin::Completed)
        .map(|(s, _)| *s)
        .collect();
    if !completed.is_empty() {
        println!(
            "  {} of the points are completed, mean T {:.3} on them",
            completed.len(),
            completed.iter().sum::<f64>() / completed.len() as f64
        );
    }
    for (name, p) in keypoints {
        let rms = perception.keypoints.rms_reprojection_px.get(name);
        println!(
            "  keypoint {name}: ({:.4}, {:.4}, {:.4}) m{}",
            p.x,
            p.y,
            p.z,
            rms.map_or(String::new(), |r| format!(", rms {r:.2} px"))
        );
    }
    if !perception.keypoints.missing.is_empty() {
        println!(
            "  missing keypoints: {}",
            perception.keypoints.missing.join(", ")
        );
    }
    if let Some(truth) = &capture.ground_truth {
        if let Some(labels) = &truth.triangle_part {
            let parry = truth.mesh.to_parry()?;
            let mut by_part: BTreeMap<&str, (f64, usize)> = BTreeMap::new();
            for (p, s) in surface.points.iter().zip(&scores) {
                let (_, (triangle, _)) = parry.project_local_point_and_get_location(p, false);
                if let Some(label) = labels.get(triangle as usize) {
                    let entry = by_part.entry(label.as_str()).or_default();
                    entry.0 += s;
                    entry.1 += 1;
                }
            }
            for (part, (sum, n)) in by_part {
                println!(
                    "  part {part}: mean T {:.3} over {n} points",
                    sum / n as f64
                );
            }
        }
    }
    if let Some(path) = &args.ply {
        let colours: Vec<[u8; 3]> = scores.iter().map(|&s| score_colour(s)).collect();
        let flags = origin_flags(&surface.origin);
        let io = |e: std::io::Error| anyhow::anyhow!("writing {}: {e}", path.display());
        let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
        write_points_to(
            &mut out,
            path,
            &surface.points,
            Some(&surface.normals),
            Some(&colours),
            &[
                PointProperty {
                    name: "score",
                    values: &scores,
                },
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
        )?;
        std::io::Write::flush(&mut out).map_err(io)?;
        let sidecar = path.with_extension("keypoints.json");
        let json = serde_json::json!({
            "keypoints": keypoints,
            "missing": perception.keypoints.missing,
            "model": model.model_id(),
            "version": model.version(),
        });
        std::fs::write(&sidecar, serde_json::to_vec_pretty(&json)?)
            .with_context(|| format!("writing {}", sidecar.display()))?;
        println!("wrote {} and {}", path.display(), sidecar.display());
    }
    if let Some(path) = &args.png {
        let links: Vec<(String, String)> = class
            .links
            .iter()
            .map(|l| (l.from.clone(), l.to.clone()))
            .collect();
        let view = render_heatmap_with_origin(
            &HeatmapScene {
                points: &surface.points,
                normals: Some(&surface.normals),
                scores: &scores,
                keypoints,
                links: &links,
            },
            Some(&surface.origin),
            &ViewConfig::facing_best(&surface.points, &scores),
        )?;
        view.save_png(path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
