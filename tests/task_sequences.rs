//! Task sequences (eq. 5 over several tasks): on a rendered cup, a compatible sequence gives
//! grasps whose P3 is the product of the tasks' factors; contradictory tasks (pour on the
//! handle, handover on the body) give no grasp and a reason naming both; a one-task sequence
//! plans exactly as the single task does; and the same over gRPC, where every grasp carries
//! a success probability in [0, 1] that does not fall with the score.

mod service_common;

use keygrasp::fusion::FusionConfig;
use keygrasp::geometry::Plane;
use keygrasp::grasp::{Gripper, PlannerConfig};
use keygrasp::pipeline::{plan_sequence, MemoryBudget, ObjectSession, Observation, PlanRequest};
use keygrasp::robot::{default_world_from_base, Reachability, Robot};
use keygrasp::service::proto::v1 as pb;
use keygrasp::sim::{render_scene, RenderConfig, SceneSpec};
use keygrasp::store::ModelStore;
use keygrasp::task_model::{ModelRegistry, TaskSequence};
use service_common::{open, shipped_models, stream, test_config, wire_frames, TestServer};
use std::sync::Arc;
use tonic::Code;

struct Fixture {
    session: ObjectSession,
    registry: ModelRegistry,
    gripper: Gripper,
    reach: Reachability,
}

fn cup() -> Fixture {
    let models = shipped_models();
    let store = ModelStore::open(&models).unwrap();
    let registry = ModelRegistry::load(&store).unwrap();
    let class = store.classes().unwrap()["cup"].clone();
    let spec = SceneSpec {
        class: "cup".into(),
        instance: 2,
        seed: 3,
        yaw_rad: 0.0,
        scale: 1.0,
    };
    let capture = render_scene(&spec, &RenderConfig::default())
        .unwrap()
        .capture;
    let table = capture.table.unwrap_or_else(Plane::table_z0);
    let gripper = Gripper::load(&models.join("grippers/panda_hand.json")).unwrap();
    let robot = Robot::from_urdf(&models.join("robots/panda.urdf")).unwrap();
    let reach = Reachability::new(
        Arc::new(robot),
        default_world_from_base(),
        gripper.flange_from_tcp().unwrap(),
    )
    .with_table(Some(table));
    let mut session = ObjectSession::new(
        Arc::new(class),
        table,
        FusionConfig::default(),
        MemoryBudget::unlimited(),
    )
    .unwrap();
    let mut keypoints_3d = capture.keypoints_3d.clone();
    for frame in capture.frames {
        session
            .integrate(Observation {
                frame,
                keypoints_3d: std::mem::take(&mut keypoints_3d),
            })
            .unwrap();
    }
    Fixture {
        session,
        registry,
        gripper,
        reach,
    }
}

fn config() -> PlannerConfig {
    PlannerConfig {
        max_grasps: 5,
        seed: 1,
        ..PlannerConfig::default()
    }
}

