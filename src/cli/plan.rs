//! `keygrasp plan`: the whole pipeline offline on a capture — fuse (eq. 1), extract, triangulate
//! the keypoints, score the surface with the (class, task) model (or run the baseline), plan
//! (sec. III-D) — and print the ranked grasps, optionally as the JSON object of issue 4 and
//! as a picture of the heatmap with the chosen grasp drawn as the gripper.

use super::plan_calibration;
use anyhow::{bail, Context};
use keygrasp::capture::Capture;
use keygrasp::fusion::{Extraction, FusionConfig};
use keygrasp::geometry::Plane;
use keygrasp::grasp::{Gripper, PlanOutputJson, PlannerConfig};
use keygrasp::keypoints::ClassDef;
use keygrasp::pipeline::plan::{PlanReport, TaskScorer};
use keygrasp::pipeline::{
    plan_sequence, MemoryBudget, ObjectSession, Observation, PlanRequest, SequencePlan,
};
use keygrasp::robot::{default_world_from_base, Reachability, Robot};
use keygrasp::store::ModelStore;
use keygrasp::task_model::{ModelRegistry, TaskSequence};
use keygrasp::viz::grasp::{draw_grasp, GraspStyle};
use keygrasp::viz::heatmap::{render_heatmap, HeatmapScene, ViewConfig};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Flags.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Capture directory (keygrasp-capture/1).
    #[arg(long)]
    pub capture: PathBuf,
    /// Task, e.g. `handover`, `tool_use`, `pour`; a comma-separated list plans one grasp for
    /// the task sequence (`tool_use,handover`: P3 is the product of the tasks' T).
    #[arg(long, value_delimiter = ',', required = true)]
    pub task: Vec<String>,
    /// The paper's baseline: uniform sampling, P1 and P2 only.
    #[arg(long)]
    pub baseline: bool,
    /// Gripper description (default: `<models>/grippers/panda_hand.json`).
    #[arg(long)]
    pub gripper: Option<PathBuf>,
    /// Most grasps to return.
    #[arg(long, default_value_t = 10)]
    pub max_grasps: usize,
    /// Print exactly the JSON object of issue 4 instead of a text summary.
    #[arg(long)]
    pub json: bool,
    /// Write the heatmap with the chosen grasp drawn as the gripper to this PNG.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Models directory (class definitions, task models, robot, grippers).
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// Seed of the sampler.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut capture = Capture::load(&args.capture)
        .with_context(|| format!("loading capture {}", args.capture.display()))?;
    segment_unmasked(&mut capture)?;
    let store = ModelStore::open(&args.models)
        .with_context(|| format!("opening models directory {}", args.models.display()))?;
    let classes = store.classes().context("reading class definitions")?;
    let class: &ClassDef = classes.get(&capture.object_class).with_context(|| {
        format!(
            "capture's object class '{}' has no definition in {} (known: {:?})",
            capture.object_class,
            args.models.display(),
            classes.keys().collect::<Vec<_>>()
        )
    })?;
    for task in &args.task {
        if !class.tasks.contains(task) {
            bail!(
                "unknown task '{}' for class '{}': its tasks are {:?}",
                task,
                class.name,
                class.tasks
            );
        }
    }
    if args.task.len() > 1 && args.baseline {
        bail!("the baseline has no task term: a task sequence needs the task model");
    }
    let gripper_path = args
        .gripper
        .clone()
        .unwrap_or_else(|| args.models.join("grippers/panda_hand.json"));
    let gripper = Gripper::load(&gripper_path)?;
    let robot = Robot::from_urdf(&args.models.join("robots/panda.urdf"))?;
    let table = capture.table.unwrap_or_else(Plane::table_z0);
    let reach = Reachability::new(
        Arc::new(robot),
        default_world_from_base(),
        gripper.flange_from_tcp()?,
    )
    .with_table(Some(table));

    let mut session = ObjectSession::new(
        Arc::new(class.clone()),
        table,
        FusionConfig::default(),
        MemoryBudget::unlimited(),
    )?;
    let mut keypoints_3d = capture.keypoints_3d.clone();
    for frame in capture.frames {
        session
            .integrate(Observation {
                frame,
                keypoints_3d: std::mem::take(&mut keypoints_3d),
            })
            .context("fusing the capture")?;
    }
    let config = PlannerConfig {
        baseline: args.baseline,
        max_grasps: args.max_grasps,
        seed: args.seed,
        ..PlannerConfig::default()
    };
    let p3_floor = config.p3_floor;
    let planner = config.clone();
    let mut task_versions = Vec::new();
    let (planned, sequence) = if let [task] = args.task.as_slice() {
        let scorer = task_scorer(&store, &class.name, task, args.baseline)?;
        let request = PlanRequest {
            model: scorer.as_deref(),
            gripper: &gripper,
            reach: &reach,
            config,
        };
        (session.plan(&request)?, None)
    } else {
        let registry = ModelRegistry::load(&store).context("loading task models")?;
        let sequence = TaskSequence::new(
            args.task
                .iter()
                .map(|t| registry.resolve(&class.name, t))
                .collect::<Result<Vec<_>, _>>()
                .context("resolving the sequence's task models")?,
        )?;
        task_versions = sequence.models().iter().map(|m| m.version()).collect();
        let request = PlanRequest {
            model: None,
            gripper: &gripper,
            reach: &reach,
            config,
        };
        let planned = plan_sequence(&mut session, &sequence, &request)?;
        let plan = planned.plan.clone();
        (plan, Some(planned))
    };
    let mut report = planned.report;
    // Indexing the surface for the planner, as `grasp::plan` reports it.
    report
        .output
        .timings_ms
        .insert("setup".to_string(), report.timings.scene_ms);
    if let Some(png) = &args.png {
        write_png(
            png,
            &planned.perception.extraction,
            &report,
            &gripper,
            class,
        )?;
    }
    let task_name = args.task.join(">");
    let probabilities = plan_calibration::probabilities(
        &plan_calibration::PlanContext {
            models: &args.models,
            class: &class.name,
            tasks: &args.task,
            task_versions: &task_versions,
            factors: sequence.as_ref().map_or(&[][..], |s| s.factors.as_slice()),
            config: &planner,
        },
        &report,
    )?;
    match (&sequence, args.json) {
        (None, true) => {
            let mut value = serde_json::to_value(PlanOutputJson::from(&report.output))?;
            plan_calibration::add_to_json(&mut value, &probabilities);
            println!("{}", serde_json::to_string_pretty(&value)?)
        }
        (Some(seq), true) => {
            let mut value = sequence_json(&report, seq, &args.task, p3_floor)?;
            plan_calibration::add_to_json(&mut value, &probabilities);
            println!("{}", serde_json::to_string_pretty(&value)?)
        }
        (None, false) => print_summary(&report, &class.name, &task_name, &probabilities),
        (Some(seq), false) => {
            print_summary(&report, &class.name, &task_name, &probabilities);
            for (rank, factors) in seq.factors.iter().enumerate() {
                let line: Vec<String> = factors
                    .iter()
                    .map(|f| format!("{} {:.3}", f.task, f.factor))
                    .collect();
                println!("  #{rank} task factors: {}", line.join(" · "));
            }
            if let Some(c) = &seq.conflict {
                println!("  CONFLICT: {}", c.message(p3_floor));
            }
        }
    }
    Ok(())
}

