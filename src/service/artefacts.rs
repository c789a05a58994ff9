//! Pictures and files of a plan, kept for the dashboard and the demo: the task heatmap with
//! the best grasp drawn as the gripper (task's `viz::heatmap`, planner's `viz::grasp`), and
//! the scored surface as a PLY. Rendering failures never fail a plan: the caller logs them.

use crate::geometry::ply::{origin_flags, write_points_to, ByteProperty, PointProperty};
use crate::grasp::Gripper;
use crate::keypoints::ClassDef;
use crate::pipeline::perceive::Perception;
use crate::pipeline::plan::PlanReport;
use crate::viz::grasp::{draw_grasp, GraspStyle};
use crate::viz::heatmap::{render_heatmap, score_colour, HeatmapScene, ViewConfig};

/// `(heatmap PNG, scored surface PLY)`; both `None` for a baseline plan without a model,
/// which has no scores to show.
pub type Artefacts = (Option<Vec<u8>>, Option<Vec<u8>>);

/// Renders both artefacts.
pub fn render(
    perception: &Perception,
    report: &PlanReport,
    class: &ClassDef,
    gripper: &Gripper,
) -> Result<Artefacts, String> {
    let Some(scores) = report.task_scores.as_deref() else {
        return Ok((None, None));
    };
    let surface = &perception.extraction.surface;
    let links: Vec<(String, String)> = class
        .links
        .iter()
        .map(|l| (l.from.clone(), l.to.clone()))
        .collect();
    let scene = HeatmapScene {
        points: &surface.points,
        normals: Some(&surface.normals),
        scores,
        keypoints: &report.keypoints,
        links: &links,
    };
    let view_config = ViewConfig {
        width_px: 480,
        height_px: 360,
        ..ViewConfig::default()
    };
    let mut view = render_heatmap(&scene, &view_config).map_err(|e| e.to_string())?;
    if let Some(best) = report.output.grasps.first() {
        let camera = view.clone();
        let project =
            |p: &crate::geometry::Point3| camera.world_to_pixel(p).map(|(u, v, _)| (u, v));
        draw_grasp(
            &mut view.image,
            &project,
            gripper,
            best,
            &GraspStyle::default(),
        );
    }
    let png = view.png_bytes().map_err(|e| e.to_string())?;

    let colours: Vec<[u8; 3]> = scores.iter().map(|&s| score_colour(s)).collect();
    let properties = [
        PointProperty {
            name: "score",
            values: scores,
        },
        PointProperty {
            name: "uncertainty",
            values: &surface.uncertainty_m,
        },
    ];
    let flags = origin_flags(&surface.origin);
    let mut ply = Vec::new();
    write_points_to(
        &mut ply,
        std::path::Path::new("surface.ply"),
        &surface.points,
        Some(&surface.normals),
        Some(&colours),
        &properties,
        &[ByteProperty {
            name: "completed",
            values: &flags,
        }],
    )
    .map_err(|e| e.to_string())?;
    Ok((Some(png), Some(ply)))
}