#[test]
fn sequences_multiply_factors_and_name_the_conflicting_pair() {
    let mut f = cup();
    let request = PlanRequest {
        model: None,
        gripper: &f.gripper,
        reach: &f.reach,
        config: config(),
    };

    // A compatible sequence: handover, then a second constraint with the handover model's
    // regions under another name (a "carry" that wants the body too).
    let handover = f.registry.resolve("cup", "handover").unwrap();
    let mut carry = f.registry.resolve("cup", "handover").unwrap();
    carry.task = "carry".into();
    let both = TaskSequence::new(vec![handover, carry]).unwrap();
    let planned = plan_sequence(&mut f.session, &both, &request).unwrap();
    let grasps = &planned.plan.report.output.grasps;
    assert!(
        !grasps.is_empty(),
        "{:?}",
        planned.plan.report.output.refusal
    );
    assert!(planned.conflict.is_none());
    assert_eq!(planned.factors.len(), grasps.len());
    for (g, factors) in grasps.iter().zip(&planned.factors) {
        let tasks: Vec<&str> = factors.iter().map(|f| f.task.as_str()).collect();
        assert_eq!(tasks, ["handover", "carry"]);
        let product: f64 = factors.iter().map(|f| f.factor).product();
        assert!(
            (product - g.score.p3).abs() < 1e-9,
            "P3 {} is not the product of the factors {factors:?}",
            g.score.p3
        );
        assert!(g.score.p3 >= config().p3_floor);
    }

    // Contradictory tasks: pour wants the handle, handover the body.
    let pour = f.registry.resolve("cup", "pour").unwrap();
    let handover = f.registry.resolve("cup", "handover").unwrap();
    let contradictory = TaskSequence::new(vec![pour, handover]).unwrap();
    let planned = plan_sequence(&mut f.session, &contradictory, &request).unwrap();
    let output = &planned.plan.report.output;
    assert!(
        output.grasps.is_empty(),
        "a grasp meeting only one task was returned"
    );
    assert!(output.not_task_suitable.is_none());
    let conflict = planned.conflict.expect("a conflict");
    assert_eq!(
        (conflict.task_a.as_str(), conflict.task_b.as_str()),
        ("pour", "handover")
    );
    assert!(conflict.proven && conflict.best_joint_t < config().p3_floor);
    assert!(
        conflict.best_t.iter().all(|t| *t >= config().p3_floor),
        "{conflict:?}"
    );
    let refusal = output.refusal.as_ref().expect("a refusal");
    assert!(
        refusal.message.contains("\"pour\"") && refusal.message.contains("\"handover\""),
        "{}",
        refusal.message
    );

    // A one-task sequence is the single-task plan, grasp for grasp.
    let single = f.registry.resolve("cup", "handover").unwrap();
    let direct = f
        .session
        .plan(&PlanRequest {
            model: Some(&single),
            gripper: &f.gripper,
            reach: &f.reach,
            config: config(),
        })
        .unwrap();
    let one = TaskSequence::new(vec![single.clone()]).unwrap();
    let planned = plan_sequence(&mut f.session, &one, &request).unwrap();
    assert_eq!(
        planned.plan.report.output.grasps,
        direct.report.output.grasps
    );

    // A repeated task is refused.
    assert!(TaskSequence::new(vec![single.clone(), single]).is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_grasp_takes_a_task_list_and_every_grasp_has_a_success_probability() {
    let server = TestServer::start(test_config(shipped_models())).await;
    let mut client = server.client().await;
    let id = open(&mut client, "cup").await.unwrap();
    stream(&mut client, &id, &wire_frames("cup", 1, 0))
        .await
        .unwrap();
    let plan = |task: &str, tasks: &[&str]| pb::PlanGraspRequest {
        session_id: id.clone(),
        task: task.into(),
        tasks: tasks.iter().map(|t| t.to_string()).collect(),
        max_grasps: 5,
        seed: 1,
        ..Default::default()
    };

    let conflict = client
        .plan_grasp(plan("", &["pour", "handover"]))
        .await
        .unwrap()
        .into_inner();
    assert!(!conflict.found && conflict.grasps.is_empty());
    assert_eq!(conflict.tasks, ["pour", "handover"]);
    let c = conflict.conflict.expect("the conflicting pair");
    assert_eq!((c.task_a.as_str(), c.task_b.as_str()), ("pour", "handover"));
    let refusal = conflict.refusal.expect("a refusal");
    assert!(refusal.message.contains("pour") && refusal.message.contains("handover"));

    let single = client
        .plan_grasp(plan("handover", &[]))
        .await
        .unwrap()
        .into_inner();
    assert!(single.found, "{:?}", single.refusal);
    assert_eq!(single.tasks, ["handover"]);
    let mut by_score: Vec<(f64, f64)> = single
        .grasps
        .iter()
        .map(|g| {
            let calibration = g.calibration.as_ref().expect("provenance");
            assert_eq!(calibration.method, "isotonic");
            assert!(calibration.sim_samples > 0, "{calibration:?}");
            assert!(g.task_factors.is_empty());
            (g.score.as_ref().unwrap().total, g.success_probability)
        })
        .collect();
    by_score.sort_by(|a, b| a.0.total_cmp(&b.0));
    for w in by_score.windows(2) {
        assert!(
            w[1].1 >= w[0].1,
            "probability falls with the score: {by_score:?}"
        );
    }
    assert!(by_score.iter().all(|(_, p)| (0.0..=1.0).contains(p)));

    let disagree = client
        .plan_grasp(plan("pour", &["handover", "pour"]))
        .await
        .unwrap_err();
    assert_eq!(disagree.code(), Code::InvalidArgument);
    let repeated = client
        .plan_grasp(plan("", &["pour", "pour"]))
        .await
        .unwrap_err();
    assert_eq!(
        repeated.code(),
        Code::InvalidArgument,
        "{}",
        repeated.message()
    );
    let unknown = client
        .plan_grasp(plan("", &["pour", "juggle"]))
        .await
        .unwrap_err();
    assert_eq!(unknown.code(), Code::NotFound);
    server.stop().await;
}
