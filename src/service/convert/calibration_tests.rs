//! The probabilities on the wire: a task grasp's success, a sequence's product with its
//! parts, and the grasp offered as not task-suitable with its hold probability.

use super::*;
use crate::grasp::{Contact, Grasp, PlanOutput, Refusal, RefusalReason, Score};
use crate::outcomes::{
    CalibrationFile, CalibrationSample, Calibrator, GraspScore, HoldSample, PlanCalibration,
};
use crate::pipeline::plan::{ModelUsed, PlanReport};
use std::collections::BTreeMap;

fn grasp(total: f64, p3: f64) -> Grasp {
    Grasp {
        world_from_tcp: crate::geometry::Isometry3::identity(),
        width_m: 0.04,
        contacts: vec![Contact {
            point: Point3::new(0.0, 0.02, 0.05),
            normal: crate::geometry::Vector3::y(),
        }],
        score: Score {
            total,
            p1: 0.9,
            p2: 0.6,
            p3,
            p4: 0.7,
        },
        joints: [0.0; 7],
    }
}

fn calibrator() -> Calibrator {
    let mut prior = BTreeMap::new();
    for key in ["cup/pour", "cup/handover"] {
        prior.insert(
            key.to_string(),
            (0..20)
                .map(|i| CalibrationSample {
                    score: i as f64 / 20.0,
                    success: i >= 8,
                })
                .collect(),
        );
    }
    let mut hold = BTreeMap::new();
    hold.insert(
        "cup".to_string(),
        (0..20)
            .map(|i| HoldSample {
                stability: i as f64 / 20.0,
                held: i >= 5,
            })
            .collect(),
    );
    Calibrator::new(Some(CalibrationFile::new("test".into(), prior, hold)))
}

fn planned(output: PlanOutput, tasks: &[&str]) -> PlannedGrasps {
    PlannedGrasps {
        plan_id: "p".into(),
        report: PlanReport {
            dropped: Default::default(),
            timings: Default::default(),
            output,
            keypoints: Default::default(),
            model: Some(ModelUsed {
                id: "cup/pour".into(),
                version: 1,
            }),
            baseline: false,
            task_scores: None,
        },
        missing_keypoints: Vec::new(),
        model_id: "cup/pour".into(),
        model_version: 1,
        tasks: tasks.iter().map(|t| t.to_string()).collect(),
        task_factors: Vec::new(),
        not_task_suitable_factors: Vec::new(),
        conflict: None,
        success: Vec::new(),
        not_task_suitable_success: None,
    }
}

#[test]
fn the_grasp_offered_apart_carries_its_hold_probability_and_says_so() {
    let c = calibrator();
    let apart = grasp(0.5, 0.1);
    let output = PlanOutput {
        refusal: Some(Refusal {
            reason: RefusalReason::P3BelowFloor,
            message: "P3 0.100".into(),
        }),
        not_task_suitable: Some(apart.clone()),
        ..PlanOutput::default()
    };
    let mut p = planned(output, &["pour"]);
    p.not_task_suitable_success =
        Some(c.estimate_hold("cup", crate::outcomes::stability_score(&apart.score)));
    let wire = plan_response_to_pb(&p);
    assert!(!wire.found && wire.grasps.is_empty());
    let g = wire.not_task_suitable.expect("the grasp apart");
    let prov = g.calibration.expect("its provenance");
    assert_eq!(prov.outcome, "held");
    assert_eq!(
        (prov.key.as_str(), prov.method.as_str()),
        ("cup", "isotonic")
    );
    assert_eq!(prov.sim_samples, 20);
    assert!(g.success_probability > 0.5 && g.success_probability <= 1.0);
    // Its stability is 0.8·(0.625·0.9 + 0.375·0.6) + 0.2·0.7 = 0.77, not the total 0.5.
    assert!((prov.calibrated_score - 0.77).abs() < 1e-9, "{prov:?}");
}

#[test]
fn a_sequence_grasp_carries_the_product_and_its_parts() {
    let c = calibrator();
    let g = grasp(0.6, 0.56);
    let inputs = [GraspScore {
        total: 0.6,
        p3: 0.56,
        factors: vec![0.8, 0.7],
    }];
    let tasks = ["pour".to_string(), "handover".to_string()];
    let success = c.estimate_grasps(
        &PlanCalibration {
            class: "cup",
            tasks: &tasks,
            model_version: 1,
            task_versions: &[1, 4],
            w3_effective: 0.48,
        },
        &inputs,
    );
    let output = PlanOutput {
        grasps: vec![g],
        ..PlanOutput::default()
    };
    let mut p = planned(output, &["pour", "handover"]);
    p.success = success;
    let wire = plan_response_to_pb(&p);
    let g = &wire.grasps[0];
    let prov = g.calibration.as_ref().expect("provenance");
    assert_eq!(prov.key, "cup/pour>handover");
    assert_eq!(
        (prov.method.as_str(), prov.outcome.as_str()),
        ("product_of_tasks", "held_and_task_met")
    );
    assert_eq!(prov.parts.len(), 2);
    assert_eq!(prov.parts[1].key, "cup/handover");
    assert_eq!(prov.parts[1].model_version, 4);
    let product: f64 = prov.parts.iter().map(|p| p.probability).product();
    assert!((g.success_probability - product).abs() < 1e-12, "{prov:?}");
    assert_eq!(prov.probability, g.success_probability);
    // pour alone: 0.6 + 0.48·(0.8 − 0.56); handover alone: 0.6 + 0.48·(0.7 − 0.56).
    assert!(
        (prov.parts[0].calibrated_score - 0.7152).abs() < 1e-9,
        "{prov:?}"
    );
    assert!(
        (prov.parts[1].calibrated_score - 0.6672).abs() < 1e-9,
        "{prov:?}"
    );
    assert!((0.0..=1.0).contains(&g.success_probability));
    assert_eq!(prov.sim_samples, 40);
}