/// Segments the frames that came without a mask, saying on stderr (so that `--json` stays
/// one object on stdout) what was taken in each.
pub fn segment_unmasked(capture: &mut Capture) -> anyhow::Result<()> {
    let had_table = capture.table.is_some();
    let done = capture
        .segment_unmasked(&keygrasp::segment::SegmentConfig::default())
        .map_err(|(i, e)| {
            anyhow::anyhow!("frame {i} has no mask and could not be segmented: {e}")
        })?;
    for (k, (i, s)) in done.iter().enumerate() {
        let n = s.table.normal;
        eprintln!(
            "frame {i}: no mask; cluster {} of {} ({} px): {}; table normal [{:.3}, {:.3}, {:.3}] offset {:.3} m, rms {:.1} mm{}",
            s.chosen,
            s.clusters.len(),
            s.pixel_count(),
            s.reason,
            n.x,
            n.y,
            n.z,
            s.table.offset_m,
            s.table_in_camera.rms_m * 1e3,
            if k == 0 && !had_table { " (taken as the table)" } else { "" }
        );
    }
    Ok(())
}

/// The plan JSON with the sequence's fields added: `tasks`, `task_factors` (per grasp, per
/// task) and `conflict`.
fn sequence_json(
    report: &PlanReport,
    sequence: &SequencePlan,
    tasks: &[String],
    p3_floor: f64,
) -> anyhow::Result<serde_json::Value> {
    let mut value = serde_json::to_value(PlanOutputJson::from(&report.output))?;
    let factors: Vec<serde_json::Value> = sequence
        .factors
        .iter()
        .map(|fs| {
            fs.iter()
                .map(|f| serde_json::json!({ "task": f.task, "factor": f.factor }))
                .collect()
        })
        .collect();
    let conflict = sequence.conflict.as_ref().map(|c| {
        serde_json::json!({
            "task_a": c.task_a,
            "task_b": c.task_b,
            "best_joint_t": c.best_joint_t,
            "proven": c.proven,
            "message": c.message(p3_floor),
        })
    });
    if let Some(object) = value.as_object_mut() {
        object.insert("tasks".into(), serde_json::json!(tasks));
        object.insert("task_factors".into(), serde_json::Value::Array(factors));
        object.insert(
            "conflict".into(),
            conflict.unwrap_or(serde_json::Value::Null),
        );
    }
    Ok(value)
}

