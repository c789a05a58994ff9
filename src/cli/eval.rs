//! `keygrasp eval`: the simulated Table I, Fig. 5 and H3 sweep (issue 5). Writes
//! `report.md`, `report.json` and one heatmap PNG per class and task into `--out`.

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use keygrasp::eval::protocol::{tool_task, trial_spec, Bench, ModelKind, Trial, TABLE_CLASSES};
use keygrasp::eval::report::{aggregate, judge_agreement, Report, SweepRow};
use keygrasp::geometry::Point3;
use keygrasp::grasp::Gripper;
use keygrasp::robot::{default_world_from_base, Reachability, Robot};
use keygrasp::store::ModelStore;
use keygrasp::task_model::ModelRegistry;
use keygrasp::viz::heatmap::{render_heatmap, HeatmapScene, ViewConfig};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

/// Flags.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Trials per class and model (split evenly over instances 1–3).
    #[arg(long, default_value_t = 30)]
    trials: usize,
    /// `sim` for the procedural Table I, Fig. 5 and H3; `ycb` for the real scanned objects
    /// of models/ycb/objects.json (`--trials` yaws each, table to `--out`/real_objects.md).
    #[arg(long, default_value = "sim", value_parser = ["sim", "ycb"])]
    objects: String,
    /// Directory of the YCB scans, for `--objects ycb`.
    #[arg(long, default_value = "../shared/data/ycb")]
    scans: PathBuf,
    /// Trials per point of the H3 sweep.
    #[arg(long, default_value_t = 3)]
    sweep_trials: usize,
    /// Seed of every scene and planner draw.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory.
    #[arg(long, default_value = "out/eval")]
    out: PathBuf,
    /// Model directory.
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// Also write the calibrations' prior here (the server's `models/calibration.json`):
    /// success samples per class/task from every task-model trial with a grasp, hold
    /// samples per class from every judged grasp of every model.
    #[arg(long)]
    calibration_out: Option<PathBuf>,
    /// Render the views at the D415's full 1280×720 instead of 640×360 (slower).
    #[arg(long)]
    full_res: bool,
    /// Gripper file.
    #[arg(long, default_value = "models/grippers/panda_hand.json")]
    gripper: PathBuf,
    /// Also judge every grasp in a rigid-body engine (rapier3d: close at the gripper's force,
    /// lift 10 cm, hold): stability is then the engine's verdict, and the report compares
    /// it with the quasi-static judge's.
    #[arg(long)]
    physics: bool,
    /// Hold time of the engine's trial, seconds (the paper's is 10).
    #[arg(long, default_value_t = 10.0, requires = "physics")]
    physics_hold_s: f64,
    /// Solver substeps of each engine step (1–128; fewer let held objects creep in torsion).
    #[arg(long, default_value_t = 64, requires = "physics")]
    physics_substeps: usize,
    /// Gauss–Seidel passes inside each substep (1–8; fewer let held objects creep in
    /// torsion).
    #[arg(long, default_value_t = 4, requires = "physics")]
    physics_pgs: usize,
    /// Friction model of the engine: `coulomb` (one cone per contact point) or `simplified`
    /// (rapier's per-manifold friction with a twist constraint).
    #[arg(long, default_value = "simplified", value_parser = ["coulomb", "simplified"], requires = "physics")]
    physics_friction: String,
}

