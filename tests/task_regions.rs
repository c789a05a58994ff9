//! Scores make sense on instances never used for training: for every class and task the
//! shipped model's mean T over the expert's region is at least 5× the mean over the
//! keep-clear region, on sim instances 1–3 (ground-truth surface samples and keypoints).
//! The same table on reconstructed surfaces with triangulated keypoints is an ignored test
//! (`cargo test --test task_regions -- --ignored --nocapture`): it fuses 36 captures.

use keygrasp::fusion::{ExtractConfig, FusionConfig};
use keygrasp::pipeline::perceive::perceive_frames;
use keygrasp::sim::{make_instance, render_scene, RenderConfig, SceneSpec, CLASSES};
use keygrasp::store::ModelStore;
use keygrasp::task_model::ModelRegistry;
use keygrasp::tools::defaults::{region_contrast, ExpertConfig, RegionContrast};
use parry3d_f64::query::PointQueryWithLocation;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");
const REQUIRED_RATIO: f64 = 5.0;

fn registry() -> ModelRegistry {
    ModelRegistry::load(&ModelStore::open(std::path::Path::new(SHIPPED)).unwrap()).unwrap()
}

fn print_row(class: &str, task: &str, instance: u32, c: &RegionContrast) {
    println!(
        "| {class:<11} | {task:<8} | {instance} | {:.3} ({:>4}) | {:.4} ({:>4}) | {:>7} |",
        c.grasp_mean,
        c.grasp_points,
        c.keep_clear_mean,
        c.keep_clear_points,
        if c.ratio() > 1e4 {
            "> 10000".to_string()
        } else {
            format!("{:.1}", c.ratio())
        }
    );
}

#[test]
fn expert_region_scores_at_least_five_times_the_keep_clear_region_on_unseen_instances() {
    let registry = registry();
    let clearance_m = ExpertConfig::default().clearance_m;
    let mut failures = Vec::new();
    println!("| class | task | inst | mean T expert (n) | mean T keep-clear (n) | ratio |");
    for class in CLASSES {
        let def = registry.class(class).unwrap().clone();
        for task in &def.tasks {
            let model = registry.resolve(class, task).unwrap();
            for instance in 1..=3 {
                let object = make_instance(class, instance).unwrap();
                let mut rng = ChaCha8Rng::seed_from_u64(100 + instance as u64);
                let samples = object.mesh.sample_uniform(3000, &mut rng);
                let points: Vec<_> = samples.iter().map(|(p, _)| *p).collect();
                let parts: Vec<&str> = samples.iter().map(|(_, t)| object.part_name(*t)).collect();
                let scores = model.score(&points, &object.keypoints).unwrap();
                let c =
                    region_contrast(class, task, &points, &parts, &scores, clearance_m).unwrap();
                print_row(class, task, instance, &c);
                assert!(
                    c.grasp_points > 50 && c.keep_clear_points > 50,
                    "{class}/{task}/{instance}: {c:?}"
                );
                if c.ratio() < REQUIRED_RATIO {
                    failures.push(format!("{class}/{task} instance {instance}: {c:?}"));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "below {REQUIRED_RATIO}×: {failures:#?}"
    );
}

#[test]
#[ignore = "fuses 36 synthetic captures; run by hand for the report"]
fn region_table_on_reconstructed_surfaces() {
    let registry = registry();
    let clearance_m = ExpertConfig::default().clearance_m;
    let render = RenderConfig {
        intrinsics: keygrasp::camera::Intrinsics::d415_1280x720(),
        noise: keygrasp::camera::NoiseModel::default(),
        add_noise: true,
        keypoint_noise_px: 1.0,
    };
    println!("| class | task | inst | mean T expert (n) | mean T keep-clear (n) | ratio |");
    for class in CLASSES {
        let def = registry.class(class).unwrap().clone();
        for instance in 1..=3 {
            let spec = SceneSpec {
                class: class.to_string(),
                instance,
                seed: 40 + instance as u64,
                yaw_rad: 0.7 * instance as f64,
                scale: 1.0,
            };
            let scene = render_scene(&spec, &render).unwrap();
            let extract = ExtractConfig {
                point_spacing_m: 0.002,
                variation_k: 20,
                seed: 0,
            };
            let perception = perceive_frames(
                &scene.capture.frames,
                &FusionConfig::default(),
                &def,
                &scene.capture.keypoints_3d,
                &extract,
            )
            .unwrap();
            let surface = &perception.extraction.surface;
            let truth = scene.object.mesh.to_parry().unwrap();
            let parts: Vec<&str> = surface
                .points
                .iter()
                .map(|p| {
                    let (_, (t, _)) = truth.project_local_point_and_get_location(p, false);
                    scene.object.part_name(t as usize)
                })
                .collect();
            for task in &def.tasks {
                let model = registry.resolve(class, task).unwrap();
                match model.score(&surface.points, &perception.keypoints.keypoints) {
                    Ok(scores) => {
                        let c = region_contrast(
                            class,
                            task,
                            &surface.points,
                            &parts,
                            &scores,
                            clearance_m,
                        )
                        .unwrap();
                        print_row(class, task, instance, &c);
                    }
                    Err(e) => println!("| {class} | {task} | {instance} | error: {e} |"),
                }
            }
        }
    }
}