fn print_summary(
    report: &PlanReport,
    class: &str,
    task: &str,
    probabilities: &plan_calibration::PlanProbabilities,
) {
    let model = report
        .model
        .as_ref()
        .map_or("none".to_string(), |m| format!("{} v{}", m.id, m.version));
    println!(
        "{class} / {task}{}: model {model}, {} grasps",
        if report.baseline { " (baseline)" } else { "" },
        report.output.grasps.len()
    );
    for (rank, g) in report.output.grasps.iter().enumerate() {
        let t = g.world_from_tcp.translation.vector;
        println!(
            "  #{rank}: total {:.3} (p1 {:.3}, p2 {:.3}, p3 {:.3}, p4 {:.3})  tcp [{:.3}, {:.3}, {:.3}] m  width {:.1} mm",
            g.score.total,
            g.score.p1,
            g.score.p2,
            g.score.p3,
            g.score.p4,
            t.x,
            t.y,
            t.z,
            g.width_m * 1e3
        );
        if let Some(e) = probabilities.grasps.get(rank) {
            println!("      {}", plan_calibration::line(e));
        }
    }
    if let Some(r) = &report.output.refusal {
        println!("  REFUSED ({}): {}", r.reason.key(), r.message);
    }
    if let Some(g) = &report.output.not_task_suitable {
        println!(
            "  best grasp found, NOT task-suitable: total {:.3} (p1 {:.3}, p2 {:.3}, p3 {:.3}, p4 {:.3})",
            g.score.total, g.score.p1, g.score.p2, g.score.p3, g.score.p4
        );
        if let Some(e) = &probabilities.not_task_suitable {
            println!(
                "      {} (it holds; it does not suit the task)",
                plan_calibration::line(e)
            );
        }
    }
    if let Some(m) = &report.output.mass {
        let c = m.centre_of_mass;
        println!(
            "  mass estimate: {:.3} kg ({:?} densities), centre of mass [{:.3}, {:.3}, {:.3}] m",
            m.mass_kg, m.source, c.x, c.y, c.z
        );
    }
    println!("  dropped: {:?}", report.output.dropped);
    println!("  timings (ms): {:?}", report.output.timings_ms);
}

/// The task model for (class, task) (following H2 borrowing); for the baseline, the model if
/// there is one (its scores are reported in p3 but not used), else none.
fn task_scorer(
    store: &ModelStore,
    class: &str,
    task: &str,
    baseline: bool,
) -> anyhow::Result<Option<Box<dyn TaskScorer>>> {
    let registry = ModelRegistry::load(store).context("loading task models")?;
    match registry.resolve(class, task) {
        Ok(model) => Ok(Some(Box::new(model))),
        Err(_) if baseline => Ok(None),
        Err(e) => Err(e).with_context(|| format!("no task model for {class}/{task}")),
    }
}

fn write_png(
    path: &Path,
    extraction: &Extraction,
    report: &PlanReport,
    gripper: &Gripper,
    class: &ClassDef,
) -> anyhow::Result<()> {
    let uniform;
    let scores: &[f64] = match &report.task_scores {
        Some(s) => s,
        None => {
            uniform = vec![0.5; extraction.surface.len()];
            &uniform
        }
    };
    let links: Vec<(String, String)> = class
        .links
        .iter()
        .map(|l| (l.from.clone(), l.to.clone()))
        .collect();
    let scene = HeatmapScene {
        points: &extraction.surface.points,
        normals: Some(&extraction.surface.normals),
        scores,
        keypoints: &report.keypoints,
        links: &links,
    };
    let mut view = render_heatmap(&scene, &ViewConfig::default())?;
    if let Some(best) = report.output.grasps.first() {
        let camera = (view.intrinsics, view.world_from_camera);
        let project =
            |p: &keygrasp::geometry::Point3| camera.0.project(&camera.1.inverse_transform_point(p));
        draw_grasp(
            &mut view.image,
            &project,
            gripper,
            best,
            &GraspStyle::default(),
        );
    }
    view.save_png(path)?;
    Ok(())
}
