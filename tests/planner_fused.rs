//! The planner on what a robot actually has: surfaces fused from four noisy views and
//! keypoints triangulated from noisy 2-D detections, on unseen instances (1–3) at random yaw.
//! Each best grasp is judged on the ground truth (lift and hold) and against the task's part
//! labels, as `keygrasp eval` does (`eval::protocol`).

mod panda_common;

use keygrasp::eval::protocol::{eval_render_config, trial_spec, Bench, ModelKind};
use keygrasp::eval::JudgeConfig;
use keygrasp::grasp::PlannerConfig;
use keygrasp::store::ModelStore;
use keygrasp::task_model::ModelRegistry;
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

#[test]
fn screwdriver_tool_use_holds_the_handle_on_fused_scenes() {
    let store = ModelStore::open(Path::new(&format!("{ROOT}/models"))).unwrap();
    let registry = ModelRegistry::load(&store).unwrap();
    let (gripper, reach) = panda_common::panda();
    let bench = Bench {
        registry: &registry,
        gripper: &gripper,
        reach: &reach,
        planner: PlannerConfig::default(),
        judge: JudgeConfig::default(),
        render: eval_render_config(),
    };
    let models = [ModelKind::Task("tool_use".into())];
    let mut stable = 0;
    for index in 0..3 {
        let spec = trial_spec("screwdriver", index, 11, 1.0);
        let trial = bench.run_trial(&spec, &models, &["tool_use"]).unwrap();
        let result = &trial.models[0];
        println!(
            "instance {} yaw {:.2}: stable {} suits {:?} failure {:?} verdict {:?}",
            trial.instance,
            trial.yaw_rad,
            result.stable,
            result.suits,
            result.planning_failure,
            result.verdict.as_ref().map(|v| v.outcome)
        );
        assert!(
            result.planning_failure.is_none(),
            "instance {}: {:?}",
            trial.instance,
            result.planning_failure
        );
        if result.stable {
            stable += 1;
            assert_eq!(
                result.suits.get("tool_use"),
                Some(&true),
                "instance {}: a stable grasp off the handle: {:?}",
                trial.instance,
                result.suit_reasons
            );
        }
    }
    assert!(stable >= 2, "only {stable} of 3 grasps held");
}

/// The parts each finger touched (from the judge's ground-truth contacts) of the best grasp
/// planned by `model` on `n` unseen scenes of `class`; `None` where no grasp was planned.
fn landing_parts(class: &str, model: ModelKind, seed: u64, n: usize) -> Vec<Option<Vec<String>>> {
    let store = ModelStore::open(Path::new(&format!("{ROOT}/models"))).unwrap();
    let registry = ModelRegistry::load(&store).unwrap();
    let (gripper, reach) = panda_common::panda();
    let bench = Bench {
        registry: &registry,
        gripper: &gripper,
        reach: &reach,
        planner: PlannerConfig::default(),
        judge: JudgeConfig::default(),
        render: eval_render_config(),
    };
    (0..n)
        .map(|index| {
            let spec = trial_spec(class, index, seed, 1.0);
            let trial = bench
                .run_trial(&spec, std::slice::from_ref(&model), &[])
                .unwrap();
            let result = &trial.models[0];
            let parts = result.verdict.as_ref().map(|v| {
                v.contacts
                    .iter()
                    .map(|c| c.part.clone())
                    .collect::<Vec<_>>()
            });
            println!(
                "{class} {} instance {} yaw {:.2}: parts {parts:?} stable {} failure {:?}",
                result.model, trial.instance, trial.yaw_rad, result.stable, result.planning_failure
            );
            parts
        })
        .collect()
}

/// Where the planned grasps landed, with the scenes that got none left out.
fn planned(landings: Vec<Option<Vec<String>>>) -> Vec<Vec<String>> {
    let planned: Vec<Vec<String>> = landings.into_iter().flatten().collect();
    assert!(
        planned.len() >= 2,
        "only {} of 3 scenes got a grasp",
        planned.len()
    );
    planned
}

fn touches(parts: &[String], part: &str) -> bool {
    parts.iter().any(|p| p == part)
}

#[test]
fn screwdriver_handover_takes_the_shaft_and_the_baseline_the_handle() {
    for parts in planned(landing_parts(
        "screwdriver",
        ModelKind::Task("handover".into()),
        12,
        3,
    )) {
        assert!(!touches(&parts, "handle"), "handover grasp on {parts:?}");
        assert!(touches(&parts, "shaft"), "handover grasp on {parts:?}");
    }
    // Uniform sampling lands on the handle, the largest part: it does not follow the task.
    for parts in planned(landing_parts("screwdriver", ModelKind::Baseline, 12, 3)) {
        assert!(touches(&parts, "handle"), "baseline grasp on {parts:?}");
    }
}

#[test]
fn cup_handover_leaves_the_handle_free_and_pour_takes_it() {
    for parts in planned(landing_parts(
        "cup",
        ModelKind::Task("handover".into()),
        12,
        3,
    )) {
        assert!(!touches(&parts, "handle"), "handover grasp on {parts:?}");
    }
    // At least one finger on the handle. The other finger sometimes lands inside the cup or
    // on the body next to the handle, and such grasps do not hold (README, Known problems).
    for parts in planned(landing_parts("cup", ModelKind::Task("pour".into()), 12, 3)) {
        assert!(touches(&parts, "handle"), "pour grasp on {parts:?}");
    }
}
