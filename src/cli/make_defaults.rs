//! `keygrasp make-defaults`: regenerate the shipped exemplars and task models from sim's
//! training instance (see `tools::defaults`).

use anyhow::Context;
use keygrasp::store::ModelStore;
use keygrasp::task_model::TrainConfig;
use keygrasp::tools::defaults::{make_defaults, ExpertConfig};
use std::path::PathBuf;

/// Flags.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model directory (must hold the class definitions).
    #[arg(long, default_value = "models")]
    models: PathBuf,
}

/// Writes one expert exemplar and one model per (class, owned task).
pub fn run(args: Args) -> anyhow::Result<()> {
    let store = ModelStore::open(&args.models)
        .with_context(|| format!("opening model directory {}", args.models.display()))?;
    let models = make_defaults(&store, &ExpertConfig::default(), &TrainConfig::default())?;
    for model in &models {
        let trained: Vec<String> = model
            .links
            .iter()
            .map(|l| format!("{}->{}:{}", l.from, l.to, l.training_points))
            .collect();
        println!(
            "{}: version {}, exemplar {}, grasp points per link {}",
            model.id(),
            model.version,
            model.exemplar_ids.join(","),
            trained.join(" ")
        );
    }
    Ok(())
}
