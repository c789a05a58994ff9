//! `keygrasp plan` on a synthetic capture written to disk: the JSON object of issue 4, and
//! bad input (an unknown task for the class, a gripper file with a negative opening) as
//! errors that say so.

use keygrasp::sim::{render_scene, RenderConfig, SceneSpec};
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_keygrasp"))
        .arg("plan")
        .args(args)
        .output()
        .expect("runs the binary");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn plan_command_prints_the_issue_4_object_and_rejects_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("cup");
    let spec = SceneSpec {
        class: "cup".into(),
        instance: 2,
        seed: 3,
        yaw_rad: 0.5,
        scale: 1.0,
    };
    render_scene(&spec, &RenderConfig::default())
        .unwrap()
        .capture
        .save(&capture)
        .unwrap();
    let capture = capture.to_str().unwrap();
    let models = format!("{ROOT}/models");

    let (ok, stdout, stderr) = run(&[
        "--capture",
        capture,
        "--task",
        "pour",
        "--models",
        &models,
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    assert_eq!(
        keys,
        [
            "dropped",
            "found",
            "grasps",
            "mass",
            "not_task_suitable",
            "refusal",
            "timings_ms"
        ]
    );
    // Either task grasps, or an explicit refusal saying why; never both.
    let found = v["found"].as_bool().unwrap();
    assert_eq!(found, !v["grasps"].as_array().unwrap().is_empty());
    assert_eq!(found, v["refusal"].is_null(), "{stdout}");
    // The cup's class file gives its ceramic density: a mug of a few hundred grams.
    assert_eq!(v["mass"]["source"], "class_parts");
    let kg = v["mass"]["mass_kg"].as_f64().unwrap();
    assert!(kg > 0.1 && kg < 1.0, "{kg} kg");
    let dropped: u64 = v["dropped"]
        .as_object()
        .unwrap()
        .values()
        .map(|n| n.as_u64().unwrap())
        .sum();
    // Every one of the 135 sampled candidates, and of the 24 rim pinches of a cup whose
    // inside the views saw (`grasp::Rim`), is dropped with a reason or passes; the plan
    // returns at most `--max-grasps` (10) of those that pass.
    let candidates = 135 + 24;
    let returned = v["grasps"].as_array().unwrap().len();
    assert!(returned <= 10, "{stdout}");
    if returned < 10 {
        assert_eq!(dropped as usize + returned, candidates, "{stdout}");
    } else {
        assert!(dropped as usize + returned <= candidates, "{stdout}");
    }
    assert!(v["timings_ms"]["task_scoring"].as_f64().unwrap() >= 0.0);
    // Every grasp carries its calibrated probability of holding and meeting the task (the
    // shipped prior: the CLI sees no reports); a grasp offered apart, that of holding.
    for g in v["grasps"].as_array().unwrap() {
        let p = g["success_probability"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p), "{g}");
        assert_eq!(g["calibration"]["outcome"], "held_and_task_met", "{g}");
        assert_eq!(g["calibration"]["key"], "cup/pour", "{g}");
        assert!(g["calibration"]["sim_samples"].as_u64().unwrap() > 0, "{g}");
        assert_eq!(g["calibration"]["reported_samples"], 0, "{g}");
    }
    if let Some(apart) = v["not_task_suitable"].as_object() {
        assert_eq!(apart["calibration"]["outcome"], "held", "{stdout}");
        assert_eq!(apart["calibration"]["key"], "cup", "{stdout}");
        let p = apart["success_probability"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p), "{stdout}");
    }

    let (ok, _, stderr) = run(&[
        "--capture",
        capture,
        "--task",
        "tool_use",
        "--models",
        &models,
    ]);
    assert!(!ok);
    assert!(
        stderr.contains("unknown task 'tool_use' for class 'cup'"),
        "{stderr}"
    );

    let bad = dir.path().join("bad_hand.json");
    let text = std::fs::read_to_string(format!("{ROOT}/models/grippers/panda_hand.json"))
        .unwrap()
        .replace("\"opening_min_m\": 0.0", "\"opening_min_m\": -0.02");
    std::fs::write(&bad, text).unwrap();
    let (ok, _, stderr) = run(&[
        "--capture",
        capture,
        "--task",
        "pour",
        "--models",
        &models,
        "--gripper",
        bad.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(stderr.contains("negative opening"), "{stderr}");
}
