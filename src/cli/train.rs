//! `keygrasp train`: refit task models from the exemplars stored in a model directory.
//!
//! Reproducible: the fit is seeded and exemplars are read in id order, so the same
//! exemplars give byte-identical model files; a refit whose content did not change keeps its
//! version and file. `--export-encoded` writes the encoded training data (one dataset per
//! link and keypoint, every fifth point held out) for kg/gmm's scikit-learn comparison.

use anyhow::Context;
use keygrasp::store::ModelStore;
use keygrasp::task_model::registry::read_exemplars;
use keygrasp::task_model::train::encode_exemplars;
use keygrasp::task_model::{FitMethod, ModelRegistry, TrainConfig};
use serde::Serialize;
use std::path::PathBuf;

/// Flags.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model directory (class definitions, exemplars, task models).
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// Only this class.
    #[arg(long)]
    class: Option<String>,
    /// Only this task (with --class).
    #[arg(long, requires = "class")]
    task: Option<String>,
    /// Also write the encoded training data as {"datasets": [{"name", "train", "test"}]}.
    #[arg(long)]
    export_encoded: Option<PathBuf>,
    /// Fit with EM instead of the Dirichlet-process mixture.
    #[arg(long)]
    em: bool,
}

#[derive(Serialize)]
struct Dataset {
    name: String,
    train: Vec<Vec<f64>>,
    test: Vec<Vec<f64>>,
}

#[derive(Serialize)]
struct Datasets {
    datasets: Vec<Dataset>,
}

/// Refits the selected models and reports their versions.
pub fn run(args: Args) -> anyhow::Result<()> {
    let store = ModelStore::open(&args.models)
        .with_context(|| format!("opening model directory {}", args.models.display()))?;
    let config = TrainConfig {
        method: if args.em {
            FitMethod::Em
        } else {
            FitMethod::DirichletProcess
        },
        ..TrainConfig::default()
    };
    let mut registry = ModelRegistry::load_with(&store, config)?;
    if let Some(class) = &args.class {
        registry.class(class)?;
    }
    let mut pairs = Vec::new();
    for (name, def) in registry.classes().clone().iter() {
        if args.class.as_ref().is_some_and(|c| c != name) {
            continue;
        }
        for task in &def.tasks {
            if args.task.as_ref().is_some_and(|t| t != task) || def.borrow.contains_key(task) {
                continue;
            }
            pairs.push((name.clone(), task.clone(), def.clone()));
        }
    }
    if let (Some(class), Some(task)) = (&args.class, &args.task) {
        if pairs.is_empty() {
            anyhow::bail!("class {class:?} has no task {task:?} of its own to train");
        }
    }
    let mut datasets = Vec::new();
    for (class, task, def) in pairs {
        if registry.exemplar_ids(&class, &task).is_empty() {
            println!("{class}/{task}: no exemplars, skipped");
            continue;
        }
        let model = registry.retrain(&store, &class, &task)?;
        let components: Vec<String> = model
            .links
            .iter()
            .flat_map(|l| {
                l.densities.iter().map(move |d| {
                    format!(
                        "{}->{}@{}:{}",
                        l.from,
                        l.to,
                        d.keypoint,
                        d.gmm.n_components()
                    )
                })
            })
            .collect();
        println!(
            "{class}/{task}: version {} from {} exemplar(s); components {}",
            model.version,
            model.exemplar_ids.len(),
            components.join(" ")
        );
        if args.export_encoded.is_some() {
            let exemplars = read_exemplars(&store, &class, &task)?;
            for set in encode_exemplars(&def, &task, &exemplars)? {
                let link = &def.links[set.link];
                let (mut train, mut test) = (Vec::new(), Vec::new());
                for (i, x) in set.features.into_iter().enumerate() {
                    if i % 5 == 4 {
                        test.push(x);
                    } else {
                        train.push(x);
                    }
                }
                datasets.push(Dataset {
                    name: format!("{class}/{task}/{}->{}@{}", link.from, link.to, set.keypoint),
                    train,
                    test,
                });
            }
        }
    }
    if let Some(path) = &args.export_encoded {
        let json = serde_json::to_vec(&Datasets { datasets })?;
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
        println!("encoded training data written to {}", path.display());
    }
    Ok(())
}
