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
