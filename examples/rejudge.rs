//! Re-judges the grasps an eval recorded, without planning again: reads an eval's
//! `report.json`, rebuilds each procedural trial's ground-truth object from its scene spec,
//! and judges every recorded grasp with the quasi-static judge and with the physics engine
//! under the settings given on the command line. It is the tool for checking a judge change
//! (engine settings, contact model) against the grasps of a whole Table I run in minutes.
//!
//! ```text
//! cargo run --release --example rejudge -- /tmp/eval/report.json \
//!     [--substeps 64] [--pgs 1] [--friction simplified|coulomb] [--only-disagreements] \
//!     [--every N]
//! ```
//!
//! `--only-disagreements` re-judges only the grasps where the recorded verdicts of the two
//! judges differ; `--every N` takes one grasp in N of the rest as well, to check that a
//! change does not break agreements. Prints the confusion matrix and each changed verdict.

use keygrasp::eval::judge::{Judge, JudgeConfig};
use keygrasp::eval::physics::{PhysicsConfig, PhysicsJudge, RigidObject};
use keygrasp::geometry::{Isometry3, Plane, Vector3};
use keygrasp::grasp::Gripper;
use std::path::Path;

struct Args {
    report: String,
    substeps: usize,
    pgs: usize,
    simplified: bool,
    only_disagreements: bool,
    every: usize,
}

fn parse_args() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let mut args = Args {
        report: String::new(),
        substeps: PhysicsConfig::default().solver_iterations,
        pgs: PhysicsConfig::default().pgs_iterations,
        simplified: true,
        only_disagreements: false,
        every: 0,
    };
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match a.as_str() {
            "--substeps" => {
                args.substeps = value("--substeps")?.parse().map_err(|e| format!("{e}"))?
            }
            "--pgs" => args.pgs = value("--pgs")?.parse().map_err(|e| format!("{e}"))?,
            "--friction" => args.simplified = value("--friction")? == "simplified",
            "--only-disagreements" => args.only_disagreements = true,
            "--every" => args.every = value("--every")?.parse().map_err(|e| format!("{e}"))?,
            other if !other.starts_with("--") => args.report = other.to_string(),
            other => return Err(format!("unknown flag {other}")),
        }
    }
    if args.report.is_empty() {
        return Err("usage: rejudge REPORT.json [--substeps N] [--pgs N] [--friction simplified|coulomb] [--only-disagreements] [--every N]".into());
    }
    Ok(args)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = parse_args()?;
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&args.report)?)?;
    let gripper = Gripper::load(Path::new("models/grippers/panda_hand.json"))?;
    let config = PhysicsConfig {
        solver_iterations: args.substeps,
        pgs_iterations: args.pgs,
        simplified_friction: args.simplified,
        ..PhysicsConfig::default()
    };
    let table = Plane::table_z0();
    let trials = report["trials"].as_array().ok_or("report has no trials")?;
    let (mut matrix, mut changed, mut seen) = ([0usize; 4], 0usize, 0usize);
    let started = std::time::Instant::now();
    for trial in trials {
        let class = trial["class"].as_str().ok_or("trial without class")?;
        let instance = trial["instance"].as_u64().ok_or("trial without instance")? as u32;
        let yaw_rad = trial["yaw_rad"].as_f64().ok_or("trial without yaw")?;
        let scale = trial["scale"].as_f64().ok_or("trial without scale")?;
        let object = keygrasp::sim::make_instance(class, instance)?
            .placed(&Isometry3::rotation(Vector3::z() * yaw_rad), scale);
        let quasi = Judge::new(&object, &table, &gripper, JudgeConfig::default())?;
        let engine = PhysicsJudge::new(
            RigidObject::from_sim(&object)?,
            &table,
            &gripper,
            config.clone(),
        )?;
        for model in trial["models"].as_array().into_iter().flatten() {
            let (Some(grasp), Some(recorded)) = (model.get("grasp"), model.get("physics")) else {
                continue;
            };
            if grasp.is_null() || recorded.is_null() {
                continue;
            }
            let recorded_engine = recorded["outcome"] == "held";
            let recorded_quasi = model["verdict"]["outcome"] == "holds";
            seen += 1;
            let disagrees = recorded_engine != recorded_quasi;
            let sampled = args.every > 0 && seen % args.every == 0;
            if args.only_disagreements && !disagrees && !sampled {
                continue;
            }
            let world_from_tcp: Isometry3 =
                serde_json::from_value(grasp["world_from_tcp"].clone())?;
            let width_m = grasp["width_m"].as_f64().ok_or("grasp without width")?;
            let q = quasi.judge(&world_from_tcp, width_m);
            let e = engine.judge(&world_from_tcp, width_m);
            let cell = match (q.holds(), e.held()) {
                (true, true) => 0,
                (true, false) => 1,
                (false, true) => 2,
                (false, false) => 3,
            };
            matrix[cell] += 1;
            if e.held() != recorded_engine || q.holds() != recorded_quasi {
                changed += 1;
                println!(
                    "{class}/{} {}: quasi {} → {} | engine {} → {}: {}",
                    instance,
                    model["model"].as_str().unwrap_or("?"),
                    recorded_quasi,
                    q.holds(),
                    recorded_engine,
                    e.held(),
                    e.reason
                );
            }
        }
    }
    let total: usize = matrix.iter().sum();
    println!(
        "{total} grasps re-judged in {:.0} s (substeps {}, pgs {}, {} friction): both held {}, only quasi-static {}, only engine {}, neither {}; agreement {:.1} %; {changed} verdicts changed",
        started.elapsed().as_secs_f64(),
        args.substeps,
        args.pgs,
        if args.simplified { "simplified" } else { "coulomb" },
        matrix[0],
        matrix[1],
        matrix[2],
        matrix[3],
        100.0 * (matrix[0] + matrix[3]) as f64 / total.max(1) as f64
    );
    Ok(())
}
