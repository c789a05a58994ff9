//! Replays the grasps of an evaluation report (`report.json` of `keygrasp eval --physics`) in
//! both judges, on the trial's ground truth rebuilt from its spec, and prints what each judge
//! saw. A diagnostic, not a check: it is ignored unless asked for, and reads the report named
//! by `KEYGRASP_REPLAY` (only the disagreements unless `KEYGRASP_REPLAY_ALL` is set):
//!
//! `KEYGRASP_REPLAY=out/eval/report.json cargo test --test eval_physics_replay -- --ignored --nocapture`

use keygrasp::eval::physics::{PhysicsConfig, PhysicsJudge, RigidObject};
use keygrasp::eval::{Judge, JudgeConfig};
use keygrasp::geometry::{Isometry3, Plane, Vector3};
use keygrasp::grasp::Gripper;
use keygrasp::sim::make_instance;
use std::path::Path;

fn gripper() -> Gripper {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/grippers/panda_hand.json"
    );
    Gripper::load(Path::new(path)).expect("shipped gripper loads")
}

#[test]
#[ignore = "diagnostic: needs KEYGRASP_REPLAY=<report.json>"]
fn replay_report_grasps() {
    let Ok(path) = std::env::var("KEYGRASP_REPLAY") else {
        eprintln!("set KEYGRASP_REPLAY to a report.json");
        return;
    };
    let all = std::env::var("KEYGRASP_REPLAY_ALL").is_ok();
    let limit: usize = std::env::var("KEYGRASP_REPLAY_LIMIT")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let text = std::fs::read_to_string(&path).expect("report readable");
    let report: serde_json::Value = serde_json::from_str(&text).expect("report is JSON");
    let gripper = gripper();
    let table = Plane::table_z0();
    let mut shown = 0;
    for trial in report["trials"].as_array().expect("trials") {
        let class = trial["class"].as_str().expect("class");
        let instance = trial["instance"].as_u64().expect("instance") as u32;
        let yaw = trial["yaw_rad"].as_f64().expect("yaw");
        let scale = trial["scale"].as_f64().expect("scale");
        for m in trial["models"].as_array().expect("models") {
            let (Some(qs), Some(engine), Some(grasp)) = (
                m["verdict"].as_object(),
                m["physics"].as_object(),
                m["grasp"].as_object(),
            ) else {
                continue;
            };
            let qs_holds = qs["outcome"] == "holds";
            let engine_held = engine["outcome"] == "held";
            if !all && qs_holds == engine_held {
                continue;
            }
            if shown >= limit {
                return;
            }
            shown += 1;
            let pose: Isometry3 =
                serde_json::from_value(grasp["world_from_tcp"].clone()).expect("pose");
            let width = grasp["width_m"].as_f64().expect("width");
            let object = make_instance(class, instance)
                .expect("instance")
                .placed(&Isometry3::rotation(Vector3::z() * yaw), scale);
            let judge = Judge::new(&object, &table, &gripper, JudgeConfig::default()).expect("qs");
            let rigid = RigidObject::from_sim(&object).expect("decomposes");
            let pieces = rigid.pieces.len();
            let engine_judge =
                PhysicsJudge::new(rigid, &table, &gripper, PhysicsConfig::default()).expect("eng");
            let v = judge.judge(&pose, width);
            let p = engine_judge.judge(&pose, width);
            let y = pose.rotation * Vector3::y();
            let z = pose.rotation * Vector3::z();
            println!(
                "\n== {class} {instance} seed {} / {}: width {:.1} mm, closing {:.2?}, approach {:.2?}, {pieces} pieces",
                trial["seed"],
                m["model"],
                width * 1e3,
                y.as_slice(),
                z.as_slice()
            );
            println!("  qs: {:?} {}", v.outcome, v.reason);
            for c in &v.contacts {
                println!(
                    "    contact {:?} normal {:.2?} part {} patch r {:.1} mm travel {:.1} mm",
                    c.point.map(|x| (x * 1e3).round()),
                    c.normal,
                    c.part,
                    c.patch_radius_m * 1e3,
                    c.travel_m * 1e3
                );
            }
            if let Some(h) = &v.hold {
                for c in &h.contacts {
                    println!("    load {c:?}");
                }
            }
            println!(
                "  com {:?} mass {:.3}",
                v.centre_of_mass.map(|x| (x * 1e3).round()),
                v.mass_kg
            );
            println!("  engine: {:?} {}", p.outcome, p.reason);
        }
    }
}
