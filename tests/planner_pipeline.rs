//! `pipeline::plan` on an analytic object: task scores flow from the model into P3 and the
//! report, the baseline needs no model, and missing keypoints are an error that names them.

mod panda_common;

use keygrasp::fusion::{Extraction, SpaceMap};
use keygrasp::geometry::{Plane, Point3};
use keygrasp::grasp::analytic::{cylinder_on_table, sampled_surface};
use keygrasp::grasp::{Gripper, PlannerConfig, PlanningScene};
use keygrasp::keypoints::{Keypoints3d, Triangulation};
use keygrasp::pipeline::plan::{plan, PipelineError, TaskScorer};
use keygrasp::robot::Reachability;
use keygrasp::task_model::TaskModelError;

/// Scores points by their height relative to the `top` keypoint: 1 within 40 mm of it,
/// falling linearly to 0 at 80 mm.
struct NearTop;

impl TaskScorer for NearTop {
    fn model_id(&self) -> String {
        "column/handover".into()
    }
    fn model_version(&self) -> u64 {
        3
    }
    fn required_keypoints(&self) -> Vec<String> {
        vec!["top".into()]
    }
    fn score_points(
        &self,
        points: &[Point3],
        keypoints: &Keypoints3d,
    ) -> Result<Vec<f64>, TaskModelError> {
        let top = keypoints
            .get("top")
            .ok_or_else(|| TaskModelError::NotFinite("no top".into()))?;
        Ok(points
            .iter()
            .map(|p| (1.0 - ((top.z - p.z) - 0.04).max(0.0) / 0.04).clamp(0.0, 1.0))
            .collect())
    }
}

fn setup() -> (Extraction, Gripper, Reachability) {
    let mesh = cylinder_on_table(0.025, 0.18, 48);
    let surface = sampled_surface(&mesh, 5000, 0.001, 4);
    let extraction = Extraction {
        vertex_sigma_m: vec![0.001; mesh.vertices.len()],
        mesh,
        surface,
        space: SpaceMap::unobserved(0.002),
    };
    let (gripper, reach) = panda_common::panda();
    (extraction, gripper, reach)
}

#[test]
fn task_model_steers_the_plan_and_is_reported() {
    let (extraction, gripper, reach) = setup();
    let scene =
        PlanningScene::new(&extraction.surface, &extraction.mesh, &Plane::table_z0()).unwrap();
    let keypoints = Triangulation {
        keypoints: [("top".to_string(), Point3::new(0.0, 0.0, 0.18))].into(),
        ..Default::default()
    };
    let config = PlannerConfig::default();
    let report = plan(
        &extraction,
        &keypoints,
        Some(&NearTop),
        &scene,
        &gripper,
        &reach,
        &config,
    )
    .unwrap();
    let best = &report.output.grasps[0];
    // Both contacts within the fully scored top 40 mm.
    assert!(
        best.contacts.iter().all(|c| c.point.z > 0.14 - 1e-3),
        "{:?}",
        best.contacts
    );
    assert!(best.score.p3 > 0.99);
    let model = report.model.as_ref().unwrap();
    assert_eq!((model.id.as_str(), model.version), ("column/handover", 3));
    assert_eq!(
        report.task_scores.as_ref().unwrap().len(),
        extraction.surface.len()
    );
    assert!(report.output.timings_ms.contains_key("task_scoring"));

    // The baseline plans without a model.
    let baseline = PlannerConfig {
        baseline: true,
        ..PlannerConfig::default()
    };
    let report = plan(
        &extraction,
        &keypoints,
        None,
        &scene,
        &gripper,
        &reach,
        &baseline,
    )
    .unwrap();
    assert!(report.baseline && report.model.is_none() && !report.output.grasps.is_empty());
}

#[test]
fn missing_keypoint_and_missing_model_are_errors_that_say_so() {
    let (extraction, gripper, reach) = setup();
    let scene =
        PlanningScene::new(&extraction.surface, &extraction.mesh, &Plane::table_z0()).unwrap();
    let none = Triangulation::default();
    let err = plan(
        &extraction,
        &none,
        Some(&NearTop),
        &scene,
        &gripper,
        &reach,
        &PlannerConfig::default(),
    )
    .unwrap_err();
    assert!(matches!(err, PipelineError::MissingKeypoints { .. }));
    assert!(err.to_string().contains("[\"top\"]"), "{err}");
    let err = plan(
        &extraction,
        &none,
        None,
        &scene,
        &gripper,
        &reach,
        &PlannerConfig::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("baseline"), "{err}");
}