/// (class, task, variable, value × 1000) of a sweep point.
type SweepKey = (String, String, &'static str, i64);

/// Which table a job's trial belongs to.
#[derive(Clone)]
enum Bucket {
    Table,
    Hammer,
    Sweep {
        task: String,
        variable: &'static str,
        value: f64,
    },
}

/// Runs the evaluation.
pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.trials > 0, "--trials must be at least 1");
    let started = Instant::now();
    let store = ModelStore::open(&args.models)
        .with_context(|| format!("opening models at {}", args.models.display()))?;
    let registry = ModelRegistry::load(&store).context("loading task models")?;
    let gripper = Gripper::load(&args.gripper)?;
    let robot = Robot::from_urdf(&store.root().join("robots/panda.urdf"))?;
    let reach = Reachability::new(
        Arc::new(robot),
        default_world_from_base(),
        gripper.flange_from_tcp()?,
    );
    let mut bench = Bench::new(&registry, &gripper, &reach);
    if args.physics {
        bench.physics = Some(keygrasp::eval::physics::PhysicsConfig {
            hold_s: args.physics_hold_s,
            solver_iterations: args.physics_substeps,
            pgs_iterations: args.physics_pgs,
            simplified_friction: args.physics_friction == "simplified",
            ..Default::default()
        });
    }
    if args.full_res {
        bench.render = keygrasp::sim::RenderConfig::default();
    }
    if args.objects == "ycb" {
        return run_real_objects(&bench, &args, started);
    }

    let mut jobs: Vec<(
        keygrasp::sim::SceneSpec,
        Vec<ModelKind>,
        Vec<&'static str>,
        Bucket,
    )> = Vec::new();
    for class in TABLE_CLASSES {
        let tool = tool_task(class);
        for i in 0..args.trials {
            jobs.push((
                trial_spec(class, i, args.seed, 1.0),
                vec![
                    ModelKind::Baseline,
                    ModelKind::BaselineP4,
                    ModelKind::Task("handover".into()),
                    ModelKind::Task(tool.into()),
                ],
                vec!["handover", tool],
                Bucket::Table,
            ));
        }
    }
    for i in 0..args.trials {
        jobs.push((
            trial_spec("hammer", i, args.seed, 1.0),
            vec![
                ModelKind::Baseline,
                ModelKind::BaselineP4,
                ModelKind::Task("handover".into()),
                ModelKind::Task("tool_use".into()),
            ],
            vec!["handover", "tool_use"],
            Bucket::Hammer,
        ));
    }
    for (class, task) in [("screwdriver", "tool_use"), ("cup", "pour")] {
        for scale in [0.7, 0.85, 1.0, 1.2, 1.4] {
            for i in 0..args.sweep_trials {
                let spec = trial_spec(class, 1000 + i, args.seed, scale);
                jobs.push((
                    spec,
                    vec![ModelKind::Task(task.into())],
                    vec![task],
                    Bucket::Sweep {
                        task: task.into(),
                        variable: "scale",
                        value: scale,
                    },
                ));
            }
        }
        for yaw_deg in [0.0, 60.0, 120.0, 180.0, 240.0, 300.0] {
            for i in 0..args.sweep_trials {
                let mut spec = trial_spec(class, 2000 + i, args.seed, 1.0);
                spec.yaw_rad = f64::to_radians(yaw_deg);
                jobs.push((
                    spec,
                    vec![ModelKind::Task(task.into())],
                    vec![task],
                    Bucket::Sweep {
                        task: task.into(),
                        variable: "yaw_deg",
                        value: yaw_deg,
                    },
                ));
            }
        }
    }

    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} trials ({eta} left)",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let results: Vec<Result<Trial, String>> = jobs
        .par_iter()
        .map(|(spec, models, tasks, _)| {
            let r = bench.run_trial(spec, models, tasks).map_err(|e| {
                format!(
                    "{} instance {} seed {}: {e}",
                    spec.class, spec.instance, spec.seed
                )
            });
            bar.inc(1);
            r
        })
        .collect();
    bar.finish();

    let mut table: BTreeMap<String, Vec<Trial>> = BTreeMap::new();
    let mut hammer = Vec::new();
    let mut sweep: BTreeMap<SweepKey, (f64, Vec<Trial>)> = BTreeMap::new();
    for ((spec, _, _, bucket), result) in jobs.iter().zip(results) {
        let trial = result.map_err(|e| anyhow::anyhow!("trial failed to run: {e}"))?;
        match bucket {
            Bucket::Table => table.entry(spec.class.clone()).or_default().push(trial),
            Bucket::Hammer => hammer.push(trial),
            Bucket::Sweep {
                task,
                variable,
                value,
            } => sweep
                .entry((
                    spec.class.clone(),
                    task.clone(),
                    variable,
                    (value * 1000.0) as i64,
                ))
                .or_insert((*value, Vec::new()))
                .1
                .push(trial),
        }
    }
    let report = Report {
        trials_per_model: args.trials,
        seed: args.seed,
        seconds: started.elapsed().as_secs_f64(),
        table: table
            .iter()
            .map(|(c, t)| (c.clone(), aggregate(t)))
            .collect(),
        hammer: aggregate(&hammer),
        sweep: sweep
            .iter()
            .map(|((class, task, variable, _), (value, trials))| SweepRow {
                class: class.clone(),
                task: task.clone(),
                variable: variable.to_string(),
                value: *value,
                stats: aggregate(trials).remove(task.as_str()).unwrap_or_default(),
            })
            .collect(),
        trials: table.into_values().flatten().chain(hammer).collect(),
        judges: None,
    };
    let report = Report {
        judges: judge_agreement(&report.trials),
        ..report
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let calibration_trials: Vec<Trial> = report
        .trials
        .iter()
        .chain(sweep.values().flat_map(|(_, t)| t.iter()))
        .cloned()
        .collect();
    let generated_by = format!(
        "keygrasp eval --trials {} --sweep-trials {} --seed {}{}",
        args.trials,
        args.sweep_trials,
        args.seed,
        args.calibration_out
            .as_ref()
            .map_or(String::new(), |p| format!(
                " --calibration-out {}",
                p.display()
            ))
    );
    let calibration = keygrasp::eval::calibration::write(
        &calibration_trials,
        &args.out,
        args.calibration_out.as_deref(),
        &generated_by,
    )?;
    // The eval report carries both calibrations' held-out reliability after Table I.
    std::fs::write(
        args.out.join("report.md"),
        format!("{}\n{}", report.markdown(), calibration.markdown()),
    )?;
    println!(
        "{}\ndiagrams: {} (success), {} (hold); per-key rows with counts and noise floors: {}",
        calibration.summary(),
        args.out.join("reliability.png").display(),
        args.out.join("reliability_hold.png").display(),
        args.out.join("calibration.md").display()
    );
    if let Some(path) = &args.calibration_out {
        println!(
            "wrote the prior ({} success and {} hold samples) to {}",
            calibration.success.samples.values().sum::<usize>(),
            calibration.hold.samples.values().sum::<usize>(),
            path.display()
        );
    }
    std::fs::write(
        args.out.join("report.json"),
        serde_json::to_vec_pretty(&report)?,
    )?;
    write_heatmaps(&bench, &args)?;
    println!("{}", report.markdown());
    println!(
        "wrote {} in {:.0} s",
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// One heatmap per class and task (Fig. 3/4) on the first trial's scene of the class.
fn write_heatmaps(bench: &Bench<'_>, args: &Args) -> anyhow::Result<()> {
    for class in TABLE_CLASSES.iter().copied().chain(["hammer"]) {
        let perceived = bench.perceive(&trial_spec(class, 0, args.seed, 1.0))?;
        let surface = &perceived.perception.extraction.surface;
        let keypoints: BTreeMap<String, Point3> = perceived.perception.keypoints.keypoints.clone();
        let def = bench.registry.class(class)?;
        let links: Vec<(String, String)> = def
            .links
            .iter()
            .map(|l| (l.from.clone(), l.to.clone()))
            .collect();
        for task in ["handover", tool_task(class)] {
            let model = bench.registry.resolve(class, task)?;
            let scores = model.score(&surface.points, &keypoints)?;
            let view = render_heatmap(
                &HeatmapScene {
                    points: &surface.points,
                    normals: Some(&surface.normals),
                    scores: &scores,
                    keypoints: &keypoints,
                    links: &links,
                },
                &ViewConfig::default(),
            )?;
            view.save_png(&args.out.join(format!("heatmap_{class}_{task}.png")))?;
        }
    }
    Ok(())
}

/// `--objects ycb`: the protocol on every scanned object at `--trials` random yaws.
fn run_real_objects(bench: &Bench<'_>, args: &Args, started: Instant) -> anyhow::Result<()> {
    use keygrasp::eval::real_objects::{markdown, rows, run_real_trial, REAL_OBJECTS};
    use keygrasp::sim::ycb::{YcbCatalog, YCB_CATALOG_FILE};
    let catalog = YcbCatalog::load(&args.models.join(YCB_CATALOG_FILE))?;
    let objects = REAL_OBJECTS
        .iter()
        .map(|id| catalog.build(id, &args.scans))
        .collect::<Result<Vec<_>, _>>()?;
    let jobs: Vec<(usize, usize)> = (0..objects.len())
        .flat_map(|o| (0..args.trials).map(move |i| (o, i)))
        .collect();
    let bar = ProgressBar::new(jobs.len() as u64);
    let results: Vec<Result<Trial, String>> = jobs
        .par_iter()
        .map(|&(o, i)| {
            let r = run_real_trial(bench, &objects[o], i, args.seed)
                .map_err(|e| format!("{} trial {i}: {e}", objects[o].id));
            bar.inc(1);
            r
        })
        .collect();
    bar.finish();
    let mut by_object: Vec<Vec<Trial>> = vec![Vec::new(); objects.len()];
    for (&(o, _), result) in jobs.iter().zip(results) {
        by_object[o].push(result.map_err(|e| anyhow::anyhow!("trial failed to run: {e}"))?);
    }
    let table: Vec<_> = objects
        .iter()
        .zip(&by_object)
        .flat_map(|(y, trials)| rows(&y.id, &y.object.class, trials))
        .collect();
    let judges = judge_agreement(by_object.iter().flatten());
    let mut text = markdown(&table, started.elapsed().as_secs_f64());
    if let Some(j) = &judges {
        text.push_str(&j.markdown());
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    std::fs::write(args.out.join("real_objects.md"), &text)?;
    std::fs::write(
        args.out.join("real_objects.json"),
        serde_json::to_vec_pretty(
            &serde_json::json!({ "rows": table, "judges": judges, "trials": by_object }),
        )?,
    )?;
    println!("{text}");
    println!("wrote {}", args.out.display());
    Ok(())
}
