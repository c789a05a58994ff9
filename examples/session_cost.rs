//! What one service session costs in CPU, without the network: the same four rendered views
//! `loadgen` streams, fused into a fresh `pipeline::ObjectSession` and planned once, in a
//! loop on one thread of control. Meant to run under a profiler, where wall time on a shared
//! machine says little:
//!
//! ```text
//! cargo build --release --example session_cost
//! RAYON_NUM_THREADS=1 valgrind --tool=callgrind target/release/examples/session_cost --sessions 2
//! perf record target/release/examples/session_cost --sessions 40
//! ```
//! Prints the CPU time (all threads) of each stage per session: fusion of the four frames,
//! perception (extraction, triangulation, completion), the planning scene, scoring and the
//! planner; and the first plan's grasps, so two builds can be checked to plan the same thing.

#[path = "load_common/mod.rs"]
#[allow(dead_code)] // no server here: only the rendered frames are used
mod load_common;

use keygrasp::fusion::FusionConfig;
use keygrasp::geometry::Plane;
use keygrasp::grasp::{Gripper, PlannerConfig};
use keygrasp::pipeline::{MemoryBudget, ObjectSession, Observation, PlanRequest, TaskScorer};
use keygrasp::robot::{default_world_from_base, Reachability, Robot};
use keygrasp::store::ModelStore;
use keygrasp::task_model::ModelRegistry;
use std::path::Path;
use std::sync::Arc;

fn main() -> anyhow::Result<()> {
    let mut sessions = 20usize;
    let mut width = 320u32;
    let mut class_name = "cup".to_string();
    let mut task = "handover".to_string();
    let mut fingerprint = false;
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        if flag == "--fingerprint" {
            fingerprint = true;
            continue;
        }
        let value = args
            .next()
            .ok_or_else(|| anyhow::anyhow!("{flag} needs a value"))?;
        match flag.as_str() {
            "--sessions" => sessions = value.parse()?,
            "--width" => width = value.parse()?,
            "--class" => class_name = value,
            "--task" => task = value,
            other => anyhow::bail!("unknown flag {other}"),
        }
    }
    let models = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/models"));
    let store = ModelStore::open(models)?;
    let classes = store.classes()?;
    let class = Arc::new(
        classes
            .get(&class_name)
            .ok_or_else(|| anyhow::anyhow!("no class {class_name}"))?
            .clone(),
    );
    let registry = ModelRegistry::load(&store)?;
    let model = registry.resolve(&class_name, &task)?;
    let gripper = Gripper::load(&models.join("grippers/panda_hand.json"))?;
    let robot = Robot::from_urdf(&models.join("robots/panda.urdf"))?;
    let table = Plane::table_z0();
    let reach = Reachability::new(
        Arc::new(robot),
        default_world_from_base(),
        gripper.flange_from_tcp()?,
    )
    .with_table(Some(table));
    let frames = load_common::rendered_frame_values(&class_name, width)?;
    let request = PlanRequest {
        model: Some(&model as &dyn TaskScorer),
        gripper: &gripper,
        reach: &reach,
        config: PlannerConfig {
            max_grasps: 3,
            ..PlannerConfig::default()
        },
    };
    // CPU time of the whole process (every rayon thread), not wall time: on a machine
    // shared with other builds this is what a stage costs.
    let stages = ["fuse 4 frames", "perceive", "scene", "scoring + planner"];
    let mut cpu_ms = [0.0f64; 4];
    for i in 0..sessions {
        let mut session = ObjectSession::new(
            class.clone(),
            table,
            FusionConfig::default(),
            MemoryBudget::unlimited(),
        )?;
        let t0 = process_cpu_ms();
        for frame in &frames {
            session.integrate(Observation {
                frame: frame.clone(),
                keypoints_3d: Default::default(),
            })?;
        }
        let t1 = process_cpu_ms();
        let seed = request.config.seed;
        session.perception(seed)?;
        let t2 = process_cpu_ms();
        session.perceive(seed)?;
        let t3 = process_cpu_ms();
        let planned = session.plan(&request)?;
        let t4 = process_cpu_ms();
        for (total, (a, b)) in cpu_ms
            .iter_mut()
            .zip([(t0, t1), (t1, t2), (t2, t3), (t3, t4)])
        {
            *total += b - a;
        }
        if i == 0 {
            for g in &planned.report.output.grasps {
                println!(
                    "grasp score {:.6} width {:.5} at ({:.5}, {:.5}, {:.5})",
                    g.score.total,
                    g.width_m,
                    g.world_from_tcp.translation.x,
                    g.world_from_tcp.translation.y,
                    g.world_from_tcp.translation.z
                );
            }
            if fingerprint {
                print_fingerprint(&planned);
            }
        }
    }
    let n = sessions.max(1) as f64;
    let total: f64 = cpu_ms.iter().sum();
    let shares: Vec<String> = stages
        .iter()
        .zip(cpu_ms)
        .map(|(name, ms)| format!("{name} {:.1} ({:.0} %)", ms / n, 100.0 * ms / total))
        .collect();
    println!(
        "{sessions} sessions of {class_name}/{task} at width {width}, CPU ms per session: {}; total {:.1}",
        shares.join(", "),
        total / n
    );
    Ok(())
}

/// Everything the first plan produced that a faster build must reproduce exactly: the
/// perception's sizes and a checksum of its points, the mass, every drop count, and each
/// grasp's scores and pose to the last bit.
fn print_fingerprint(planned: &keygrasp::pipeline::SessionPlan) {
    let perception = &planned.perception;
    let surface = &perception.extraction.surface;
    let checksum = surface
        .points
        .iter()
        .chain(&perception.extraction.mesh.vertices)
        .fold(0u64, |h, p| {
            p.coords
                .iter()
                .fold(h, |h, c| h.rotate_left(7) ^ c.to_bits())
        });
    let completed = perception
        .completion
        .as_ref()
        .map_or(0, |c| c.mesh.triangles.len());
    println!(
        "surface {} points, mesh {} triangles, completed {completed} triangles, checksum {checksum:016x}",
        surface.len(),
        perception.extraction.mesh.triangles.len()
    );
    let output = &planned.report.output;
    if let Some(mass) = &output.mass {
        println!("mass {mass:?}");
    }
    println!("dropped {:?}", output.dropped);
    for g in &output.grasps {
        println!(
            "grasp {:?} width {:e} pose {:?} contacts {:?}",
            g.score,
            g.width_m,
            g.world_from_tcp,
            g.contacts.iter().map(|c| c.point).collect::<Vec<_>>()
        );
    }
}

/// CPU time the process's threads have run so far, ms (the scheduler's nanosecond counters
/// in /proc; NaN where they cannot be read).
fn process_cpu_ms() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    let mut ns = 0u64;
    for task in tasks.flatten() {
        let Ok(text) = std::fs::read_to_string(task.path().join("schedstat")) else {
            continue;
        };
        ns += text
            .split_whitespace()
            .next()
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(0);
    }
    ns as f64 / 1e6
}
